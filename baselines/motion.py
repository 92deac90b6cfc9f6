"""Prediction of quasi-periodic tissue motion: a Fourier-series extended Kalman filter.

After Yuen, Perrin, Vasilyev, del Nido and Howe, "Force tracking with feed-forward motion
estimation for beating heart surgery", IEEE T-RO 26(5):888-896, 2010: the motion is a Fourier
series of a slowly varying fundamental (the heart rate) whose phase, rate and coefficients are
the states of an extended Kalman filter; the filter's model, run forward, predicts the motion
across the loop delay. Beside the Fourier part this filter carries a local trend (level, slope,
curvature; white jerk) that takes what is not periodic at the fundamental: respiration (slow
beside the heartbeat) and, in force control, the change of the target depth where the tissue
stiffness changes along the path.

State ``x = [c, c', c'', theta, omega, a_1, b_1, ..., a_K, b_K]`` (m, m/s, m/s^2, rad, rad/s,
m); measurement and dynamics over a sample interval ``h``::

    y      = c + sum_k (a_k sin(k theta) + b_k cos(k theta)) + v,        v ~ N(0, r)
    c      <- c + c' h + c'' h^2 / 2,   c' <- c' + c'' h,   c'' <- c'' + w_j
    theta  <- theta + omega h,          omega <- omega + w_omega
    a_k, b_k <- a_k + w_a, b_k + w_a

The fundamental is acquired by least squares over a frequency grid once ``acquire_s`` of data
are buffered (the EKF alone only tracks a rate it starts near), and acquired again when the
residual grows; with no periodic content above the noise the filter stays trend-only. The
hand-over is bumpless: the new fit supplies the Fourier part (rate, phase, coefficients) and
the trend's slope and curvature, and the level is the running filter's estimate of the motion
now with that Fourier part taken out, so the estimate's value does not jump. (A fresh
least-squares level read at the end of its window -- where, in force control, a stiffness
edge has just moved the target depth -- restarted the filter mm away from the data, which a
feed-forward across the loop delay turned into a jump of the command; ``bumpless=False``
keeps that first version.)

The filter is filterpy's :class:`~filterpy.kalman.ExtendedKalmanFilter`; on filterpy 1.4.5 its
``predict`` and ``update`` are replayed line for line without their bookkeeping (the same
numbers: ``tests/baselines/test_motion_replay.py`` runs closed-loop episodes beside filterpy's own
calls with nothing memoized), the measurement model's ``sin``/``cos`` are shared between ``h(x)`` and
its Jacobian, the model's predictions are memoized until the next sample, and the
acquisition builds every grid frequency's design matrix at once and solves them as one stack
(:func:`_stacked_lstsq`, QR).
"""

from __future__ import annotations

import math
from collections import deque

import filterpy
import numpy as np
import scipy.linalg
from filterpy.kalman import ExtendedKalmanFilter
from numpy import dot

__all__ = ["FourierMotionEKF"]

#: the filterpy release whose ``ExtendedKalmanFilter.predict`` and ``update``
#: :class:`FourierMotionEKF` replays line for line (another release: filterpy's own calls)
_EKF_FILTERPY = "1.4.5"


def _inverse_1x1(s: np.ndarray) -> np.ndarray:
    """``scipy.linalg.inv`` of the 1x1 matrix ``s`` (filterpy's ``linalg.inv(S)``), as
    ``[[1 / s]]`` where that is the same number: the inverse of a 1x1 ``[[s]]`` is LAPACK's
    ``ONE / s`` (the reciprocal of the triangular factor's diagonal; scipy 1.17 here, and
    ``tests/baselines/test_motion_replay.py`` checks it on 3e4 numbers across the float range). A
    non-finite or extreme ``s`` goes to scipy, which raises or warns as filterpy's call would.
    """
    v = float(s[0, 0])
    if 1e-300 < abs(v) < 1e300:
        return np.array([[1.0 / v]])
    return scipy.linalg.inv(s)


def _stacked_lstsq(designs: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Least squares ``min_x |A_g x - y|^2`` of every design ``A_g`` of a stack (G, M, C),
    M >= C, at once: the solutions (G, C) and the residual sums of squares (G,).

    By the normal equations ``A_g^T A_g x = A_g^T y``, one stacked ``matmul`` and ``solve``
    for all designs, where ``np.linalg.lstsq`` (an SVD a design) took 95 % of an acquisition
    (10 ms for 184 frequencies x 200 samples on one core; 1 ms now). The acquisition's designs
    (trend ``1, t, t^2`` over the buffer and at least one period of the harmonics) have
    condition numbers up to 35 (measured over its grids at 50 Hz), their Gram matrices up to
    1.3e3: the solutions agree with ``lstsq``'s to about 1e-13 relative
    (``tests/baselines/test_compensation.py``). A design whose Gram matrix is ill-conditioned
    (its eigenvalues' ratio beyond 1e10: ``cond(A_g) > 1e5``) or not finite is solved by
    ``np.linalg.lstsq`` instead (its minimum-norm solution)."""
    at = np.swapaxes(designs, 1, 2)
    # A^T A x = A^T y
    gram = at @ designs
    rhs = at @ y
    # ill-conditioned (cond(A)^2 = cond(A^T A) > 1e10) or not finite: lstsq
    eig = np.linalg.eigvalsh(np.where(np.isfinite(gram), gram, 0.0))
    bad = ~(eig[:, 0] > 1e-10 * eig[:, -1]) | ~np.isfinite(gram).all(axis=(1, 2))
    # (the identity stands in for the refused ones: solve needs every matrix regular)
    sols = np.linalg.solve(
        np.where(bad[:, None, None], np.eye(gram.shape[-1]), gram), rhs[..., None]
    )[..., 0]
    for g in np.flatnonzero(bad):
        sols[g] = np.linalg.lstsq(designs[g], y, rcond=None)[0]
    # |A x - y|^2
    residuals = np.sum(((designs @ sols[..., None])[..., 0] - y) ** 2, axis=1)
    return sols, residuals


class FourierMotionEKF:
    """Fourier-series EKF with a local trend (see the module docstring).

    Parameters
    ----------
    dt : float
        Sample interval ``h`` of :meth:`update`, s.
    harmonics : int
        Number ``K`` of harmonics of the fundamental.
    frequency_range_hz : (float, float)
        Range searched for the fundamental, Hz.
    measurement_std_m : float
        Standard deviation of the measurement noise ``v``, m.
    jerk_std_m_s3 : float
        Trend's white jerk, m/s^3 (how fast level and slope may change).
    rate_std_rad_s2 : float
        Random walk of the fundamental's rate, rad/s per sqrt(s).
    coefficient_std_m : float
        Random walk of the Fourier coefficients, m per sqrt(s).
    acquire_s : float
        Data buffered before the fundamental is acquired, s.
    bumpless : bool
        Hand over to a newly acquired fundamental without a jump of the estimate (see the
        module docstring); False restarts the filter from the least-squares fit.
    detection_snr : float
        The acquisition keeps a fundamental only if its fit explains at least
        ``detection_snr * K`` times the noise power ``r`` per sample beyond the trend's fit.
        The default 4 suits samples whose noise is far below the motion (the force's target
        samples, ~10 um against ~1 mm); an imaging channel's 0.2 mm against a 0.4 mm
        heartbeat needs a lower one (``imaging_ff``: 0.25, still ~20 times the largest
        chance fit of pure noise over the grid).
    """

    def __init__(
        self,
        dt: float,
        harmonics: int = 3,
        frequency_range_hz: tuple[float, float] = (0.7, 3.0),
        measurement_std_m: float = 2e-5,
        jerk_std_m_s3: float = 0.01,
        rate_std_rad_s2: float = 0.1,
        coefficient_std_m: float = 1e-5,
        acquire_s: float = 2.0,
        bumpless: bool = True,
        detection_snr: float = 4.0,
    ):
        for name, v in (
            ("dt", dt),
            ("measurement_std_m", measurement_std_m),
            ("jerk_std_m_s3", jerk_std_m_s3),
            ("acquire_s", acquire_s),
            ("detection_snr", detection_snr),
        ):
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"{name}={v!r}: must be a finite number > 0")
        if not (isinstance(harmonics, int) and harmonics >= 1):
            raise ValueError(f"harmonics={harmonics!r}: must be an integer >= 1")
        lo, hi = frequency_range_hz
        if not (0 < lo < hi < 0.5 / dt):
            raise ValueError(
                f"frequency_range_hz={frequency_range_hz!r}: must satisfy 0 < low < high < 1/(2 dt)"
            )
        self.dt = float(dt)
        self.harmonics = harmonics
        self.frequency_range_hz = (float(lo), float(hi))
        self.r = float(measurement_std_m) ** 2
        self.jerk_std = float(jerk_std_m_s3)
        self.rate_std = float(rate_std_rad_s2)
        self.coef_std = float(coefficient_std_m)
        self.acquire_s = float(acquire_s)
        self.bumpless = bool(bumpless)
        self.detection_snr = float(detection_snr)
        self.dim = 5 + 2 * harmonics
        # the harmonic numbers 1..K (integers, as np.arange gives them)
        self._k = np.arange(1, harmonics + 1)
        #: replay filterpy's EKF equations without its bookkeeping (same operations, same
        #: numbers) on the release they were read from; False: filterpy's own calls
        self.replay = filterpy.__version__ == _EKF_FILTERPY
        self.reset()

    # -- set-up --------------------------------------------------------------------------
    def reset(self) -> None:
        """Forget everything: trend-only until the fundamental is acquired again."""
        self.buffer: deque[tuple[float, float]] = deque(
            maxlen=int(round(2 * self.acquire_s / self.dt))
        )
        self.periodic = False
        self.time_s = None
        self.n_updates = 0
        self._resid2 = 0.0
        self.ekf = self._new_filter(np.zeros(self.dim), periodic=False)
        self._memo: dict = {}

    def _process_noise(self, periodic: bool) -> np.ndarray:
        h = self.dt
        q = np.zeros((self.dim, self.dim))
        # discrete white-jerk model of the trend (Bar-Shalom, Li, Kirubarajan 2001, 6.2)
        q[:3, :3] = self.jerk_std**2 * np.array(
            [
                [h**5 / 20, h**4 / 8, h**3 / 6],
                [h**4 / 8, h**3 / 3, h**2 / 2],
                [h**3 / 6, h**2 / 2, h],
            ]
        )
        if periodic:
            q[3:5, 3:5] = self.rate_std**2 * np.array([[h**3 / 3, h**2 / 2], [h**2 / 2, h]])
            q[5:, 5:] = np.eye(2 * self.harmonics) * self.coef_std**2 * h
        return q

    def _new_filter(self, x0: np.ndarray, periodic: bool, p0: np.ndarray | None = None):
        h = self.dt
        ekf = ExtendedKalmanFilter(dim_x=self.dim, dim_z=1)
        f = np.eye(self.dim)
        # c <- c + c' h + c'' h^2 / 2 ; c' <- c' + c'' h ; theta <- theta + omega h
        f[0, 1], f[0, 2], f[1, 2], f[3, 4] = h, 0.5 * h * h, h, h
        ekf.F = f
        ekf.Q = self._process_noise(periodic)
        ekf.R = np.array([[self.r]])
        ekf.x = x0.reshape(-1, 1).astype(float)
        if p0 is None:
            p0 = np.diag([1e-6, 1e-4, 1e-2] + [0.0] * (self.dim - 3))
        ekf.P = p0
        return ekf

    # -- the model -------------------------------------------------------------------------
    def _trig(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """``sin(k theta)``, ``cos(k theta)`` (k = 1..K) of the state ``x``; None if
        trend-only."""
        if not self.periodic:
            return None
        kt = self._k * np.ravel(x)[3]
        return np.sin(kt), np.cos(kt)

    def _hx(self, x: np.ndarray, trig=None) -> np.ndarray:
        # y = c + sum_k a_k sin(k theta) + b_k cos(k theta)
        x = np.ravel(x)
        if trig is None:
            trig = self._trig(x)
        if trig is None:
            return np.array([[x[0] + 0.0]])
        s, c = trig
        return np.array([[x[0] + np.add.reduce(x[5::2] * s + x[6::2] * c)]])

    def _jacobian(self, x: np.ndarray, trig=None) -> np.ndarray:
        x = np.ravel(x)
        jac = np.zeros((1, self.dim))
        jac[0, 0] = 1.0
        if trig is None:
            trig = self._trig(x)
        if trig is not None:
            s, c = trig
            a, b = x[5::2], x[6::2]
            # dy/dtheta = sum_k k (a_k cos(k theta) - b_k sin(k theta))
            jac[0, 3] = np.add.reduce(self._k * (a * c - b * s))
            jac[0, 5::2] = s
            jac[0, 6::2] = c
        return jac

    def _designs(self, t: np.ndarray, f_hz: np.ndarray) -> np.ndarray:
        """Least-squares design matrices of every frequency of ``f_hz`` (Hz) at once, shape
        ``(len(f_hz), len(t), 3 + 2 K)``: columns trend ``1, t, t^2`` and the harmonics'
        ``sin(w t), cos(w t)``, ``w = 2 pi k f``."""
        out = np.empty((len(f_hz), len(t), 3 + 2 * self.harmonics))
        out[:, :, 0] = 1.0
        out[:, :, 1] = t
        out[:, :, 2] = t * t
        # the fundamental w = 2 pi f, then the harmonics by angle addition (a third of the
        # sin/cos evaluations; the same numbers to a few ulp):
        # sin((k+1) wt) = sin(k wt) cos(wt) + cos(k wt) sin(wt)
        # cos((k+1) wt) = cos(k wt) cos(wt) - sin(k wt) sin(wt)
        wt = (2 * np.pi * f_hz)[:, None] * t
        s1, c1 = np.sin(wt), np.cos(wt)
        out[:, :, 3], out[:, :, 4] = s1, c1
        for k in range(2, self.harmonics + 1):
            sk, ck = out[:, :, 2 * k - 1], out[:, :, 2 * k]
            out[:, :, 2 * k + 1] = sk * c1 + ck * s1
            out[:, :, 2 * k + 2] = ck * c1 - sk * s1
        return out

    def _acquire(self) -> None:
        """Grid search of the fundamental over the buffer; (re)start the EKF from the best
        least-squares fit, or stay trend-only if the harmonics explain nothing above the
        noise."""
        data = np.array(self.buffer)
        t = data[:, 0] - data[-1, 0]
        y = data[:, 1]
        trend = np.column_stack([np.ones_like(t), t, t * t])
        base = np.linalg.lstsq(trend, y, rcond=None)[1]
        base = float(base[0]) if base.size else 0.0
        span = t[-1] - t[0]
        lo, hi = self.frequency_range_hz
        lo = max(lo, 1.0 / max(span, 1e-9))  # at least one period in the buffer
        best = None
        if lo < hi:
            grid = np.arange(lo, hi, 0.2 / max(span, 1e-9) / 4)
            # every frequency's design at once, and its least-squares fit
            sols, residuals = _stacked_lstsq(self._designs(t, grid), y)
            # a fundamental must carry its series: a sub-harmonic whose higher harmonic fits
            # the motion (0.4 Hz for a 1.2 Hz heartbeat) is not one
            amps = np.hypot(sols[:, 3::2], sols[:, 4::2])
            carries = amps[:, 0] >= 0.5 * amps.max(axis=1)
            if carries.any():
                # the smallest residual (the first of equal ones)
                g = int(np.argmin(np.where(carries, residuals, np.inf)))
                best = (float(residuals[g]), float(grid[g]), sols[g])
        noise = self.r * len(y)
        if (
            best is None
            or base - best[0] < self.detection_snr * noise * self.harmonics
            or best[0] > 0.5 * base
        ):
            self.periodic = False
            x = self.ekf.x.ravel().copy()
            x[3:] = 0.0
            self.ekf.Q = self._process_noise(False)
            self.ekf.x = x.reshape(-1, 1)
            self._memo.clear()
            return
        res, f, sol = best
        x = np.zeros(self.dim)
        # the fit at the latest sample (t = 0): level c0, slope c1, curvature 2 c2
        x[0], x[1], x[2] = sol[0], sol[1], 2.0 * sol[2]
        x[3], x[4] = 0.0, 2 * np.pi * f
        # a sin(k w t) + b cos(k w t) at theta = w t, t = 0: the coefficients as fitted
        x[5:] = sol[3:]
        if self.bumpless and self.n_updates > 0:
            # bumpless hand-over: the level keeps the running filter's estimate of the motion
            # now, the new Fourier part taken out of it: c = y_hat - p(0) (the fit's slope and
            # curvature are kept: carrying the running filter's over, its periodic motion
            # included, drove the trend off under large pulsations)
            old = self.ekf.x.ravel()
            x[0] = float(self._hx(old)[0, 0]) - float(np.sum(x[6::2]))
        p0 = np.diag(
            [self.r, 1e-6, 1e-4, 1e-4, (2 * np.pi * 0.05) ** 2] + [self.r] * (2 * self.harmonics)
        )
        self.periodic = True
        self.ekf = self._new_filter(x, periodic=True, p0=p0)
        self.ekf.x = x.reshape(-1, 1)
        self.frequency_hz = f
        self._memo.clear()

    # -- streaming ---------------------------------------------------------------------------
    def update(self, t_s: float, y_m: float) -> None:
        """One sample ``y_m`` (m) at time ``t_s`` (s, spaced ``dt``)."""
        ekf = self.ekf
        self._memo.clear()
        if self.time_s is None:
            x = np.zeros(self.dim)
            x[0] = y_m
            ekf.x = x.reshape(-1, 1)
        elif self.replay:
            self._predict_replay()
        else:
            ekf.predict()
        self.time_s = float(t_s)
        # the measurement model at the prior, once (filterpy's update evaluates it again on
        # the same state: the same number)
        trig = self._trig(ekf.x)
        hx = self._hx(ekf.x, trig)
        innovation = float(y_m - hx[0, 0])
        if self.replay:
            self._update_replay(np.array([[y_m]]), self._jacobian(ekf.x, trig), hx)
        else:
            ekf.update(np.array([[y_m]]), self._jacobian, self._hx)
        # keep theta bounded (it only enters through sin/cos); Python's float % is C's fmod
        # with numpy's sign rule (np.mod's npy_divmod), the same number
        ekf.x[3, 0] = float(ekf.x[3, 0]) % (2 * np.pi)
        self.buffer.append((self.time_s, float(y_m)))
        self.n_updates += 1
        self._resid2 = 0.95 * self._resid2 + 0.05 * innovation * innovation
        need = int(round(self.acquire_s / self.dt))
        every = int(round(0.5 * self.acquire_s / self.dt))
        if len(self.buffer) >= need and (
            (not self.periodic and self.n_updates % every == 0)
            or (self.periodic and self._resid2 > 25.0 * self.r and self.n_updates % every == 0)
        ):
            self._acquire()

    def _predict_replay(self) -> None:
        """``filterpy.kalman.ExtendedKalmanFilter.predict()`` of filterpy 1.4.5 (``u = 0``),
        its lines as they are."""
        ekf = self.ekf
        ekf.x = dot(ekf.F, ekf.x) + dot(ekf.B, 0)
        ekf.P = dot(ekf.F, ekf.P).dot(ekf.F.T) + ekf.Q
        ekf.x_prior = np.copy(ekf.x)
        ekf.P_prior = np.copy(ekf.P)

    def _update_replay(self, z: np.ndarray, H: np.ndarray, hx: np.ndarray) -> None:
        """``filterpy.kalman.ExtendedKalmanFilter.update(z, HJacobian, Hx)`` of filterpy 1.4.5
        with ``H = HJacobian(x)`` and ``hx = Hx(x)`` given (``R = self.R``, ``residual =
        np.subtract``): its lines as they are, but the inverse of the 1x1 ``S``
        (:func:`_inverse_1x1`, the same number) and ``deepcopy(z)`` (``z`` is this call's own
        array)."""
        ekf = self.ekf
        R = ekf.R
        PHT = dot(ekf.P, H.T)
        ekf.S = dot(H, PHT) + R
        ekf.K = PHT.dot(_inverse_1x1(ekf.S))
        ekf.y = np.subtract(z, hx)
        ekf.x = ekf.x + dot(ekf.K, ekf.y)
        # P = (I-KH)P(I-KH)' + KRK'
        I_KH = ekf._I - dot(ekf.K, H)
        ekf.P = dot(I_KH, ekf.P).dot(I_KH.T) + dot(ekf.K, R).dot(ekf.K.T)
        ekf._log_likelihood = None
        ekf._likelihood = None
        ekf._mahalanobis = None
        ekf.z = z
        ekf.x_post = ekf.x.copy()
        ekf.P_post = ekf.P.copy()

    def _model(self, ahead_s: float) -> tuple[float, float]:
        """``(trend, motion)`` ``ahead_s`` after the latest sample (m), from the model;
        memoized per filter state (:meth:`update`, :meth:`reset` and the acquisition clear
        it; a zero is keyed with its sign)."""
        key = (ahead_s, math.copysign(1.0, ahead_s))
        hit = self._memo.get(key)
        if hit is not None:
            return hit
        x = self.ekf.x
        x0, x1, x2, x3, x4 = x[:5, 0].tolist()
        # c(t + a) = c + c' a + c'' a^2 / 2 ;  theta(t + a) = theta + omega a
        c = x0 + x1 * ahead_s + 0.5 * x2 * ahead_s * ahead_s
        if self.periodic:
            kt = self._k * (x3 + x4 * ahead_s)
            y = float(c + np.add.reduce(x[5::2, 0] * np.sin(kt) + x[6::2, 0] * np.cos(kt)))
        else:
            y = c + 0.0
        self._memo[key] = out = (c, y)
        return out

    def predict(self, ahead_s: float) -> float:
        """The motion ``ahead_s`` seconds after the latest sample (m), from the model."""
        return self._model(ahead_s)[1]

    def periodic_part(self, ahead_s: float = 0.0) -> float:
        """The Fourier part alone ``ahead_s`` after the latest sample (m; 0 if trend-only)."""
        c, y = self._model(ahead_s)
        return y - c

    def trend(self, ahead_s: float = 0.0) -> float:
        """The trend alone (level, slope, curvature) ``ahead_s`` after the latest sample, m."""
        return self._model(ahead_s)[0]
