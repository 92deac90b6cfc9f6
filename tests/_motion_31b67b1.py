"""The motion feed-forward's code as it was at commit 31b67b1, kept callable for
``tests/test_motion_replay.py``: :class:`baselines.motion.FourierMotionEKF` (filterpy's own
``predict``/``update``, nothing memoized), ``baselines.policies.ReferenceTracker``,
``Policy._action`` and ``PredictiveFeedForward.act``, copied from ``git show
31b67b1:baselines/motion.py`` and ``git show 31b67b1:baselines/policies.py`` unchanged but
for their names (the methods as functions). Not for use outside the tests."""

# ruff: noqa

from __future__ import annotations

from collections import deque

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter

from baselines.policies import robot_lag_s


class FourierMotionEKF31b67b1:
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
    ):
        for name, v in (
            ("dt", dt),
            ("measurement_std_m", measurement_std_m),
            ("jerk_std_m_s3", jerk_std_m_s3),
            ("acquire_s", acquire_s),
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
        self.dim = 5 + 2 * harmonics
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
    def _hx(self, x: np.ndarray) -> np.ndarray:
        # y = c + sum_k a_k sin(k theta) + b_k cos(k theta)
        x = np.ravel(x)
        k = np.arange(1, self.harmonics + 1)
        a, b = x[5::2], x[6::2]
        y = x[0] + (np.sum(a * np.sin(k * x[3]) + b * np.cos(k * x[3])) if self.periodic else 0.0)
        return np.array([[y]])

    def _jacobian(self, x: np.ndarray) -> np.ndarray:
        x = np.ravel(x)
        jac = np.zeros((1, self.dim))
        jac[0, 0] = 1.0
        if self.periodic:
            k = np.arange(1, self.harmonics + 1)
            s, c = np.sin(k * x[3]), np.cos(k * x[3])
            a, b = x[5::2], x[6::2]
            # dy/dtheta = sum_k k (a_k cos(k theta) - b_k sin(k theta))
            jac[0, 3] = np.sum(k * (a * c - b * s))
            jac[0, 5::2] = s
            jac[0, 6::2] = c
        return jac

    def _design(self, t: np.ndarray, f_hz: float) -> np.ndarray:
        """Least-squares columns: trend ``1, t, t^2`` and the harmonics of ``f_hz``."""
        cols = [np.ones_like(t), t, t * t]
        for k in range(1, self.harmonics + 1):
            w = 2 * np.pi * k * f_hz
            cols += [np.sin(w * t), np.cos(w * t)]
        return np.column_stack(cols)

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
            for f in np.arange(lo, hi, 0.2 / max(span, 1e-9) / 4):
                sol, res, *_ = np.linalg.lstsq(self._design(t, f), y, rcond=None)
                res = (
                    float(res[0])
                    if res.size
                    else float(np.sum((self._design(t, f) @ sol - y) ** 2))
                )
                # a fundamental must carry its series: a sub-harmonic whose higher harmonic
                # fits the motion (0.4 Hz for a 1.2 Hz heartbeat) is not one
                amps = np.hypot(sol[3::2], sol[4::2])
                if amps[0] < 0.5 * amps.max():
                    continue
                if best is None or res < best[0]:
                    best = (res, f, sol)
        noise = self.r * len(y)
        if best is None or base - best[0] < 4.0 * noise * self.harmonics or best[0] > 0.5 * base:
            self.periodic = False
            x = self.ekf.x.ravel().copy()
            x[3:] = 0.0
            self.ekf.Q = self._process_noise(False)
            self.ekf.x = x.reshape(-1, 1)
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

    # -- streaming ---------------------------------------------------------------------------
    def update(self, t_s: float, y_m: float) -> None:
        """One sample ``y_m`` (m) at time ``t_s`` (s, spaced ``dt``)."""
        if self.time_s is None:
            x = np.zeros(self.dim)
            x[0] = y_m
            self.ekf.x = x.reshape(-1, 1)
        else:
            self.ekf.predict()
        self.time_s = float(t_s)
        innovation = float(y_m - self._hx(self.ekf.x)[0, 0])
        self.ekf.update(np.array([[y_m]]), self._jacobian, self._hx)
        # keep theta bounded (it only enters through sin/cos)
        self.ekf.x[3, 0] = np.mod(self.ekf.x[3, 0], 2 * np.pi)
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

    def predict(self, ahead_s: float) -> float:
        """The motion ``ahead_s`` seconds after the latest sample (m), from the model."""
        x = self.ekf.x.ravel().copy()
        # c(t + a) = c + c' a + c'' a^2 / 2 ;  theta(t + a) = theta + omega a
        x[0] = x[0] + x[1] * ahead_s + 0.5 * x[2] * ahead_s * ahead_s
        x[3] = x[3] + x[4] * ahead_s
        return float(self._hx(x)[0, 0])

    def periodic_part(self, ahead_s: float = 0.0) -> float:
        """The Fourier part alone ``ahead_s`` after the latest sample (m; 0 if trend-only)."""
        return self.predict(ahead_s) - self._trend(ahead_s)

    def _trend(self, ahead_s: float) -> float:
        x = self.ekf.x.ravel()
        return float(x[0] + x[1] * ahead_s + 0.5 * x[2] * ahead_s * ahead_s)


class ReferenceTracker31b67b1:
    """The admittance reference a policy commanded, rebuilt from its own actions and the
    observation (relative to its value at reset, m), and the tool-face height it implies.

    Over a step the admittance law adds ``v_ff h - C K_P (e_end - e_start) - C K_I dt
    sum(e)`` (``C = 1 / (c K_hat)``); ``dt sum(e)`` is the change of the observed error
    integral, ``e`` the observed force error, and the rest is in the action sent, so the
    reference is known exactly up to the rate limit (clipped here to ``max_speed h`` per
    step) and the float32 rounding of the observation. The tool face follows it after the
    command latency and the robot's lag: ``z(t) = r(t - T_lat - tau)`` (linear between steps;
    the whole step's motion, not one velocity sample).
    """

    def __init__(self, env, lag_s: float | None = None):
        base = env.unwrapped
        sc = base.scenario
        self.mapper = base.mapper
        self.layout = base.obs_layout
        self.c = sc.stiffness_scale
        self.step_dt = sc.task.step_dt_s
        self.latency_s = max(sc.control_latency_ticks, 1) * sc.task.dt_s
        self.lag_s = robot_lag_s(env, lag_s)
        self.force_desired = sc.task.force_desired_n
        # the reference moves at most max_speed per tick: max_speed * h per step
        self._max_dr = sc.robot.max_speed_m_s * self.step_dt
        self.reset()

    def reset(self) -> None:
        self.reference_m = 0.0
        self.time_s = 0.0
        self._history = [(0.0, 0.0)]
        self._e_prev = self.force_desired
        self._i_prev = 0.0

    def update(self, obs, sent) -> None:
        """After a step: ``obs`` it returned, ``sent`` the action that ran it (None at reset)."""
        e = float(obs[self.layout["force_error"]][0])
        integral = float(obs[self.layout["force_error_integral"]][0])
        if sent is not None:
            a = np.asarray(sent, dtype=float)[None]
            k_hat, kp, ki, vff = (float(v[0]) for v in self.mapper.to_params(a))
            compliance = 1.0 / (self.c * k_hat)
            # dr = v_ff h - C K_P (e_end - e_start) - C K_I dt sum(e), within the rate limit
            dr = (
                vff * self.step_dt
                - compliance * kp * (e - self._e_prev)
                - compliance * ki * (integral - self._i_prev)
            )
            self.reference_m += min(max(dr, -self._max_dr), self._max_dr)
            self.time_s += self.step_dt
            self._history.append((self.time_s, self.reference_m))
            if len(self._history) > 64:
                del self._history[:32]
        self._e_prev, self._i_prev = e, integral

    def tool_height(self, t_s: float) -> float:
        """The reference that reached the robot at ``t_s``: the tool-face height, m."""
        t, r = zip(*self._history, strict=True)
        return float(np.interp(t_s - self.latency_s - self.lag_s, t, r))


def action_31b67b1(self, k_hat: float, vff: float = 0.0) -> np.ndarray:
    k = float(np.clip(k_hat, *self.k_range))
    return self.mapper.from_params(k, self.kp_mult, self.ki_mult, vff)


def act_31b67b1(self, obs, info=None):
    self.tracker.update(obs, self._sent)
    k_probe = self.update_estimate(obs)
    force = float(obs[self.layout["force_raw"]][0])
    fd = self.scenario.task.force_desired_n
    in_contact = float(obs[self.layout["force_filtered"]][0]) > self.contact_force_n
    if not (in_contact and self.contact_time_s >= self.warmup_s):
        self.predicting = False
        a = self._action(k_probe)
    else:
        if not self.predicting:
            self.motion.reset()
            self.predicting = True
        # z*_n = z(t_n) + (F_n - F_d) / K_w,  K_w = (c + 1) K_probe
        # (under-estimating K_w makes the correction overshoot and, with the loop's delay,
        # ring at ~1 / (2 delay); over-estimating only slows it)
        # the estimate jitters step to step; the target sample uses it smoothed (in log,
        # a fraction stiffness_smoothing of the way per step)
        if self._log_k is None:
            self._log_k = float(np.log(k_probe))
        self._log_k += self.stiffness_smoothing * (float(np.log(k_probe)) - self._log_k)
        k_w = (self.c + 1.0) * float(np.exp(self._log_k))
        # the probe's own 20 Hz share of the raw force, (K_probe - m w^2) a sin(w t)
        # (the probe's command is the instrument's, known to its user)
        force -= (k_probe - self.inertia_n_per_m) * self._probe_offset(self.time_s)
        sample = self._tool_height(self.time_s) + (force - fd) / k_w
        self.motion.update(self.time_s, sample)
        lead = self.latency_s + self.lag_s
        trend_slope = float(self.motion.ekf.x[1, 0])
        if self.level == "pi":
            # only the predicted motion of the target over the step (at its arrival) is fed
            # forward; the paper's PI loop corrects the level
            vff = (
                self.motion.periodic_part(lead + self.step_dt) - self.motion.periodic_part(lead)
            ) / self.step_dt + self.slope_weight * trend_slope
        else:
            # r(t_end) = z*_n + z*_hat(t_end + T_lat + tau) - z*_hat(t_n): the level from
            # the latest sample (no filter lag inside the loop), the motion from the model
            ahead = self.step_dt + lead
            target = (
                sample
                + self.motion.periodic_part(ahead)
                - self.motion.periodic_part(0.0)
                + self.slope_weight * trend_slope * ahead
            )
            # move a fraction `correction` of the way (the loop's noise and damping): the
            # rest of the reference follows the predicted motion over the step
            step_motion = self.motion.periodic_part(ahead) - self.motion.periodic_part(lead)
            target = self.correction * target + (1.0 - self.correction) * (
                self.reference_m + step_motion
            )
            vff = (target - self.reference_m) / self.step_dt
        limit = self.mapper.ff_limit
        vff = float(np.clip(vff, -limit, limit))
        k = float(np.clip(k_probe, *self.k_range))
        if self.level == "deadbeat":
            a = self.mapper.from_params(k, self.kp_floor, self.kp_floor, vff)
        else:
            a = self.mapper.from_params(k, self.kp_mult, self.ki_mult, vff)
    self._sent = np.asarray(a, dtype=float)
    return a
