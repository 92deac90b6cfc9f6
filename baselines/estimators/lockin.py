"""The gated lock-in estimator: synchronous demodulation at the probe's excitation frequency
with a polynomial nuisance (:class:`LockInEstimator`), and a step's ticks of one or a batch
in one numba kernel (:func:`lockin_ticks`, :mod:`baselines.estimators.kernels`)."""

from __future__ import annotations

import numpy as np

from baselines.estimators.base import _check_positive, _check_ticks, _compiled_ticks, _Estimator

__all__ = ["LockInEstimator", "lockin_ticks"]


def _rowdot(a: np.ndarray, m: np.ndarray) -> np.ndarray:
    """``a @ m.T`` for ``a`` of shape (..., L) and ``m`` of shape (K, L), row-invariant.

    ``out[..., k] = sum_l a[..., l] m[k, l]`` as an element-wise product and numpy's pairwise
    sum along the (contiguous) last axis, whose order of additions depends on ``L`` only: a
    row of a batch gives the same bits as the row alone. BLAS's matmul does not promise that
    (its blocking and kernels change with the batch size; measured: a (B, L) @ (L, 4) row
    differs from the (L,) @ (L, 4) one in the last bits), which would keep a batched
    :class:`LockInEstimator` from equalling its single estimators.
    """
    return np.sum(a[..., None, :] * m, axis=-1)


class LockInEstimator(_Estimator):
    """Synchronous (lock-in) demodulation at the probe's known excitation frequency, with a
    polynomial nuisance and residual gating.

    Over a window of ``L`` samples, a whole number of periods of ``f0``, displacement and
    force are each fitted by least squares with the in-phase and quadrature parts of the
    excitation plus a polynomial of degree ``detrend`` in time (the slow part the band-pass
    lets through: the controller's own response, surface motion)::

        x_k = a cos(w tau_k) + b sin(w tau_k) + sum_i c_i tau_k^i,   X = a - j b,
        w = 2 pi f0

    and for ``F = K d + C d'`` the ratio of the complex amplitudes is the complex stiffness:

        H = X_F / X_d = K + j w C   =>   K = Re H,   C = Im H / w

    (with ``detrend=None`` and a full window this is the plain lock-in: the window's whole
    periods null DC and the multiples of ``1 / (L T)``). Both channels see the same band-pass,
    whose complex gain at ``f0`` cancels in the ratio.

    Gating: a stiffness edge sends a broadband force step through the band-pass, a ringing
    hundreds of times the probe's own response that no short window rejects. Every tick the
    latest period of force is fitted the same way (degree 1); its residual power is compared
    with a running clean level, and above ``gate^2`` times that level the window restarts
    empty and the estimate is held until one clean period has been seen; the window then
    grows back to ``periods`` periods. The estimate re-converges about one period after the
    ringing has passed instead of averaging through it.

    Sources: the lock-in amplifier (Meade, *Lock-in amplifiers: principles and
    applications*, 1983); single-frequency transfer-function estimation with a polynomial
    trend (Pintelon & Schoukens, *System Identification: A Frequency Domain Approach*, 2nd
    ed., 2012, ch. 2).

    The fit runs when ``stiffness`` is read (an update only stores the sample), so reading
    once per step costs one fit. ``error`` is the latest period's residual RMS, N;
    ``stiffness_variance`` ``sigma_r^2 / (L |X_d|^2 / 2)`` ((N/m)^2; for white noise the
    least-squares bound ``2 sigma^2 / (L A^2)``).

    Parameters
    ----------
    dt : float
        Sample period ``T``, s.
    excitation_hz : float
        Probe excitation frequency ``f0``, Hz (paper: 20 Hz); ``1 / (f0 T)`` must be a whole
        number of samples.
    periods : int
        Whole periods of ``f0`` in the full window (default 8: 0.4 s at 20 Hz; measured by
        ``python -m baselines.studies.estimator_bench``: 4 periods leave 6.7 % median error on the
        softest cube, 8 periods 3.8 %, at equal edge re-convergence).
    detrend : int or None
        Degree of the polynomial nuisance (None: none).
    gate : float or None
        Residual-RMS ratio that restarts the window (None: no gating).
    noise_floor_n : float
        Floor of the clean residual level, N (about the band-passed sensor noise).
    min_displacement_m : float
        Below this fitted displacement amplitude the estimate is held (no excitation).
    max_gate_s : float or None
        Longest time without one clean period before the gate takes the present residual
        power as its clean level, s (default 0.3 s: an edge's ringing lasts about the 0.2 s
        band-pass plus a period; None: gate for ever). Inside ``predictive_ff`` the loop's
        own 8-18 Hz force content grows with the stiffness, and a 4x stiffer patch kept the
        gate shut for good and the estimate at the softer patch's value (a 4x under-estimate
        that destabilised the loop); under fixed gains it never triggers (the static bench's
        figures are the same with and without it).
    force_delay_s : float
        How much later the force channel reports than the displacement channel, s (the
        sensor's latency; default 0). A delay ``tau`` turns the ratio into
        ``H e^{-j w tau}``, whose real part ``K cos(w tau) + w C sin(w tau)`` mixes the
        damping into the stiffness; the estimate is rotated back, ``H = e^{j w tau} X_F / X_d``.
        On the PyBullet arm the wrist sensor reads the previous tick's contact
        (:func:`force_delay_s` of an env gives it): 1 ms, -7.2 degrees at 20 Hz, +2.4 % on
        ``K`` with the tissue's ``C = 2 ms K`` (measured by
        ``python -m baselines.studies.estimator_bench --diagnose``).
    batch_shape : tuple
        Leading shape of a batch of independent estimators.
    """

    def __init__(
        self,
        dt: float,
        excitation_hz: float = 20.0,
        periods: int = 8,
        detrend: int | None = 3,
        gate: float | None = 3.0,
        noise_floor_n: float = 1e-3,
        min_displacement_m: float = 1e-7,
        force_delay_s: float = 0.0,
        max_gate_s: float | None = 0.3,
        batch_shape: tuple[int, ...] = (),
    ):
        _check_positive("dt", dt)
        _check_positive("excitation_hz", excitation_hz)
        if excitation_hz >= 0.5 / dt:
            raise ValueError(f"excitation_hz={excitation_hz!r}: must be below 1/(2 dt)")
        period = 1.0 / (excitation_hz * dt)
        if abs(period - round(period)) > 1e-6 or round(period) < 4:
            raise ValueError(
                f"excitation_hz={excitation_hz!r}: a period must be a whole number >= 4 of "
                f"samples of dt={dt!r} (it is {period:.4g})"
            )
        if not (isinstance(periods, (int, np.integer)) and periods >= 1):
            raise ValueError(f"periods={periods!r}: must be an integer >= 1")
        if detrend is not None and not (
            isinstance(detrend, (int, np.integer)) and 0 <= detrend <= 5
        ):
            raise ValueError(f"detrend={detrend!r}: must be None or an integer 0..5")
        if gate is not None:
            _check_positive("gate", gate)
        _check_positive("noise_floor_n", noise_floor_n)
        _check_positive("min_displacement_m", min_displacement_m)
        if not (
            isinstance(force_delay_s, (int, float, np.integer, np.floating))
            and not isinstance(force_delay_s, (bool, np.bool_))
            and np.isfinite(force_delay_s)
            and 0.0 <= force_delay_s < 1.0 / excitation_hz
        ):
            raise ValueError(
                f"force_delay_s={force_delay_s!r}: must be a finite number in [0, 1 / excitation_hz)"
            )
        self.force_delay_s = float(force_delay_s)
        if max_gate_s is not None:
            _check_positive("max_gate_s", max_gate_s)
        self.max_gate_ticks = (
            np.iinfo(np.int64).max if max_gate_s is None else int(round(max_gate_s / dt))
        )
        # e^{j w tau}: undoes the force channel's delay at f0
        self._undelay = complex(np.exp(1j * 2.0 * np.pi * excitation_hz * self.force_delay_s))
        self.dt = float(dt)
        self.f0 = float(excitation_hz)
        self.omega = 2.0 * np.pi * self.f0
        self.period = int(round(period))
        self.periods = int(periods)
        self.window = self.period * self.periods
        self.detrend = None if detrend is None else int(detrend)
        self.gate = None if gate is None else float(gate)
        self.noise_floor_n = float(noise_floor_n)
        self.min_displacement_m = float(min_displacement_m)
        self.batch_shape = tuple(batch_shape)
        self._pinv: dict[tuple[int, int | None], np.ndarray] = {}
        self.reset()

    def _projector(self, length: int, degree: int | None) -> np.ndarray:
        """Rows of the least-squares solution for ``[cos, sin, 1, tau, ...]`` over ``length``
        samples (tau scaled to [-1, 1]); cached."""
        key = (length, degree)
        if key not in self._pinv:
            k = np.arange(length)
            cols = [np.cos(self.omega * self.dt * k), np.sin(self.omega * self.dt * k)]
            if degree is not None:
                tau = 2.0 * k / max(length - 1, 1) - 1.0
                cols += [tau**i for i in range(degree + 1)]
            x = np.column_stack(cols)
            self._pinv[key] = (np.linalg.pinv(x), x)
        return self._pinv[key]

    def reset(self) -> None:
        shape, n = self.batch_shape, self.window
        # doubled rings: the latest L samples are one contiguous slice
        self._d = np.zeros((*shape, 2 * n))
        self._f = np.zeros((*shape, 2 * n))
        self._pos = 0
        self._h = np.zeros(shape, dtype=complex)
        self._var = np.full(shape, np.inf)
        self._clean = np.zeros(shape, dtype=np.int64)
        self._level = np.full(shape, self.noise_floor_n**2)
        self._fitted = True
        self.error = np.zeros(shape)
        self.forgetting = np.ones(shape)
        self.gated = np.zeros(shape, dtype=bool)
        self._starved = np.zeros(shape, dtype=np.int64)
        self.n_updates = 0
        self.n_skipped = 0
        self.amplitude_m = np.zeros(shape)

    def update(self, delta, force):
        """One tick: band-passed (or raw) probe displacement ``delta`` (m), force (N).

        Unlike the RLS/KF updates this returns None: the window is fitted when ``stiffness``
        is read, so that reading once per step costs one fit.

        A non-finite sample is skipped (counted in ``n_skipped``). The estimators of a batch
        share the ring's position and the counts (``_pos``, ``n_updates``, ``n_skipped``), so
        a batched sample must be finite on every estimator or on none: one non-finite on some
        only raises ``ValueError`` (:class:`RowBatch` then steps its rows one by one)."""
        d = np.asarray(delta, dtype=float)
        f = np.asarray(force, dtype=float)
        good = np.isfinite(d) & np.isfinite(f)
        if not good.all():
            if good.any():
                raise ValueError(
                    f"delta/force: non-finite on {int((~good).sum())} of {good.size} estimators "
                    "of the batch (their windows share one position: all or none)"
                )
            self.n_skipped += 1
            return None
        n, p, pos = self.window, self.period, self._pos
        self._d[..., pos] = self._d[..., pos + n] = d
        self._f[..., pos] = self._f[..., pos + n] = f
        self._pos = (pos + 1) % n
        self.n_updates += 1
        end = pos + n + 1
        if self.n_updates >= p:
            # residual power of the latest period after its [cos, sin, 1, tau] fit
            proj, x = self._projector(p, 1)
            seg = self._f[..., end - p : end]
            resid = seg - _rowdot(_rowdot(seg, proj), x)
            power = np.mean(resid * resid, axis=-1)
            self.error = np.sqrt(power)
            if self.gate is not None:
                gated = power > self.gate**2 * self._level
                # no clean period for longer than max_gate_ticks (gated on and off): the
                # residual's level itself has changed (e.g. the loop's own force content grew
                # with the stiffness), not a transient: take the present power as the clean
                # level instead of gating for ever
                self._starved = np.where(self._clean >= p, 0, self._starved + 1)
                stuck = gated & (self._starved > self.max_gate_ticks)
                self.gated = gated & ~stuck
                # the clean level follows slowly (one full window), never below the floor
                alpha = 1.0 / n
                level = np.where(self.gated, self._level, (1 - alpha) * self._level + alpha * power)
                level = np.where(stuck, power, level)
                self._level = np.maximum(level, self.noise_floor_n**2)
            self._clean = np.where(self.gated, 0, np.minimum(self._clean + 1, n))
        else:
            self._clean = np.minimum(self._clean + 1, n)
        self._fitted = False
        return None

    def update_ticks(self, delta, force) -> float:
        """``update`` on each tick of a step in turn; returns the largest ``|error|`` (N).
        A single estimator whose step is all finite runs it as a batch of one in
        :func:`lockin_ticks`' numba kernel (bit for bit the numpy ``update``,
        ``tests/baselines/test_lockin.py``); otherwise, and for a batch, tick by tick."""
        if self.batch_shape != ():
            return super().update_ticks(delta, force)
        _check_ticks(delta, force)
        d = np.asarray(delta, dtype=float).reshape(1, -1)
        f = np.asarray(force, dtype=float).reshape(1, -1)
        worst = lockin_ticks(self, d, f)
        if worst is None:
            return super().update_ticks(delta, force)
        return float(worst[0])

    def _fit(self) -> None:
        n, p = self.window, self.period
        end = (self._pos - 1) % n + n + 1
        # the window: the clean samples, whole periods, at most `periods` of them
        length = (self._clean // p) * p
        h, var, amp = self._h.copy(), self._var.copy(), self.amplitude_m.copy()
        for m in np.unique(length):
            m = int(m)
            if m < p:
                continue
            sel = length == m
            proj, x = self._projector(m, self.detrend)
            dseg = self._d[..., end - m : end]
            fseg = self._f[..., end - m : end]
            bd = _rowdot(dseg, proj)
            bf = _rowdot(fseg, proj)
            # X = a - j b for both channels; H = e^{j w tau} X_F / X_d = K + j w C
            xd = bd[..., 0] - 1j * bd[..., 1]
            xf = (bf[..., 0] - 1j * bf[..., 1]) * self._undelay
            a = np.abs(xd)
            ok = sel & (a > self.min_displacement_m)
            safe = np.where(ok, xd, 1.0)
            h = np.where(ok, xf / safe, h)
            resid = fseg - _rowdot(bf, x)
            dof = max(m - x.shape[1], 1)
            sig2 = np.sum(resid * resid, axis=-1) / dof
            # var(Re H) = sigma_r^2 / (m |X_d|^2 / 2)
            var = np.where(ok, sig2 / (0.5 * m * np.abs(safe) ** 2), var)
            amp = np.where(sel, a, amp)
        self._h, self._var, self.amplitude_m = h, var, amp
        self._fitted = True

    @property
    def window_s(self) -> np.ndarray:
        """Length of the window the present estimate rests on, s: the clean samples since the
        gate last restarted the window, in whole periods, at most ``periods`` of them; 0 while
        fewer than one clean period has been seen (the estimate is then the one held from
        before). The estimate describes the band-passed channels over the last ``window_s``
        (:mod:`baselines.mapping` places a sample on the path with it)."""
        return np.asarray((self._clean // self.period) * self.period * self.dt)

    @property
    def complex_stiffness(self) -> np.ndarray:
        """``H = K + j w C`` (N/m)."""
        if not self._fitted:
            self._fit()
        return self._h

    @property
    def stiffness(self) -> np.ndarray:
        """``K = Re H`` (N/m)."""
        return np.asarray(np.real(self.complex_stiffness))

    @property
    def damping(self) -> np.ndarray:
        """``C = Im H / w`` (N s/m)."""
        return np.asarray(np.imag(self.complex_stiffness) / self.omega)

    @property
    def theta(self) -> np.ndarray:
        """``[A, B]`` of the bilinear model with this ``K`` and ``C`` (N/m):
        ``A = K + 2 C / T``, ``B = K - 2 C / T``."""
        k, c = self.stiffness, self.damping
        # A = K + 2 C / T ;  B = K - 2 C / T
        return np.stack((k + 2 * c / self.dt, k - 2 * c / self.dt), axis=-1)

    @property
    def covariance(self) -> np.ndarray:
        _ = self.complex_stiffness  # fits the window if a sample came in since
        return np.asarray(self._var)

    @property
    def stiffness_variance(self) -> np.ndarray:
        _ = self.complex_stiffness  # fits the window if a sample came in since
        return np.asarray(self._var)


#: the attributes of a lock-in estimator that change as it runs, per estimator of a batch
#: (leading batch axis) ...
_LOCKIN_ROW_STATE = (
    "_d",
    "_f",
    "_h",
    "_var",
    "_clean",
    "_level",
    "error",
    "forgetting",
    "gated",
    "_starved",
    "amplitude_m",
)
#: ... and shared by the estimators of a batch (the ring's position, the counts, whether
#: the window was fitted since the last sample)
_LOCKIN_SHARED_STATE = ("_pos", "n_updates", "n_skipped", "_fitted")


def lockin_ticks(est: LockInEstimator, d: np.ndarray, f: np.ndarray) -> np.ndarray | None:
    """One step's ticks of a lock-in estimator (``batch_shape`` ``()`` as a batch of one, or
    (rows,)) in :func:`baselines.estimators.kernels.lockin_ticks`: ``d`` (m), ``f`` (N) of
    shape (rows, ticks); returns each row's largest ``|error|`` (N), or None (nothing done)
    where the kernel does not apply -- samples of unequal shapes (the numpy path raises), a
    non-finite sample in the step, a period of more than 128 samples (numpy's pairwise sum is
    reproduced up to 128 terms), ``baselines.estimators.COMPILED_TICKS`` off -- and the numpy
    ``update`` must run tick by tick."""
    n, p = est.window, est.period
    if not (
        _compiled_ticks()
        and p <= 128
        and d.shape == f.shape
        and np.isfinite(d).all()
        and np.isfinite(f).all()
    ):
        return None
    from baselines.estimators import kernels

    shape = est.batch_shape
    rows = d.shape[0]
    state = {
        key: np.array(getattr(est, key), dtype=dtype, copy=True).reshape(rows, *tail)
        for key, dtype, tail in (
            ("_d", float, (2 * n,)),
            ("_f", float, (2 * n,)),
            ("_level", float, ()),
            ("_starved", np.int64, ()),
            ("_clean", np.int64, ()),
            ("gated", bool, ()),
            ("error", float, ()),
        )
    }
    proj, x = est._projector(p, 1)
    worst = np.zeros(rows)
    est._pos, est.n_updates = kernels.lockin_ticks(
        np.ascontiguousarray(d, dtype=float),
        np.ascontiguousarray(f, dtype=float),
        state["_d"],
        state["_f"],
        est._pos,
        est.n_updates,
        n,
        p,
        np.ascontiguousarray(proj),
        np.ascontiguousarray(x),
        est.gate is not None,
        0.0 if est.gate is None else est.gate**2,
        est.max_gate_ticks,
        est.noise_floor_n**2,
        state["_level"],
        state["_starved"],
        state["_clean"],
        state["gated"],
        state["error"],
        worst,
    )
    for key, value in state.items():
        value = value.reshape((*shape, *value.shape[1:]))
        # a single estimator's scalars as numpy scalars, as its numpy update leaves them
        setattr(est, key, value[()] if value.ndim == 0 else value)
    if d.shape[1]:
        est._fitted = False
    return worst
