"""Recursive least squares on the bilinear model (:mod:`baselines.estimators.base`): the
paper's adaptive forgetting (:class:`RLSAdaptiveForgetting`, its Sec. IV-B/C) and a fixed
exponential forgetting (:class:`RLSExponentialForgetting`), and a step's ticks of a batch of
them in the numba kernels (:func:`rls_ticks`, :mod:`baselines.estimators.kernels`).

Units. The probe moves ~5e-5 m, so ``phi^T phi`` is ~1e-9 m^2 and a covariance of order 1
barely moves the estimate (measured: plain RLS with ``P0 = 1e6`` reaches 1 109 of 2 000 N/m
after 0.5 s). The estimators therefore work on a normalised regressor ``phi / d_s`` and output
``y / F_s`` (``d_s = displacement_scale_m``, ``F_s = force_scale_n``), in which ``P0``, ``g J``
and ``e0`` have sensible magnitudes; ``theta`` is mapped back to SI on output. With both scales
1 the equations are the paper's verbatim (preset ``"paper"``). Updates accept arrays with a
leading batch shape (one estimator per environment, no Python loop).
"""

from __future__ import annotations

import numpy as np

from baselines.estimators.base import (
    _check_positive,
    _check_ticks,
    _compiled_ticks,
    _Estimator,
)

__all__ = [
    "MAX_ABS_DELTA_M",
    "MAX_ABS_FORCE_N",
    "PRESETS",
    "balanced_j",
    "RLSAdaptiveForgetting",
    "RLSExponentialForgetting",
    "rls_ticks",
]

#: the default bound on a sample's band-passed probe displacement, m: the probe moves about
#: 5e-5 m, so a larger sample is a fault, skipped like a NaN (``max_abs_delta_m``)
MAX_ABS_DELTA_M = 1.0

#: the default bound on a sample's band-passed force, N: far beyond the wrist sensor's
#: +/- 290 N range (``SensorConfig.saturation_n``), skipped like a NaN (``max_abs_force_n``)
MAX_ABS_FORCE_N = 1e4

#: Named parameter sets of :class:`RLSAdaptiveForgetting`.
PRESETS = {
    # the paper's literal values on raw SI signals: mu_k = tanh(|e_k|) with e0 = 1 N,
    # P0 = 1e6 I, g = 1e3, J = I. On a 0.05 mm probe this freezes the estimate (the residual
    # is ~0.02 N, so mu ~ 0.02 and P collapses to g J, whose gain g phi^T phi ~ 1e-6 is nil).
    "paper": dict(displacement_scale_m=1.0, force_scale_n=1.0, p0=1e6, g=1e3, e0=1.0),
    # normalised: residuals above ~5 mN (a few times the band-passed sensor noise) switch
    # forgetting on; g J (balanced J, see balanced_j) sets a memory of ~0.1 s
    "default": dict(displacement_scale_m=1e-5, force_scale_n=1e-2, p0=1e3, g=2e-3, e0=0.005),
}


def balanced_j(excitation_hz: float, dt: float) -> np.ndarray:
    """``J`` that adapts both parameter directions at the same rate.

    At ``f`` Hz sampled every ``T`` s consecutive displacements are nearly equal, so the
    regressor ``[d_k, d_{k-1}]`` excites ``[1, 1]`` (the stiffness ``A + B``) strongly and
    ``[1, -1]`` (the damping) only by ``tan^2(w T / 2)``, ``w = 2 pi f``. With ``J = I`` the
    damping direction then adapts ~250x slower at 20 Hz / 1 kHz and its error ripples into
    the stiffness estimate; ``J = s s^T + w w^T / tan^2(w T / 2)`` (``s, w`` the unit vectors
    along ``[1, 1]`` and ``[1, -1]``) evens that out: on noiseless 20 Hz data K is back within
    1 % of a doubled K in 0.35 s, against still off after 1 s with ``J = I``
    (``tests/baselines/test_baselines.py::test_balanced_j_adapts_faster_than_identity_after_a_stiffness_step``).
    """
    s = np.array([1.0, 1.0]) / np.sqrt(2.0)
    w = np.array([1.0, -1.0]) / np.sqrt(2.0)
    half = np.pi * excitation_hz * dt
    return np.outer(s, s) + np.outer(w, w) / np.tan(half) ** 2


class _RLSBase(_Estimator):
    """Shared state and bookkeeping of the recursive least-squares estimators.

    Every subclass's ``update`` skips non-finite samples and samples beyond the bounds
    ``max_abs_delta_m`` (m) and ``max_abs_force_n`` (N) (:meth:`_skip_nonfinite`); how many
    each estimator of the batch skipped is ``n_skipped``."""

    #: the state a skipped sample leaves unchanged
    _STATE = ("_theta", "P", "error", "forgetting", "_e2")

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        if "update" in cls.__dict__:
            cls.update = _RLSBase._skip_nonfinite(cls.__dict__["update"])

    @staticmethod
    def _skip_nonfinite(update):
        """Wrap an RLS ``update`` so that a non-finite sample leaves the estimate as it was.

        Where ``delta`` or ``force`` is NaN, infinite or absurd (``|delta| > max_abs_delta_m``
        or ``|force| > max_abs_force_n``) the estimator's state (``theta``, ``P``, ``error``,
        ``forgetting``) is kept, the sample is counted in ``n_skipped`` and the next sample
        only refills the regressor's previous value (``phi_k = [d_k, d_{k-1}]`` needs two good
        samples in a row). One bad sample otherwise turns ``K`` into NaN for good (a finite
        1e154 squares to infinity in ``phi P phi^T``)."""

        import functools

        @functools.wraps(update)
        def wrapper(self, delta, force):
            d = np.asarray(delta, dtype=float)
            f = np.asarray(force, dtype=float)
            bad = ~self.usable(d, f)
            hold = bad | self._stale
            if not hold.any():
                return update(self, d, f)
            hold = np.broadcast_to(hold, self.batch_shape)
            bad = np.broadcast_to(bad, self.batch_shape)
            kept = {k: np.array(getattr(self, k), copy=True) for k in _RLSBase._STATE}
            update(self, np.where(bad, 0.0, d), np.where(bad, 0.0, f))
            for k, old in kept.items():
                new = np.asarray(getattr(self, k))
                mask = hold.reshape(hold.shape + (1,) * (new.ndim - hold.ndim))
                setattr(self, k, np.where(mask, old, new))
            self.n_skipped = self.n_skipped + bad
            self._stale = bad.copy()
            return self.stiffness

        return wrapper

    def __init__(
        self,
        dt: float,
        p0: float,
        displacement_scale_m: float,
        force_scale_n: float,
        batch_shape: tuple[int, ...],
        theta0: tuple[float, float] | None,
        max_abs_delta_m: float = MAX_ABS_DELTA_M,
        max_abs_force_n: float = MAX_ABS_FORCE_N,
    ):
        _check_positive("dt", dt)
        _check_positive("p0", p0)
        _check_positive("max_abs_delta_m", max_abs_delta_m)
        _check_positive("max_abs_force_n", max_abs_force_n)
        self.max_abs_delta_m = float(max_abs_delta_m)
        self.max_abs_force_n = float(max_abs_force_n)
        _check_positive("displacement_scale_m", displacement_scale_m)
        _check_positive("force_scale_n", force_scale_n)
        self.dt = float(dt)
        self.p0 = float(p0)
        self.d_s = float(displacement_scale_m)
        self.f_s = float(force_scale_n)
        self.batch_shape = tuple(batch_shape)
        self._theta0 = (
            np.zeros(2) if theta0 is None else np.asarray(theta0, float) * self.d_s / self.f_s
        )
        self.reset()

    def reset(self) -> None:
        shape = self.batch_shape
        self._theta = np.broadcast_to(self._theta0, (*shape, 2)).copy()
        self.P = np.broadcast_to(self.p0 * np.eye(2), (*shape, 2, 2)).copy()
        self._d_prev = np.zeros(shape)
        self._f_prev = np.zeros(shape)
        self.error = np.zeros(shape)
        self.forgetting = np.ones(shape)
        self._e2 = np.full(shape, 1.0)
        self.n_updates = 0
        self.n_skipped = np.zeros(shape, dtype=int)
        self._stale = np.zeros(shape, dtype=bool)

    def usable(self, delta, force) -> np.ndarray:
        """Where a sample is one the estimator takes: ``delta`` (m) and ``force`` (N) finite
        and within ``max_abs_delta_m`` and ``max_abs_force_n`` (elementwise, a bool array;
        NaN compares False, so one comparison each covers both)."""
        return (np.abs(delta) <= self.max_abs_delta_m) & (np.abs(force) <= self.max_abs_force_n)

    @property
    def skipped_samples(self) -> np.ndarray:
        """``n_skipped``: the samples each estimator of the batch skipped (non-finite or
        beyond the bounds)."""
        return self.n_skipped

    def _regress(self, delta: np.ndarray, force: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        delta = np.asarray(delta, dtype=float)
        force = np.asarray(force, dtype=float)
        # phi_k = [d_k, d_{k-1}] / d_s ;  y_k = (F_k + F_{k-1}) / F_s
        phi = np.stack((delta, self._d_prev), axis=-1) / self.d_s
        y = (force + self._f_prev) / self.f_s
        self._d_prev = delta
        self._f_prev = force
        return phi, y

    def _gain_step(self, phi: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The RLS measurement update; returns the a-priori error and ``P_bar``."""
        P = self.P
        # e_k = y_k - phi_k theta_k   (a-priori residual)
        e = y - np.einsum("...i,...i->...", phi, self._theta)
        # P_bar = (P^-1 + phi^T phi)^-1 = P - P phi^T phi P / (1 + phi P phi^T)   (inversion lemma)
        p_phi = np.einsum("...ij,...j->...i", P, phi)
        denom = 1.0 + np.einsum("...i,...i->...", phi, p_phi)
        p_bar = P - p_phi[..., :, None] * p_phi[..., None, :] / denom[..., None, None]
        # theta_{k+1} = theta_k + P_bar phi^T e_k
        self._theta = self._theta + np.einsum("...ij,...j->...i", p_bar, phi) * e[..., None]
        self.error = e * self.f_s
        self._e2 = 0.99 * self._e2 + 0.01 * e * e
        self.n_updates += 1
        return e, p_bar

    #: the running state that has the batch's shape (a batch of one adds its axis)
    _ROW_STATE = (
        "_theta",
        "P",
        "_d_prev",
        "_f_prev",
        "error",
        "forgetting",
        "_e2",
        "n_skipped",
        "_stale",
    )

    def update_ticks(self, delta, force) -> float:
        """``update`` on each tick of a step in turn (``delta`` (m), ``force`` (N): equal-length
        sequences); returns the largest ``|error|`` of the step (N), NaN residuals ignored.

        A single estimator (``batch_shape`` ``()``) runs its ticks as a batch of one through
        :func:`rls_ticks`'s numba kernels, bit for bit the numpy ``update``
        (``tests/leaderboard/test_batched_eval.py``; ``rls_step`` of ``python -m leaderboard.timing`` times
        both); a batch runs ``update``
        tick by tick."""
        if self.batch_shape != () or not _compiled_ticks():
            return super().update_ticks(delta, force)
        _check_ticks(delta, force)
        d = np.asarray(delta, dtype=float).reshape(1, -1)
        f = np.asarray(force, dtype=float).reshape(1, -1)
        for key in self._ROW_STATE:
            setattr(self, key, np.asarray(getattr(self, key))[None])
        self.batch_shape = (1,)
        try:
            worst = rls_ticks(self, d, f)
        finally:
            self.batch_shape = ()
            for key in self._ROW_STATE:
                setattr(self, key, getattr(self, key)[0, ...])
        return float(worst[0])

    @property
    def theta(self) -> np.ndarray:
        """``[A, B]`` in SI units (N/m)."""
        return self._theta * (self.f_s / self.d_s)

    @property
    def covariance(self) -> np.ndarray:
        """``P`` in normalised units (shape batch + (2, 2))."""
        return self.P

    @property
    def stiffness_variance(self) -> np.ndarray:
        """Uncertainty of ``K``, (N/m)^2: ``s^2 w^T P w sigma_e^2`` with ``w = [1/2, 1/2]``,
        ``s = F_s / d_s`` and ``sigma_e^2`` a running mean of the squared residual."""
        w = np.array([0.5, 0.5])
        wpw = np.einsum("i,...ij,j->...", w, self.P, w)
        return (self.f_s / self.d_s) ** 2 * wpw * self._e2


class RLSAdaptiveForgetting(_RLSBase):
    """The paper's estimator: RLS with an adaptive forgetting factor (paper Sec. IV-B/C).

    ::

        P_bar_{k+1} = (P_k^-1 + phi_k^T phi_k)^-1
        theta_{k+1} = theta_k + P_bar_{k+1} phi_k^T (y_k - phi_k theta_k)
        P_{k+1}     = mu_k P_bar_{k+1} + g J,      mu_k = tanh(|y_k - phi_k theta_k| / e0)

    Small residuals give ``mu ~ 0``: ``P`` shrinks to ``g J`` and the estimate averages with
    a memory set by ``g J``; large residuals (a stiffness change) give ``mu ~ 1``: ``P`` grows
    and the estimate re-converges fast. ``mu`` is clipped to ``mu_bounds`` (``0 < mu < 1``
    keeps ``P`` bounded, Milek 1995); ``mu_bounds=(1, 1)`` with ``g=0`` is plain RLS.

    Parameters
    ----------
    dt : float
        Sample period ``T``, s.
    p0 : float
        Initial covariance ``P_0 = p0 I`` (normalised units).
    g : float
        Covariance floor gain ``g`` (``0 <= g``; the paper's ``g_k < g_bar``).
    J : array (2, 2) or "balanced", optional
        Positive-definite ``J``. Default ``"balanced"`` (:func:`balanced_j` for
        ``excitation_hz``) with the ``"default"`` preset, ``I`` with ``"paper"``.
    excitation_hz : float
        Probe excitation frequency for the balanced ``J``, Hz (paper: 20 Hz).
    e0 : float
        Residual scale of the forgetting law, N. The paper uses ``tanh(|e|)``, i.e. 1 N.
    mu_bounds : (float, float)
        Clip of ``mu_k``, ``0 <= low <= high <= 1``.
    displacement_scale_m, force_scale_n : float
        Normalisation ``d_s`` (m) and ``F_s`` (N); 1 and 1 are the paper's raw signals.
    preset : {"default", "paper"}, optional
        Start from a named parameter set (:data:`PRESETS`); explicit keywords override it.
    batch_shape : tuple
        Leading shape of a batch of independent estimators.
    theta0 : (float, float), optional
        Initial ``[A, B]`` in N/m.
    max_abs_delta_m, max_abs_force_n : float
        A sample with ``|delta|`` above ``max_abs_delta_m`` (m) or ``|force|`` above
        ``max_abs_force_n`` (N) is skipped as a non-finite one is (counted in ``n_skipped``):
        defaults :data:`MAX_ABS_DELTA_M`, :data:`MAX_ABS_FORCE_N`, which no sample of a
        working probe or sensor reaches.
    """

    def __init__(
        self,
        dt: float,
        p0: float | None = None,
        g: float | None = None,
        J: np.ndarray | str | None = None,
        e0: float | None = None,
        mu_bounds: tuple[float, float] = (1e-6, 0.999),
        displacement_scale_m: float | None = None,
        force_scale_n: float | None = None,
        preset: str = "default",
        batch_shape: tuple[int, ...] = (),
        theta0: tuple[float, float] | None = None,
        excitation_hz: float = 20.0,
        max_abs_delta_m: float = MAX_ABS_DELTA_M,
        max_abs_force_n: float = MAX_ABS_FORCE_N,
    ):
        if preset not in PRESETS:
            raise ValueError(f"preset={preset!r}: must be one of {sorted(PRESETS)}")
        _check_positive("dt", dt)
        base = PRESETS[preset]
        p0 = base["p0"] if p0 is None else p0
        g = base["g"] if g is None else g
        e0 = base["e0"] if e0 is None else e0
        d_s = base["displacement_scale_m"] if displacement_scale_m is None else displacement_scale_m
        f_s = base["force_scale_n"] if force_scale_n is None else force_scale_n
        if not (np.isfinite(g) and g >= 0):
            raise ValueError(f"g={g!r}: must be a finite number >= 0")
        _check_positive("e0", e0)
        lo, hi = mu_bounds
        if not (0.0 <= lo <= hi <= 1.0):
            raise ValueError(f"mu_bounds={mu_bounds!r}: must satisfy 0 <= low <= high <= 1")
        if J is None:
            J = "balanced" if preset == "default" else np.eye(2)
        if isinstance(J, str):
            if J != "balanced":
                raise ValueError(f"J={J!r}: must be a 2x2 matrix or 'balanced'")
            _check_positive("excitation_hz", excitation_hz)
            if excitation_hz >= 0.5 / dt:
                raise ValueError(f"excitation_hz={excitation_hz!r}: must be below 1/(2 dt)")
            J = balanced_j(excitation_hz, dt)
        J = np.asarray(J, dtype=float)
        if J.shape != (2, 2) or not np.allclose(J, J.T) or np.any(np.linalg.eigvalsh(J) <= 0):
            raise ValueError(f"J={J.tolist()!r}: must be a symmetric positive-definite 2x2 matrix")
        self.g = float(g)
        self.J = J
        self.e0 = float(e0)
        self.mu_bounds = (float(lo), float(hi))
        super().__init__(dt, p0, d_s, f_s, batch_shape, theta0, max_abs_delta_m, max_abs_force_n)

    def update(self, delta, force):
        """One tick: band-passed probe displacement ``delta`` (m) and force ``force`` (N)."""
        phi, y = self._regress(delta, force)
        e, p_bar = self._gain_step(phi, y)
        # mu_k = tanh(|e_k| / e0), clipped to the bounds   (e0 in N: e is normalised by F_s)
        mu = np.clip(np.tanh(np.abs(e) * self.f_s / self.e0), *self.mu_bounds)
        self.forgetting = mu
        # P_{k+1} = mu_k P_bar_{k+1} + g J
        self.P = mu[..., None, None] * p_bar + self.g * self.J
        return self.stiffness


class RLSExponentialForgetting(_RLSBase):
    """RLS with a fixed exponential forgetting factor ``lambda``::

        P_{k+1} = P_bar_{k+1} / lambda

    with the trace of ``P`` capped at ``p_max`` (without excitation ``P`` would otherwise grow
    as ``lambda^-k``: covariance wind-up). Samples beyond ``max_abs_delta_m`` (m) or
    ``max_abs_force_n`` (N), or non-finite, are skipped (see :class:`RLSAdaptiveForgetting`).
    """

    def __init__(
        self,
        dt: float,
        lam: float = 0.995,
        p0: float = 1e3,
        p_max: float = 1e4,
        displacement_scale_m: float = 1e-5,
        force_scale_n: float = 1e-2,
        batch_shape: tuple[int, ...] = (),
        theta0: tuple[float, float] | None = None,
        max_abs_delta_m: float = MAX_ABS_DELTA_M,
        max_abs_force_n: float = MAX_ABS_FORCE_N,
    ):
        if not (0.0 < lam <= 1.0):
            raise ValueError(f"lam={lam!r}: must lie in (0, 1]")
        _check_positive("p_max", p_max)
        self.lam = float(lam)
        self.p_max = float(p_max)
        super().__init__(
            dt,
            p0,
            displacement_scale_m,
            force_scale_n,
            batch_shape,
            theta0,
            max_abs_delta_m,
            max_abs_force_n,
        )
        self.forgetting = np.full(self.batch_shape, self.lam)

    def update(self, delta, force):
        phi, y = self._regress(delta, force)
        _, p_bar = self._gain_step(phi, y)
        # P_{k+1} = P_bar_{k+1} / lambda, trace capped at p_max
        P = p_bar / self.lam
        trace = np.trace(P, axis1=-2, axis2=-1)
        scale = np.minimum(1.0, self.p_max / np.maximum(trace, 1e-300))
        self.P = P * scale[..., None, None]
        self.forgetting = np.full(self.batch_shape, self.lam)
        return self.stiffness


def rls_ticks(est: _RLSBase, delta, force, compiled: bool = True) -> np.ndarray:
    """One step's ticks of a batched RLS estimator ``est`` (``batch_shape`` (rows,)):
    ``delta`` (m) and ``force`` (N) of shape (rows, ticks); returns each row's largest
    ``|error|`` (N; NaN never counts, as in ``update_ticks``). ``compiled``: each tick in the
    numba kernels of :mod:`baselines.estimators.kernels` (the same operations, bit for bit; a
    tick with a sample the estimator skips (non-finite or beyond its bounds, see
    :meth:`_RLSBase.usable`), or after one, takes the estimator's numpy ``update``), else
    the numpy ``update``."""
    # tick-major: each tick's column contiguous
    d = np.ascontiguousarray(np.asarray(delta, dtype=float).T)
    f = np.ascontiguousarray(np.asarray(force, dtype=float).T)
    n = d.shape[1]
    worst = np.zeros(n)
    if d.shape[0] == 0:
        return worst
    if compiled and not est._stale.any() and est.usable(d, f).all():
        return _rls_ticks_finite(est, d, f, worst)
    if compiled:
        from baselines.estimators import kernels

        kernels.as_state(est)
        p_bar = np.empty((n, 2, 2))
        e = np.empty(n)
        adaptive = isinstance(est, RLSAdaptiveForgetting)
        gj = est.g * est.J if adaptive else None
    for k in range(d.shape[0]):
        dk, fk = d[k], f[k]
        if not compiled or est._stale.any() or not est.usable(dk, fk).all():
            est.update(dk, fk)
            if compiled:
                kernels.as_state(est)
        else:
            kernels.rls_gain_tick(
                dk,
                fk,
                est._d_prev,
                est._f_prev,
                est._theta,
                est.P,
                est._e2,
                p_bar,
                e,
                est.d_s,
                est.f_s,
            )
            est.error = e * est.f_s
            est.n_updates += 1
            if adaptive:
                # mu_k = tanh(|e_k| / e0), clipped (numpy's tanh: see .kernels)
                mu = np.clip(np.tanh(np.abs(e) * est.f_s / est.e0), *est.mu_bounds)
                est.forgetting = mu
                kernels.rls_adaptive_cov(mu, p_bar, gj, est.P)
            else:
                kernels.rls_exp_cov(p_bar, est.lam, est.p_max, est.P)
                est.forgetting = np.full(est.batch_shape, est.lam)
        # Python's max(worst, |e|): |e| only where it is larger (a NaN never is)
        err = np.abs(est.error)
        worst = np.where(err > worst, err, worst)
    return worst


def _rls_ticks_finite(est: _RLSBase, d: np.ndarray, f: np.ndarray, worst: np.ndarray):
    """:func:`rls_ticks` of a step whose samples are all usable (and no row stale), tick-major
    ``d``, ``f`` (ticks, rows): three kernel calls and numpy's ``tanh`` a tick."""
    from baselines.estimators import kernels

    kernels.as_state(est)
    n = d.shape[1]
    p_bar = np.empty((n, 2, 2))
    e = np.empty(n)
    error = np.empty(n)
    args = (est._d_prev, est._f_prev, est._theta, est.P, est._e2, p_bar, e, est.d_s, est.f_s)
    if isinstance(est, RLSAdaptiveForgetting):
        gj = est.g * est.J
        lo, hi = est.mu_bounds
        t = np.empty(n)
        mu = np.empty(n)
        for dk, fk in zip(d, f, strict=True):
            kernels.rls_gain_tick(dk, fk, *args)
            # mu_k = tanh(|e_k| / e0), clipped (numpy's tanh: see .kernels)
            kernels.rls_tanh_argument(e, est.f_s, est.e0, t)
            np.tanh(t, out=t)
            kernels.rls_adaptive_finish(t, lo, hi, p_bar, gj, est.P, e, est.f_s, error, mu, worst)
        est.forgetting = mu
    else:
        for dk, fk in zip(d, f, strict=True):
            kernels.rls_gain_tick(dk, fk, *args)
            kernels.rls_exp_finish(p_bar, est.lam, est.p_max, est.P, e, est.f_s, error, worst)
        est.forgetting = np.full(est.batch_shape, est.lam)
    est.error = error
    est.n_updates += d.shape[0]
    return worst
