"""Online stiffness estimators for the probe channel (the paper's Sec. IV-B/C and standard
alternatives).

All share the paper's discrete model: the bilinear (Tustin) transform of ``F = K d + D d'``,

    F_k + F_{k-1} = A d_k + B d_{k-1},   A = (2D + T K) / T,   B = (-2D + T K) / T
    =>  K = (A + B) / 2,   D = T (A - B) / 4

in regressor form ``y_k = phi_k theta`` with ``phi_k = [d_k, d_{k-1}]``, ``y_k = F_k + F_{k-1}``,
``theta = [A, B]``. ``d`` is the band-passed probe shaft displacement (m) and ``F`` the
band-passed wrist force (N), one sample per tick of period ``T = dt`` (s).

Units. The probe moves ~5e-5 m, so ``phi^T phi`` is ~1e-9 m^2 and a covariance of order 1
barely moves the estimate (measured: plain RLS with ``P0 = 1e6`` reaches 1 109 of 2 000 N/m
after 0.5 s). The estimators therefore work on a normalised regressor ``phi / d_s`` and output
``y / F_s`` (``d_s = displacement_scale_m``, ``F_s = force_scale_n``), in which ``P0``, ``g J``
and ``e0`` have sensible magnitudes; ``theta`` is mapped back to SI on output. With both scales
1 the equations are the paper's verbatim (preset ``"paper"``).

Every estimator is constructed with ``dt`` first, takes ``update(delta, force)`` one tick at a
time, and exposes ``stiffness`` (N/m), ``damping`` (N s/m), ``theta`` (SI), ``covariance``
(normalised units), ``stiffness_variance`` ((N/m)^2), ``forgetting`` (the current factor) and
``error`` (the last a-priori residual, N). Updates accept arrays with a leading batch shape
for the RLS variants (one estimator per environment, no Python loop).
"""

from __future__ import annotations

import copy
from collections import deque

import numpy as np
from filterpy.kalman import KalmanFilter

__all__ = [
    "RLSAdaptiveForgetting",
    "RLSExponentialForgetting",
    "RowBatch",
    "share_estimators",
    "KalmanRandomWalk",
    "BatchLeastSquares",
    "LockInEstimator",
    "PRESETS",
    "make_estimator",
    "ESTIMATORS",
    "theta_to_kd",
    "balanced_j",
    "estimate_record",
    "scale_to_tool",
    "force_delay_s",
]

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


def theta_to_kd(theta: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """``K = (A + B) / 2`` (N/m) and ``D = T (A - B) / 4`` (N s/m) from ``theta = [A, B]``."""
    a, b = theta[..., 0], theta[..., 1]
    return (a + b) / 2.0, dt * (a - b) / 4.0


def scale_to_tool(stiffness_probe_n_per_m, tool_radius_m: float, probe_radius_m: float):
    """The paper's scaling of the probe's stiffness to the tool: ``K_tool = (R / r) K_probe``
    (exact for the linear law; for Hertz the ratio is ``sqrt(R / r)`` at equal depth)."""
    _check_positive("tool_radius_m", tool_radius_m)
    _check_positive("probe_radius_m", probe_radius_m)
    return np.asarray(stiffness_probe_n_per_m) * (tool_radius_m / probe_radius_m)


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


def _check_positive(name: str, value: float) -> None:
    number = isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(
        value, (bool, np.bool_)
    )
    if not (number and np.isfinite(value) and value > 0):
        raise ValueError(f"{name}={value!r}: must be a finite number > 0")


#: RLS and lock-in estimators run ``update_ticks`` (and a RowBatch its step) in the compiled
#: kernels (False: numpy's ``update`` tick by tick, the reference they are tested against)
COMPILED_TICKS = True


class _Estimator:
    """``K`` and ``D`` from ``theta = [A, B]`` (every estimator here defines ``theta``, SI)."""

    dt: float

    @property
    def stiffness(self) -> np.ndarray:
        """Estimated probe stiffness ``K = (A + B) / 2`` (N/m)."""
        return np.asarray(theta_to_kd(self.theta, self.dt)[0])

    @property
    def damping(self) -> np.ndarray:
        """Estimated probe damping ``D = T (A - B) / 4`` (N s/m)."""
        return np.asarray(theta_to_kd(self.theta, self.dt)[1])

    def update_ticks(self, delta, force) -> float:
        """``update`` on each tick of a step in turn (``delta`` (m), ``force`` (N): equal-length
        sequences; ``ValueError`` before any update otherwise); returns the largest
        ``|error|`` of the step (N), NaN residuals ignored (Python's ``max``)."""
        _check_ticks(delta, force)
        worst = 0.0
        for d, f in zip(delta, force, strict=True):
            self.update(d, f)
            worst = max(worst, abs(float(self.error)))
        return worst


def _check_ticks(delta, force) -> None:
    """``ValueError`` naming both lengths unless a step's ``delta`` and ``force`` have as many
    samples (checked before any update, so nothing is half done)."""
    nd, nf = np.size(delta), np.size(force)
    if nd != nf:
        raise ValueError(
            f"delta has {nd} samples and force {nf}: a step's samples must be equal in number"
        )


class _RLSBase(_Estimator):
    """Shared state and bookkeeping of the recursive least-squares estimators.

    Every subclass's ``update`` skips non-finite samples (:meth:`_skip_nonfinite`); how many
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

        Where ``delta`` or ``force`` is NaN or infinite the estimator's state (``theta``, ``P``,
        ``error``, ``forgetting``) is kept, the sample is counted in ``n_skipped`` and the next
        sample only refills the regressor's previous value (``phi_k = [d_k, d_{k-1}]`` needs two
        good samples in a row). One bad sample otherwise turns ``K`` into NaN for good."""

        import functools

        @functools.wraps(update)
        def wrapper(self, delta, force):
            d = np.asarray(delta, dtype=float)
            f = np.asarray(force, dtype=float)
            bad = ~(np.isfinite(d) & np.isfinite(f))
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
    ):
        _check_positive("dt", dt)
        _check_positive("p0", p0)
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
        if self.batch_shape != () or not COMPILED_TICKS:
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
        super().__init__(dt, p0, d_s, f_s, batch_shape, theta0)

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
    as ``lambda^-k``: covariance wind-up).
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
    ):
        if not (0.0 < lam <= 1.0):
            raise ValueError(f"lam={lam!r}: must lie in (0, 1]")
        _check_positive("p_max", p_max)
        self.lam = float(lam)
        self.p_max = float(p_max)
        super().__init__(dt, p0, displacement_scale_m, force_scale_n, batch_shape, theta0)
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


class KalmanRandomWalk(_Estimator):
    """Kalman filter on ``theta`` as a random walk (``filterpy.kalman.KalmanFilter``)::

        theta_{k+1} = theta_k + w_k,  w ~ N(0, q I);   y_k = phi_k theta_k + v_k,  v ~ N(0, r)

    in normalised units; ``P`` is capped at trace ``p_max`` so it stays bounded without
    excitation. One stream (no batch).

    Parameters
    ----------
    dt : float
        Sample period, s.
    q : float
        Process noise of the parameters per tick (normalised units).
    r : float
        Measurement noise variance of ``y`` (normalised units).
    p0, p_max : float
        Initial covariance ``p0 I`` and the cap on its trace.
    """

    def __init__(
        self,
        dt: float,
        q: float = 2e-3,
        r: float = 0.5,
        p0: float = 1e3,
        p_max: float = 1e4,
        displacement_scale_m: float = 1e-5,
        force_scale_n: float = 1e-2,
        theta0: tuple[float, float] | None = None,
    ):
        for name, v in (
            ("dt", dt),
            ("q", q),
            ("r", r),
            ("p0", p0),
            ("p_max", p_max),
            ("displacement_scale_m", displacement_scale_m),
            ("force_scale_n", force_scale_n),
        ):
            _check_positive(name, v)
        self.dt = float(dt)
        self.q, self.r, self.p0, self.p_max = float(q), float(r), float(p0), float(p_max)
        self.d_s, self.f_s = float(displacement_scale_m), float(force_scale_n)
        self._theta0 = (
            np.zeros(2) if theta0 is None else np.asarray(theta0, float) * self.d_s / self.f_s
        )
        self.batch_shape = ()
        self.reset()

    def reset(self) -> None:
        kf = KalmanFilter(dim_x=2, dim_z=1)
        kf.x = self._theta0.reshape(2, 1).copy()
        kf.F = np.eye(2)
        kf.Q = self.q * np.eye(2)
        kf.R = np.array([[self.r]])
        kf.P = self.p0 * np.eye(2)
        self.kf = kf
        self._d_prev = 0.0
        self._f_prev = 0.0
        self.error = np.zeros(())
        self.forgetting = np.ones(())
        self.n_updates = 0
        self.n_skipped = 0
        self._stale = False

    def update(self, delta, force):
        """One tick (m, N). A non-finite sample is skipped (counted in ``n_skipped``) and the
        next one only refills the regressor's previous value."""
        delta, force = float(delta), float(force)
        if not (np.isfinite(delta) and np.isfinite(force)):
            self.n_skipped += 1
            self._stale = True
            return self.stiffness
        if self._stale:
            self._d_prev, self._f_prev, self._stale = delta, force, False
            return self.stiffness
        # phi_k = [d_k, d_{k-1}] / d_s ;  y_k = (F_k + F_{k-1}) / F_s
        phi = np.array([[delta, self._d_prev]]) / self.d_s
        y = (force + self._f_prev) / self.f_s
        self._d_prev, self._f_prev = delta, force
        # predict: theta_{k+1|k} = theta_k, P += Q
        self.kf.predict()
        trace = np.trace(self.kf.P)
        if trace > self.p_max:
            self.kf.P *= self.p_max / trace
        # update with the time-varying measurement row H = phi_k
        self.kf.update(np.array([[y]]), H=phi)
        self.error = np.asarray(float(self.kf.y[0, 0]) * self.f_s)
        self.n_updates += 1
        return self.stiffness

    @property
    def theta(self) -> np.ndarray:
        return self.kf.x[:, 0] * (self.f_s / self.d_s)

    @property
    def covariance(self) -> np.ndarray:
        return self.kf.P

    @property
    def stiffness_variance(self) -> np.ndarray:
        """``w^T P w`` in (N/m)^2 (``P`` of the filter, mapped to SI)."""
        w = np.array([0.5, 0.5])
        return np.asarray((self.f_s / self.d_s) ** 2 * w @ self.kf.P @ w)


class BatchLeastSquares(_Estimator):
    """Least squares over a sliding window of ``window`` samples -- the paper's ground-truth
    method (least squares on a recorded cyclic-indentation record).

    ``update`` stores a sample and refits every ``refit_every`` ticks; :meth:`fit` fits a
    whole record at once. With a rank-deficient window (no excitation) the last estimate is
    kept. Non-finite samples are counted in ``n_skipped`` and the regressor rows that touch
    them left out of the fit.
    """

    def __init__(self, dt: float, window: int = 500, refit_every: int = 20):
        _check_positive("dt", dt)
        if not (isinstance(window, int) and window >= 3):
            raise ValueError(f"window={window!r}: must be an integer >= 3")
        if not (isinstance(refit_every, int) and refit_every >= 1):
            raise ValueError(f"refit_every={refit_every!r}: must be an integer >= 1")
        self.dt = float(dt)
        self.window = window
        self.refit_every = refit_every
        self.batch_shape = ()
        self.reset()

    def reset(self) -> None:
        self._d = deque(maxlen=self.window + 1)
        self._f = deque(maxlen=self.window + 1)
        self._theta = np.zeros(2)
        self._cov = np.full((2, 2), np.inf)
        self.error = np.zeros(())
        self.forgetting = np.ones(())
        self.n_updates = 0
        self.n_skipped = 0

    @staticmethod
    def regress(delta: np.ndarray, force: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The regressor rows ``[d_k, d_{k-1}]`` and targets ``F_k + F_{k-1}`` of a record."""
        d = np.asarray(delta, dtype=float)
        f = np.asarray(force, dtype=float)
        return np.column_stack((d[1:], d[:-1])), f[1:] + f[:-1]

    @classmethod
    def fit(cls, delta: np.ndarray, force: np.ndarray, dt: float) -> dict[str, float]:
        """Least-squares ``K`` (N/m), ``D`` (N s/m), ``theta`` and its covariance on a record."""
        phi, y = cls.regress(delta, force)
        theta, *_ = np.linalg.lstsq(phi, y, rcond=None)
        resid = y - phi @ theta
        dof = max(len(y) - 2, 1)
        cov = np.linalg.pinv(phi.T @ phi) * (resid @ resid) / dof
        k, d = theta_to_kd(theta, dt)
        w = np.array([0.5, 0.5])
        return {
            "stiffness": float(k),
            "damping": float(d),
            "theta": theta,
            "covariance": cov,
            "stiffness_std": float(np.sqrt(max(w @ cov @ w, 0.0))),
        }

    def update(self, delta, force):
        delta, force = float(delta), float(force)
        if not (np.isfinite(delta) and np.isfinite(force)):
            self.n_skipped += 1
            delta = force = float("nan")  # kept in the window so that pairs stay consecutive
        self._d.append(delta)
        self._f.append(force)
        self.n_updates += 1
        if len(self._d) >= 3 and self.n_updates % self.refit_every == 0:
            phi, y = self.regress(np.array(self._d), np.array(self._f))
            good = np.all(np.isfinite(phi), axis=1) & np.isfinite(y)
            phi, y = phi[good], y[good]
            if len(y) >= 2 and np.linalg.matrix_rank(phi) == 2:
                theta, *_ = np.linalg.lstsq(phi, y, rcond=None)
                resid = y - phi @ theta
                cov = np.linalg.pinv(phi.T @ phi) * (resid @ resid) / max(len(y) - 2, 1)
                self._theta, self._cov = theta, cov
                self.error = np.asarray(float(y[-1] - phi[-1] @ self._theta))
        return self.stiffness

    @property
    def theta(self) -> np.ndarray:
        return self._theta

    @property
    def covariance(self) -> np.ndarray:
        return self._cov

    @property
    def stiffness_variance(self) -> np.ndarray:
        w = np.array([0.5, 0.5])
        v = w @ self._cov @ w
        return np.asarray(v if np.isfinite(v) else 1e12)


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
        return np.stack((k + 2 * c / self.dt, k - 2 * c / self.dt), axis=-1)

    @property
    def covariance(self) -> np.ndarray:
        _ = self.complex_stiffness  # fits the window if a sample came in since
        return np.asarray(self._var)

    @property
    def stiffness_variance(self) -> np.ndarray:
        _ = self.complex_stiffness  # fits the window if a sample came in since
        return np.asarray(self._var)


#: the attributes of an RLS estimator that change as it runs (the rest are its settings)
_RLS_RUNNING = frozenset((*_RLSBase._ROW_STATE, "n_updates", "batch_shape"))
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


def rls_ticks(est: _RLSBase, delta, force, compiled: bool = True) -> np.ndarray:
    """One step's ticks of a batched RLS estimator ``est`` (``batch_shape`` (rows,)):
    ``delta`` (m) and ``force`` (N) of shape (rows, ticks); returns each row's largest
    ``|error|`` (N; NaN never counts, as in ``update_ticks``). ``compiled``: each tick in the
    numba kernels of :mod:`baselines.compiled` (the same operations, bit for bit; a tick with
    a non-finite sample, or after one, takes the estimator's numpy ``update``), else the
    numpy ``update``."""
    # tick-major: each tick's column contiguous
    d = np.ascontiguousarray(np.asarray(delta, dtype=float).T)
    f = np.ascontiguousarray(np.asarray(force, dtype=float).T)
    n = d.shape[1]
    worst = np.zeros(n)
    if d.shape[0] == 0:
        return worst
    if compiled and not est._stale.any() and np.isfinite(d).all() and np.isfinite(f).all():
        return _rls_ticks_finite(est, d, f, worst)
    if compiled:
        from baselines import compiled as kernels

        kernels.as_state(est)
        p_bar = np.empty((n, 2, 2))
        e = np.empty(n)
        adaptive = isinstance(est, RLSAdaptiveForgetting)
        gj = est.g * est.J if adaptive else None
    for k in range(d.shape[0]):
        dk, fk = d[k], f[k]
        if (
            not compiled
            or est._stale.any()
            or not (np.isfinite(dk).all() and np.isfinite(fk).all())
        ):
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
                # mu_k = tanh(|e_k| / e0), clipped (numpy's tanh: see baselines.compiled)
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
    """:func:`rls_ticks` of a step whose samples are all finite (and no row stale), tick-major
    ``d``, ``f`` (ticks, rows): three kernel calls and numpy's ``tanh`` a tick."""
    from baselines import compiled as kernels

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
            # mu_k = tanh(|e_k| / e0), clipped (numpy's tanh: see baselines.compiled)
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


def lockin_ticks(est: LockInEstimator, d: np.ndarray, f: np.ndarray) -> np.ndarray | None:
    """One step's ticks of a lock-in estimator (``batch_shape`` ``()`` as a batch of one, or
    (rows,)) in :func:`baselines.compiled.lockin_ticks`: ``d`` (m), ``f`` (N) of shape (rows,
    ticks); returns each row's largest ``|error|`` (N), or None (nothing done) where the
    kernel does not apply -- samples of unequal shapes (the numpy path raises), a
    non-finite sample in the step, a period of more than 128
    samples (numpy's pairwise sum is reproduced up to 128 terms), ``COMPILED_TICKS`` off --
    and the numpy ``update`` must run tick by tick."""
    n, p = est.window, est.period
    if not (
        COMPILED_TICKS
        and p <= 128
        and d.shape == f.shape
        and np.isfinite(d).all()
        and np.isfinite(f).all()
    ):
        return None
    from baselines import compiled as kernels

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


#: the filterpy release whose ``KalmanFilter.predict``/``update`` :class:`_KalmanRows` replays
#: (constraints.txt's pin); with another one a Kalman estimator does not join a RowBatch
_KALMAN_ROWS_FILTERPY = "1.4.5"


class _KalmanRows:
    """``n`` :class:`KalmanRandomWalk` filters of one setting as stacked arrays, for
    :class:`RowBatch`: each tick runs ``filterpy.kalman.KalmanFilter.predict`` and ``update``
    (filterpy 1.4.5, ``F = I``, no control input, ``alpha = 1``) operation for operation on
    every row at once, with ``np.matmul`` over the stack where filterpy calls ``np.dot`` on
    one filter's matrices and ``np.linalg.inv`` of the stacked ``S``. Each stacked product
    is its row's own 2x2 (or smaller) product, so a row equals its filterpy filter bit for
    bit (``tests/leaderboard/test_batched_eval.py::test_kalman_row_batch_equals_filterpy_on_a_closed_loop_episode``
    checks it on a recorded closed-loop ``adaptive_kf`` episode)."""

    def __init__(self, est: KalmanRandomWalk, n: int):
        self.dt, self.d_s, self.f_s, self.p_max = est.dt, est.d_s, est.f_s, est.p_max
        self.batch_shape = (n,)
        kf = est.kf
        self._x0 = np.array(est._theta0.reshape(2, 1))
        self._p0 = est.p0 * np.eye(2)
        self.F, self.Q, self.R = np.array(kf.F), np.array(kf.Q), np.array(kf.R)
        self._I = np.eye(2)
        self.reset()

    def reset(self) -> None:
        n = self.batch_shape[0]
        self.x = np.broadcast_to(self._x0, (n, 2, 1)).copy()
        self.P = np.broadcast_to(self._p0, (n, 2, 2)).copy()
        self._d_prev = np.zeros(n)
        self._f_prev = np.zeros(n)
        self.error = np.zeros(n)
        self.n_updates = np.zeros(n, dtype=int)
        self.n_skipped = np.zeros(n, dtype=int)
        self._stale = np.zeros(n, dtype=bool)

    def reset_row(self, i: int) -> None:
        self.x[i], self.P[i] = self._x0, self._p0
        self._d_prev[i] = self._f_prev[i] = self.error[i] = 0.0
        self.n_updates[i] = self.n_skipped[i] = 0
        self._stale[i] = False

    def update(self, delta: np.ndarray, force: np.ndarray) -> None:
        """One tick of every row (m, N; shape (n,)); :meth:`KalmanRandomWalk.update` per row:
        a non-finite sample is skipped, the next one only refills the previous value."""
        mm, tr = np.matmul, (lambda a: np.swapaxes(a, -1, -2))
        good = np.isfinite(delta) & np.isfinite(force)
        run = good & ~self._stale
        d, f = np.where(good, delta, 0.0), np.where(good, force, 0.0)
        # phi_k = [d_k, d_{k-1}] / d_s ;  y_k = (F_k + F_{k-1}) / F_s
        H = (np.stack((d, self._d_prev), axis=-1) / self.d_s)[:, None, :]
        z = ((f + self._f_prev) / self.f_s)[:, None, None]
        # predict: x = F x ;  P = alpha^2 F P F' + Q   (theta_{k+1|k} = theta_k, P += Q)
        x = mm(self.F, self.x)
        P = 1.0 * mm(mm(self.F, self.P), self.F.T) + self.Q
        # the cap on P's trace (KalmanRandomWalk.update)
        trace = np.trace(P, axis1=-2, axis2=-1)
        capped = trace > self.p_max
        P = np.where(capped[:, None, None], P * (self.p_max / trace)[:, None, None], P)
        # update with H = phi_k: y = z - H x ;  S = H P H' + R ;  K = P H' S^-1
        y = z - mm(H, x)
        pht = mm(P, tr(H))
        S = mm(H, pht) + self.R
        K = mm(pht, np.linalg.inv(S))
        x = x + mm(K, y)
        # P = (I - K H) P (I - K H)' + K R K'   (Joseph form)
        ikh = self._I - mm(K, H)
        P = mm(mm(ikh, P), tr(ikh)) + mm(mm(K, self.R), tr(K))
        self.x = np.where(run[:, None, None], x, self.x)
        self.P = np.where(run[:, None, None], P, self.P)
        self.error = np.where(run, y[:, 0, 0] * self.f_s, self.error)
        self.n_updates = self.n_updates + run
        self.n_skipped = self.n_skipped + ~good
        self._d_prev = np.where(good, d, self._d_prev)
        self._f_prev = np.where(good, f, self._f_prev)
        self._stale = ~good

    @property
    def stiffness(self) -> np.ndarray:
        return theta_to_kd(self.x[:, :, 0] * (self.f_s / self.d_s), self.dt)[0]

    @property
    def damping(self) -> np.ndarray:
        return theta_to_kd(self.x[:, :, 0] * (self.f_s / self.d_s), self.dt)[1]


class RowBatch:
    """Independent single-stream estimators of equal settings stepped as one batched
    estimator (one numpy operation per tick for all of them instead of one per estimator).

    ``RowBatch(estimators)`` takes ``batch_shape=()`` instances of one class -- an RLS
    (:class:`RLSAdaptiveForgetting`, :class:`RLSExponentialForgetting`), the lock-in
    (:class:`LockInEstimator`) or the Kalman filter (:class:`KalmanRandomWalk`, stacked by
    :class:`_KalmanRows`) -- with the same settings; ``rows[i]`` stands in for
    ``estimators[i]`` (its ``reset``, ``update_ticks``, ``stiffness``, ``damping``,
    ``error``). Each step, :meth:`step` runs every row's ticks at once; ``rows[i].update_ticks``
    then returns row ``i``'s result (and checks it is given the samples :meth:`step` ran).
    Each row equals its own estimator bit for bit
    (``tests/leaderboard/test_batched_eval.py::test_row_batch_equals_single_estimators``,
    ``::test_lockin_row_batch_equals_single_estimators``,
    ``::test_kalman_row_batch_equals_filterpy_on_a_closed_loop_episode``): the RLS updates
    are element-wise over the batch; the lock-in's are element-wise but for its fits' sums,
    which run in an order that does not depend on the batch (:func:`_rowdot`); the Kalman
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

    @staticmethod
    def batchable(est) -> bool:
        """True for a single-stream RLS, lock-in or Kalman estimator (what a
        :class:`RowBatch` can hold)."""
        if isinstance(est, KalmanRandomWalk):
            import filterpy

            return filterpy.__version__ == _KALMAN_ROWS_FILTERPY
        return isinstance(est, (_RLSBase, LockInEstimator)) and est.batch_shape == ()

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
        :mod:`baselines.compiled` (the same operations; a tick with a non-finite sample, or
        after one, takes the estimator's numpy ``update``), else the numpy ``update``."""
        if self._lockin:
            self._step_lockin(np.asarray(delta, dtype=float), np.asarray(force, dtype=float))
        elif self._kalman:
            self._step_ticks(np.asarray(delta, dtype=float), np.asarray(force, dtype=float))
        else:
            self._step_rls(delta, force, compiled)
        self._read_out()
        self._samples = (np.array(delta), np.array(force))
        self._pending[:] = True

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


ESTIMATORS = {
    "rls": RLSAdaptiveForgetting,
    "rls_exp": RLSExponentialForgetting,
    "kf": KalmanRandomWalk,
    "batch": BatchLeastSquares,
    "lockin": LockInEstimator,
}


def force_delay_s(env) -> float:
    """The force channel's delay behind the probe displacement on ``env``'s backend, s
    (``sensor_delay_ticks`` of the backend times the tick; 0 on the reduced backend, one
    tick on the PyBullet arm, whose wrist sensor reads the previous tick's contact)."""
    base = env.unwrapped
    return float(getattr(base.sim, "sensor_delay_ticks", 0)) * base.scenario.task.dt_s


def make_estimator(name: str, dt: float, **kwargs):
    """Construct an estimator by short name (``rls``, ``rls_exp``, ``kf``, ``batch``)."""
    if name not in ESTIMATORS:
        raise ValueError(f"estimator={name!r}: must be one of {sorted(ESTIMATORS)}")
    return ESTIMATORS[name](dt, **kwargs)


def estimate_record(
    displacement_m: np.ndarray,
    force_n: np.ndarray,
    dt: float,
    estimator: str = "rls",
    band_hz: tuple[float, float] = (8.0, 18.0),
    numtaps: int = 201,
    **kwargs,
) -> dict[str, np.ndarray]:
    """Run an estimator on a recorded probe experiment (your own sensor data).

    Both raw channels -- probe shaft displacement (m) and wrist force (N), sampled every
    ``dt`` s -- go through the same band-pass the environments use
    (:func:`softcontact_env.physics.filters.bandpass_taps`, ``scipy.signal.lfilter``), which removes
    the static contact force and slow motion and keeps the probe's response; then the
    estimator runs sample by sample.

    Returns arrays of the record's length: ``stiffness`` (N/m), ``damping`` (N s/m),
    ``forgetting`` and ``error`` (N); and the filtered channels ``displacement_bp``,
    ``force_bp``. The filter delays the estimate by ``(numtaps - 1) / 2`` samples.
    """
    from scipy import signal

    from softcontact_env.physics.filters import bandpass_taps

    _check_positive("dt", dt)
    try:
        d = np.asarray(displacement_m, dtype=float)
        f = np.asarray(force_n, dtype=float)
    except (TypeError, ValueError):
        raise ValueError("displacement_m/force_n: must be 1-D arrays of numbers") from None
    if d.shape != f.shape or d.ndim != 1:
        raise ValueError(
            f"displacement_m.shape={d.shape}, force_n.shape={f.shape}: must be equal 1-D shapes"
        )
    if d.size < 2:
        raise ValueError(f"displacement_m.size={d.size}: a record needs at least 2 samples")
    if not (np.all(np.isfinite(d)) and np.all(np.isfinite(f))):
        raise ValueError("displacement_m/force_n: must be finite")
    taps = bandpass_taps(numtaps, band_hz, 1.0 / dt)
    # start both filters in the steady state of the first sample (no start-up transient)
    zi = signal.lfilter_zi(taps, [1.0])
    d_bp = signal.lfilter(taps, [1.0], d, zi=zi * d[0])[0]
    f_bp = signal.lfilter(taps, [1.0], f, zi=zi * f[0])[0]
    est = make_estimator(estimator, dt, **kwargs)
    out = {k: np.empty(d.size) for k in ("stiffness", "damping", "forgetting", "error")}
    for i in range(d.size):
        est.update(d_bp[i], f_bp[i])
        out["stiffness"][i] = float(est.stiffness)
        out["damping"][i] = float(est.damping)
        out["forgetting"][i] = float(np.mean(est.forgetting))
        out["error"][i] = float(est.error)
    out["displacement_bp"] = d_bp
    out["force_bp"] = f_bp
    return out
