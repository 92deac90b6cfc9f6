"""The leaderboard's row batching: single-stream estimators of equal settings stepped as one
batched estimator (:class:`RowBatch`), each standing in for its own estimator bit for bit,
and :func:`share_estimators`, which gives a list of policies one batch."""

from __future__ import annotations

import copy

import numpy as np

from baselines.estimators.kalman import _KALMAN_ROWS_FILTERPY, KalmanRandomWalk, _KalmanRows
from baselines.estimators.lockin import (
    _LOCKIN_ROW_STATE,
    _LOCKIN_SHARED_STATE,
    LockInEstimator,
    lockin_ticks,
)
from baselines.estimators.rls import _RLSBase, rls_ticks

__all__ = ["RowBatch", "share_estimators"]


#: the attributes of an RLS estimator that change as it runs (the rest are its settings)
_RLS_RUNNING = frozenset((*_RLSBase._ROW_STATE, "n_updates", "batch_shape"))
#: a lock-in estimator's running attributes (the rest are its settings; ``_pinv`` is a cache
#: of its settings' projectors)
_LOCKIN_RUNNING = frozenset((*_LOCKIN_ROW_STATE, *_LOCKIN_SHARED_STATE, "batch_shape", "_pinv"))
#: the attributes of a Kalman estimator that change as it runs (``kf``: filterpy's filter)
_KF_RUNNING = frozenset(
    (
        "kf",
        "_d_prev",
        "_f_prev",
        "error",
        "forgetting",
        "n_updates",
        "n_skipped",
        "_stale",
        "batch_shape",
    )
)


def _settings(est) -> dict:
    if isinstance(est, LockInEstimator):
        running = _LOCKIN_RUNNING
    elif isinstance(est, KalmanRandomWalk):
        running = _KF_RUNNING
    else:
        running = _RLS_RUNNING
    return {k: v for k, v in vars(est).items() if k not in running}


def _same_settings(a: dict, b: dict) -> bool:
    if a.keys() != b.keys():
        return False
    return all(np.array_equal(np.asarray(a[k]), np.asarray(b[k])) for k in a)


class RowBatch:
    """Independent single-stream estimators of equal settings stepped as one batched
    estimator (one numpy operation per tick for all of them instead of one per estimator).

    ``RowBatch(estimators)`` takes ``batch_shape=()`` instances of one class -- an RLS
    (:class:`RLSAdaptiveForgetting`, :class:`RLSExponentialForgetting`), the lock-in
    (:class:`LockInEstimator`) or the Kalman filter (:class:`KalmanRandomWalk`, stacked by
    :class:`baselines.estimators.kalman._KalmanRows`) -- with the same settings; ``rows[i]`` stands in for
    ``estimators[i]`` (its ``reset``, ``update_ticks``, ``stiffness``, ``damping``,
    ``error``). Each step, :meth:`step` runs every row's ticks at once; ``rows[i].update_ticks``
    then returns row ``i``'s result (and checks it is given the samples :meth:`step` ran).
    Each row equals its own estimator bit for bit
    (``tests/leaderboard/test_batched_eval.py::test_row_batch_equals_single_estimators``,
    ``::test_lockin_row_batch_equals_single_estimators``,
    ``::test_kalman_row_batch_equals_filterpy_on_a_closed_loop_episode``): the RLS updates
    are element-wise over the batch; the lock-in's are element-wise but for its fits' sums,
    which run in an order that does not depend on the batch (:func:`baselines.estimators.lockin._rowdot`); the Kalman
    filter's products are each row's own small matrix products.

    A lock-in row is fitted at every step (a single estimator fits when ``stiffness`` is
    read, and holds its last estimate where a fit finds too little excitation: rows equal
    single estimators whose ``stiffness`` is read after every step, as the policies do).

    The lock-in's rows share the ring's position and counts (see
    :meth:`LockInEstimator.update`). While every row is reset together (a leaderboard
    cell's episodes start together) and each tick's sample is finite on all rows or on none,
    they step as one batched estimator; the first step after some rows only were reset, or
    with a sample non-finite on some rows only, splits the batch into one estimator per row
    (each the batched one's row, bit for bit), which then step one by one (``split``).
    """

    def __init__(self, estimators: list):
        if not estimators:
            raise ValueError("estimators=[]: need at least one")
        first = estimators[0]
        for est in estimators:
            if not (RowBatch.batchable(est) and type(est) is type(first)):
                raise ValueError(
                    f"estimators: {type(est).__name__} with batch_shape "
                    f"{getattr(est, 'batch_shape', None)!r} cannot join a batch of "
                    f"{type(first).__name__}"
                )
            if not _same_settings(_settings(est), _settings(first)):
                raise ValueError("estimators: their settings differ (one batch needs equal ones)")
        n = len(estimators)
        self._lockin = isinstance(first, LockInEstimator)
        self._kalman = isinstance(first, KalmanRandomWalk)
        self._fresh = copy.deepcopy(first)
        self._fresh.reset()
        if self._kalman:
            self.batched = _KalmanRows(first, n)
        else:
            self.batched = copy.deepcopy(first)
            self.batched.batch_shape = (n,)
            self.batched.reset()
        #: the lock-in's estimators one per row once the batch was split (None: batched)
        self.split: list[LockInEstimator] | None = None
        self._reset = np.zeros(n, dtype=bool)  # lock-in rows reset since the last step
        self.rows = [_BatchRow(self, i) for i in range(n)]
        self._pending = np.zeros(n, dtype=bool)
        self._samples: tuple[np.ndarray, np.ndarray] | None = None
        self._worst = np.zeros(n)
        self._read_out()

    @property
    def stiffness(self) -> np.ndarray:
        """Every row's stiffness estimate after the last step, N/m, shape (rows,)."""
        return self._stiffness

    @property
    def stiffness_variance(self) -> np.ndarray:
        """Every row's ``stiffness_variance`` after the last step, (N/m)^2, shape (rows,)."""
        if self.split is not None:
            return np.array([float(s.stiffness_variance) for s in self.split])
        n = len(self.rows)
        return np.broadcast_to(np.asarray(self.batched.stiffness_variance, dtype=float), (n,))

    @property
    def window_s(self) -> np.ndarray:
        """Every lock-in row's ``window_s`` after the last step (s, shape (rows,): the window
        its estimate rests on, :attr:`LockInEstimator.window_s`); ``AttributeError`` for the
        other estimators, which have none."""
        est = self.batched
        if not isinstance(est, LockInEstimator):
            raise AttributeError(f"{type(self._fresh).__name__} has no window_s")
        if self.split is not None:
            return np.array([float(s.window_s) for s in self.split])
        return np.asarray(est.window_s, dtype=float)

    @staticmethod
    def batchable(est) -> bool:
        """True for a single-stream RLS, lock-in or Kalman estimator (what a
        :class:`RowBatch` can hold)."""
        if isinstance(est, KalmanRandomWalk):
            import filterpy

            return filterpy.__version__ == _KALMAN_ROWS_FILTERPY
        return isinstance(est, (_RLSBase, LockInEstimator)) and est.batch_shape == ()

    @staticmethod
    def steps_rows_alone(est) -> bool:
        """True for a single-stream RLS estimator: its rows of a batch can also step one at a
        time (:meth:`step_row`)."""
        return isinstance(est, _RLSBase) and est.batch_shape == ()

    def _read_out(self) -> None:
        """Cache every row's ``stiffness``, ``damping`` and ``error`` (the lock-in fits its
        window here, once per step, as a single estimator does when they are read)."""
        if self.split is None:
            est = self.batched
            self._stiffness = est.stiffness
            self._damping = est.damping
            self._error = np.array(est.error, copy=True)
        else:
            self._stiffness = np.array([s.stiffness for s in self.split])
            self._damping = np.array([s.damping for s in self.split])
            self._error = np.array([s.error for s in self.split])

    def step(self, delta: np.ndarray, force: np.ndarray, compiled: bool = True) -> None:
        """Every row's ticks of one step: ``delta`` (m) and ``force`` (N) of shape
        (rows, ticks). ``compiled`` (RLS only): each tick in the numba kernels of
        :mod:`baselines.estimators.kernels` (the same operations; a tick with a non-finite
        sample, or after one, takes the estimator's numpy ``update``), else the numpy
        ``update``."""
        if self._lockin:
            self._step_lockin(np.asarray(delta, dtype=float), np.asarray(force, dtype=float))
        elif self._kalman:
            self._step_ticks(np.asarray(delta, dtype=float), np.asarray(force, dtype=float))
        else:
            self._step_rls(delta, force, compiled)
        self._read_out()
        self._samples = (np.array(delta), np.array(force))
        self._pending[:] = True

    def step_row(self, i: int, delta: np.ndarray, force: np.ndarray) -> None:
        """One step's ticks on row ``i`` alone, ``delta`` (m) and ``force`` (N) of shape
        (ticks,); the other rows keep their state and their last :meth:`step`'s results. RLS
        rows only: the row's state runs in a single estimator of the batch's settings
        (``update_ticks``, the same numbers as a row of the batch: RLS updates are element-wise)
        and is written back. For a row that starts over within a step (an auto-reset env's
        reset observation, :class:`agents.features.VecMotionFeatures`)."""
        if self._lockin or self._kalman:
            raise ValueError(
                f"step_row: {type(self._fresh).__name__} rows step together only (RLS rows alone)"
            )
        est = self.batched
        single = copy.deepcopy(self._fresh)
        for key in _RLSBase._ROW_STATE:
            setattr(single, key, np.array(getattr(est, key)[i], copy=True))
        worst = single.update_ticks(delta, force)
        for key in _RLSBase._ROW_STATE:
            value = np.array(getattr(est, key), copy=True)
            value[i] = getattr(single, key)
            setattr(est, key, value)
        self._read_out()
        self._worst = np.array(self._worst, copy=True)
        self._worst[i] = worst
        if self._samples is None:
            n, t = len(self.rows), np.shape(delta)[0]
            self._samples = (np.full((n, t), np.nan), np.full((n, t), np.nan))
        d, f = (np.array(s, copy=True) for s in self._samples)
        d[i], f[i] = delta, force
        self._samples = (d, f)
        self._pending[i] = True

    def _step_rls(self, delta: np.ndarray, force: np.ndarray, compiled: bool) -> None:
        est = self.batched
        self._worst = rls_ticks(est, delta, force, compiled)

    def _step_lockin(self, d: np.ndarray, f: np.ndarray) -> None:
        est = self.batched
        if self.split is None and self._reset.any():
            if self._reset.all():
                est.reset()
            else:  # some rows start over, the others go on: their rings part
                self._split()
        self._reset[:] = False
        if self.split is None:
            good = np.isfinite(d) & np.isfinite(f)
            # each tick finite on every row or on none (LockInEstimator.update's condition)
            if np.all(good.all(axis=0) | ~good.any(axis=0)):
                self._step_ticks(d, f)
                return
            self._split()
        self._worst = np.array(
            [s.update_ticks(di, fi) for s, di, fi in zip(self.split, d, f, strict=True)]
        )

    def _step_ticks(self, d: np.ndarray, f: np.ndarray) -> None:
        """The batched estimator's ``update`` on each tick of (rows, ticks) samples, and each
        row's largest ``|error|`` (``update_ticks``)."""
        est = self.batched
        worst = lockin_ticks(est, d, f) if self._lockin else None
        if worst is not None:  # the lock-in's compiled ticks
            self._worst = worst
            return
        # tick-major: each tick's column contiguous
        d, f = np.ascontiguousarray(d.T), np.ascontiguousarray(f.T)
        worst = np.zeros(d.shape[1])
        for dk, fk in zip(d, f, strict=True):
            est.update(dk, fk)
            # Python's max(worst, |error|) of update_ticks (a NaN is never larger)
            err = np.abs(est.error)
            worst = np.where(err > worst, err, worst)
        self._worst = worst

    def _split(self) -> None:
        """One lock-in estimator per row, each in its row's state of the batched one (the
        rows reset since the last step in the fresh state)."""
        est = self.batched
        split = []
        for i in range(len(self.rows)):
            single = copy.deepcopy(self._fresh)
            if not self._reset[i]:
                for key in _LOCKIN_ROW_STATE:
                    setattr(single, key, np.array(getattr(est, key)[i], copy=True))
                for key in _LOCKIN_SHARED_STATE:
                    setattr(single, key, getattr(est, key))
            split.append(single)
        self.split = split

    def reset_row(self, i: int) -> None:
        """Row ``i`` back to its estimator's state after ``reset``."""
        if self._lockin:
            est = self.batched
            if self.split is not None:
                self.split[i].reset()
            elif est.n_updates or est.n_skipped:  # at the next step: the whole batch, or split
                self._reset[i] = True
            # else no sample since the batch's reset: the row is in its reset state
            self._stiffness = self._stiffness.copy()
            self._damping = self._damping.copy()
            self._error = self._error.copy()
            self._stiffness[i] = self._fresh.stiffness
            self._damping[i] = self._fresh.damping
            self._error[i] = self._fresh.error
        elif self._kalman:
            self.batched.reset_row(i)
            self._read_out()
        else:
            est, fresh = self.batched, self._fresh
            for key in _RLSBase._ROW_STATE:
                value = np.array(getattr(est, key), copy=True)
                value[i] = getattr(fresh, key)
                setattr(est, key, value)
            self._read_out()
        self._pending[i] = False


def share_estimators(policies: list) -> list[RowBatch]:
    """One :class:`RowBatch` for the estimators (RLS, lock-in or Kalman) of ``policies``
    (reference policies, or agents whose reference policy is their ``base``): all of them or
    none. Each policy's ``estimator`` becomes its row; the caller then runs
    :meth:`RowBatch.step` on every policy's probe samples before the policies act. Returns ``[batch]``, or ``[]`` when some
    estimator is not batchable (:meth:`RowBatch.batchable`) or their settings differ (each
    then keeps its own)."""
    # a residual agent's estimator is its reference policy's
    holders = [getattr(p, "base", None) or p for p in policies]
    ests = [getattr(h, "estimator", None) for h in holders]
    if not all(RowBatch.batchable(e) for e in ests):
        return []
    try:
        batch = RowBatch(ests)
    except ValueError:  # settings that differ: each keeps its own
        return []
    for h, row in zip(holders, batch.rows, strict=True):
        h.estimator = row
    return [batch]


def _same_samples(a, b) -> bool:
    """``np.array_equal(a, b, equal_nan=True)``, first as a byte comparison (a row's samples
    are a copy of the step's: the same bytes) and only when that fails by numpy."""
    if (
        isinstance(a, np.ndarray)
        and a.dtype.kind == "f"
        and a.dtype == b.dtype
        and a.shape == b.shape
        and a.tobytes() == b.tobytes()
    ):
        return True
    return bool(np.array_equal(a, b, equal_nan=True))


class _BatchRow:
    """Row ``i`` of a :class:`RowBatch`, used where one estimator was."""

    def __init__(self, batch: RowBatch, i: int):
        self._batch = batch
        self._i = i
        self.dt = batch.batched.dt

    def reset(self) -> None:
        self._batch.reset_row(self._i)

    def update_ticks(self, delta, force) -> float:
        b, i = self._batch, self._i
        if not b._pending[i]:
            raise RuntimeError(f"row {i}: update_ticks before its RowBatch.step")
        d, f = b._samples
        if not (_same_samples(delta, d[i]) and _same_samples(force, f[i])):
            raise RuntimeError(f"row {i}: update_ticks on other samples than RowBatch.step ran")
        b._pending[i] = False
        return float(b._worst[i])

    def update(self, delta, force):
        raise RuntimeError("a RowBatch row steps through RowBatch.step and update_ticks only")

    @property
    def error(self) -> np.ndarray:
        return self._batch._error[self._i]

    @property
    def stiffness(self) -> np.ndarray:
        return self._batch._stiffness[self._i]

    @property
    def damping(self) -> np.ndarray:
        return self._batch._damping[self._i]

    @property
    def stiffness_variance(self) -> np.ndarray:
        """The row's ``stiffness_variance`` after the last step, (N/m)^2: its estimator's bit
        for bit for the lock-in (element-wise), to rounding for RLS and Kalman rows (the
        batch's ``w^T P w`` sums in another order)."""
        return self._batch.stiffness_variance[self._i]

    @property
    def window_s(self) -> np.ndarray:
        """The row's lock-in ``window_s`` after the last step, s (``AttributeError`` for an
        estimator without one)."""
        return self._batch.window_s[self._i]
