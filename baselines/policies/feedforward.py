"""The motion-compensating policies: the target trajectory estimated from the force and the
stiffness estimate, its motion predicted across the loop delay (a Fourier-series EKF,
:class:`baselines.motion.FourierMotionEKF`) and fed forward (:class:`PredictiveFeedForward`
after Yuen et al. 2010; :class:`AdaptiveFeedForward`, the paper's future work;
:class:`PredictiveLockIn`), and the admittance reference they rebuild from their own actions
(:class:`ReferenceTracker`)."""

from __future__ import annotations

import numpy as np

from baselines.estimators import ESTIMATORS
from baselines.motion import FourierMotionEKF
from baselines.policies.adaptive import AdaptiveStiffness
from baselines.policies.base import _clip, robot_lag_s

__all__ = [
    "ReferenceTracker",
    "PredictiveFeedForward",
    "AdaptiveFeedForward",
    "PredictiveLockIn",
]


class ReferenceTracker:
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
        # the references sent (m) and their times (s), for np.interp
        self._times = [0.0]
        self._refs = [0.0]
        self._e_prev = self.force_desired
        self._i_prev = 0.0

    def update(self, obs, sent) -> None:
        """After a step: ``obs`` it returned, ``sent`` the action that ran it (None at reset)."""
        e = float(obs[self.layout["force_error"]][0])
        integral = float(obs[self.layout["force_error_integral"]][0])
        if sent is not None:
            # the mapper's to_params in floats (to_params_one: bit for bit the same); `sent`
            # is an action from_params clipped
            k_hat, kp, ki, vff = self.mapper.to_params_one(np.asarray(sent, dtype=float).tolist())
            compliance = 1.0 / (self.c * k_hat)
            # dr = v_ff h - C K_P (e_end - e_start) - C K_I dt sum(e), within the rate limit
            dr = (
                vff * self.step_dt
                - compliance * kp * (e - self._e_prev)
                - compliance * ki * (integral - self._i_prev)
            )
            self.reference_m += min(max(dr, -self._max_dr), self._max_dr)
            self.time_s += self.step_dt
            self._times.append(self.time_s)
            self._refs.append(self.reference_m)
            if len(self._times) > 64:
                del self._times[:32]
                del self._refs[:32]
        self._e_prev, self._i_prev = e, integral

    def tool_height(self, t_s: float) -> float:
        """The reference that reached the robot at ``t_s``: the tool-face height, m."""
        return float(np.interp(t_s - self.latency_s - self.lag_s, self._times, self._refs))


class PredictiveFeedForward(AdaptiveStiffness):
    """Motion-compensating force control: the target trajectory estimated, predicted across
    the loop delay and fed forward (non-privileged: only the observation).

    After Yuen, Perrin, Vasilyev, del Nido and Howe, IEEE T-RO 26(5):888, 2010 ("Force
    tracking with feed-forward motion estimation for beating heart surgery": a Fourier-series
    EKF of the tissue motion, predicted across the delay and fed forward, halved the force
    fluctuation in vivo), with the target depth corrected from the stiffness estimate.

    Every step (``h``, 20 ms) it

    1. reconstructs the admittance reference ``r`` it commanded (relative to its start) from
       its own actions and the observation: over a step the law adds
       ``v_ff h - C K_P (e_end - e_start) - C K_I dt sum(e)``, and ``dt sum(e)`` is the change
       of the observed error integral;
    2. estimates the tool-face height as the reference that reached the robot,
       ``z = r(t - T_lat - tau)`` (``T_lat`` the command latency, ``tau`` the robot's lag);
    3. forms the *target sample* -- the height at which the force would have been ``F_d`` --
       from the raw force through the estimated wrist stiffness (tool + probe, the paper's
       scaling: ``K_w = (c + 1) K_probe``)::

           z*_n = z(t_n) + (F_n - F_d) / K_w

       (a stiffness change along the path moves ``z*`` at once: the depth is corrected
       directly, not through the slow PI loop);
    4. runs :class:`baselines.motion.FourierMotionEKF` on ``z*`` (heartbeat: the Fourier
       part; respiration and the depth changes along the path: its trend) and commands the
       reference onto the prediction across the delay::

           r(t_end) = z*_hat(t_end + T_lat + tau),   v_ff = (r(t_end) - r(t_now)) / h

    This closes a loop like a Smith predictor on absolute positions: each command is
    computed from where the tool was measured to be, so the commands still in flight are not
    counted twice; a stiffness estimate ``K_hat`` off by a factor ``g`` scales the
    correction by ``1/g`` (stable for ``K_hat > K / 2``; over-estimation only slows, like the
    paper's loop). The PI loop is kept at its lowest gains (it adds little and is read back
    in step 1). Before ``warmup_s`` of contact, and whenever the contact force drops below
    ``contact_force_n``, it is the paper's adaptive controller (``adaptive_rls``).
    Needs ``action_mode="gains_ff"``.
    """

    name = "predictive_ff"
    action_mode = "gains_ff"
    estimator_name = "rls"

    def __init__(
        self,
        env,
        lag_s: float | None = None,
        harmonics: int = 3,
        measurement_std_m: float = 1e-5,
        jerk_std_m_s3: float = 0.01,
        slope_weight: float = 0.5,
        correction: float = 0.6,
        stiffness_smoothing: float = 1.0,
        level: str = "deadbeat",
        fallback_delays: float = 3.0,
        estimator: str | None = None,
        **kwargs,
    ):
        """``lag_s``: the robot's lag (default ``2 zeta / omega`` of the scenario's robot,
        0 on the PyBullet arm); the motion filter's settings; ``fallback_delays``: after how
        many loop delays (command latency + robot lag + one step) of untrusted estimates the
        target sample assumes the stiffest tissue (``fallback_s`` overrides it);
        ``estimator``: the probe channel's estimator by short name
        (:data:`baselines.estimators.ESTIMATORS`; default the class's, the paper's RLS);
        ``kwargs`` go to :class:`AdaptiveStiffness` (and the estimator)."""
        if env.unwrapped.mapper.dim != 4:
            raise ValueError(
                f"{self.name} needs the feed-forward action: make the env with "
                "action_mode='gains_ff'"
            )
        if estimator is not None:
            if estimator not in ESTIMATORS:
                raise ValueError(f"estimator={estimator!r}: must be one of {sorted(ESTIMATORS)}")
            self.estimator_name = estimator
        self._motion_kwargs = dict(
            harmonics=harmonics, measurement_std_m=measurement_std_m, jerk_std_m_s3=jerk_std_m_s3
        )
        super().__init__(env, **kwargs)
        self.tracker = ReferenceTracker(env, lag_s)
        self.lag_s, self.latency_s = self.tracker.lag_s, self.tracker.latency_s
        if not (np.isfinite(fallback_delays) and fallback_delays > 0):
            raise ValueError(f"fallback_delays={fallback_delays!r}: must be a number > 0")
        if "fallback_s" not in kwargs and level == "deadbeat":
            # the deadbeat level rings once K_hat < K / 2 (see act) and an oscillation grows
            # within a few loop delays; the paper's 0.5 s hold suits its slow PI loop only
            # (kept with level="pi"). Untrusted for longer than `fallback_delays` loop
            # delays: assume the stiffest tissue (over-estimating only slows the correction)
            loop_delay_s = self.latency_s + self.lag_s + self.step_dt
            self.fallback_s = float(fallback_delays) * loop_delay_s
        self.kp_floor = float(self.scenario.task.gain_multiplier_range[0])
        self.slope_weight = float(slope_weight)
        self.correction = float(correction)
        self.stiffness_smoothing = float(stiffness_smoothing)
        if level not in ("deadbeat", "pi"):
            raise ValueError(f"level={level!r}: must be 'deadbeat' or 'pi'")
        self.level = level
        probe = self.scenario.probe
        self._probe_w = 2.0 * np.pi * probe.frequency_hz
        self._probe_a = probe.amplitude_m

    def new_motion_filter(self):
        """A fresh motion filter with this policy's settings (one a step)."""
        return FourierMotionEKF(self.step_dt, **self._motion_kwargs)

    def reset(self, info=None):
        super().reset(info)
        self.motion = self.new_motion_filter()
        if hasattr(self, "tracker"):
            self.tracker.reset()
        self._sent = None
        self.predicting = False
        #: act as the paper's adaptive controller (``adaptive_rls`` with this estimator):
        #: the reference still tracked and the target samples still formed
        #: (``last_sample_m``), the motion filter not fed (a subclass's palpation pass)
        self.plain = False
        #: a depth plan along the path, ``d(t)`` (m, the operating depth's change from the
        #: path's start at time t; None: none, the motion filter's trend follows the depth)
        self.depth_plan = None
        #: the latest target sample z*_n (m, relative to the reference at reset; None when not
        #: predicting)
        self.last_sample_m: float | None = None
        self._log_k = None

    def _probe_offset(self, t_s: float) -> float:
        """The probe's commanded excursion ``a sin(w t)`` at ``t_s``, m."""
        return self._probe_a * float(np.sin(self._probe_w * t_s))

    @property
    def reference_m(self) -> float:
        return self.tracker.reference_m

    @property
    def time_s(self) -> float:
        return self.tracker.time_s

    def _tool_height(self, t_s: float) -> float:
        return self.tracker.tool_height(t_s)

    def act_after(self, obs, info, sent) -> np.ndarray:
        """:meth:`act` after the action ``sent`` ran (None at a reset) instead of the one this
        policy proposed last: the policy follows another controller's commands (its reference
        tracker rebuilds what was really commanded) and proposes its own action
        (:class:`baselines.scheduling.MotionFeatures` reads its motion model)."""
        self._sent = None if sent is None else np.asarray(sent, dtype=float)
        return self.act(obs, info)

    def act(self, obs, info=None):
        self.tracker.update(obs, self._sent)
        self.last_sample_m = None
        k_probe = self.update_estimate(obs)
        force = float(obs[self.layout["force_raw"]][0])
        fd = self.scenario.task.force_desired_n
        in_contact = float(obs[self.layout["force_filtered"]][0]) > self.contact_force_n
        if not (in_contact and self.contact_time_s >= self.warmup_s):
            self.predicting = False
            a = self._action(k_probe)
        elif self.plain:
            # the paper's loop acts; the target sample is still formed (for a subclass)
            self.predicting = False
            self.last_sample_m = self._target_sample(obs, k_probe, force, fd)
            a = self._action(k_probe)
        else:
            if not self.predicting:
                self.motion.reset()
                self.predicting = True
            # z*_n = z(t_n) + (F_n - F_d) / K_w,  K_w = (c + 1) K_probe
            # (under-estimating K_w makes the correction overshoot and, with the loop's delay,
            # ring at ~1 / (2 delay); over-estimating only slows it)
            sample = self._target_sample(obs, k_probe, force, fd)
            self.last_sample_m = sample
            lead = self.latency_s + self.lag_s
            plan = self.depth_plan
            if plan is not None:
                # z*_n = z_s(t_n) - d(t_n): the planned depth added back, the motion filter
                # sees the surface's motion alone, and the plan's depth at each time is taken
                # off its prediction again below
                sample = sample + plan(self.time_s)
            self.motion.update(self.time_s, sample)
            a = self._feed_forward(sample, k_probe, lead)
        self._sent = np.asarray(a, dtype=float)
        return a

    def _target_sample(self, obs, k_probe: float, force: float, fd: float) -> float:
        """The target sample ``z*_n = z(t_n) + (F_n - F_d) / K_w`` (m) from the raw force
        ``force`` (N) and the probe stiffness estimate ``k_probe`` (N/m), smoothed in log
        for ``K_w`` (the class docstring's step 3)."""
        # the estimate jitters step to step; the target sample uses it smoothed (in log,
        # a fraction stiffness_smoothing of the way per step)
        log_k = float(np.log(k_probe))
        if self._log_k is None:
            self._log_k = log_k
        self._log_k += self.stiffness_smoothing * (log_k - self._log_k)
        k_w = self._wrist_stiffness((self.c + 1.0) * float(np.exp(self._log_k)))
        # the probe's own 20 Hz share of the raw force, (K_probe - m w^2) a sin(w t)
        # (the probe's command is the instrument's, known to its user)
        force -= (k_probe - self.inertia_n_per_m) * self._probe_offset(self.time_s)
        return self._tool_height(self.time_s) + (force - fd) / k_w

    def _feed_forward(self, sample: float, k_probe: float, lead: float) -> np.ndarray:
        """The action that commands the reference onto the predicted target (the class
        docstring's step 4), from the latest target sample ``sample`` (m, with the depth
        plan's added back if there is one), the probe stiffness estimate (N/m) and the lead
        ``T_lat + tau`` (s)."""
        plan = self.depth_plan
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
            target = self._deadbeat_target(sample, ahead, trend_slope)
            # move a fraction `correction` of the way (the loop's noise and damping): the
            # rest of the reference follows the predicted motion over the step
            step_motion = self._step_motion(ahead, lead)
            if plan is not None:
                # r(t_end) = z_s_hat(t_end + T_lat + tau) - d(t_end + T_lat + tau)
                target -= plan(self.time_s + ahead)
                step_motion -= plan(self.time_s + ahead) - plan(self.time_s + lead)
            target = self.correction * target + (1.0 - self.correction) * (
                self.reference_m + step_motion
            )
            vff = (target - self.reference_m) / self.step_dt
        limit = self.mapper.ff_limit
        vff = _clip(float(vff), -limit, limit)
        k = _clip(float(k_probe), *self.k_range)
        if self.level == "deadbeat":
            a = self.mapper.from_params(k, self.kp_floor, self.kp_floor, vff)
        else:
            a = self.mapper.from_params(k, self.kp_mult, self.ki_mult, vff)
        return a

    def _wrist_stiffness(self, k_w: float) -> float:
        """The wrist stiffness (N/m) the target sample uses, from the estimate's ``k_w``
        (a subclass with a map of the tissue may know it better)."""
        return k_w

    def _deadbeat_target(self, sample: float, ahead_s: float, trend_slope: float) -> float:
        """The target ``ahead_s`` after the latest sample ``z*_n`` (m): the sample plus the
        motion the model predicts over ``ahead_s`` (its Fourier part and its trend's slope)."""
        return (
            sample
            + self.motion.periodic_part(ahead_s)
            - self.motion.periodic_part(0.0)
            + self.slope_weight * trend_slope * ahead_s
        )

    def _step_motion(self, ahead_s: float, lead_s: float) -> float:
        """The motion the model predicts between ``lead_s`` and ``ahead_s`` after the latest
        sample (m): what the reference follows over the step."""
        return self.motion.periodic_part(ahead_s) - self.motion.periodic_part(lead_s)


class AdaptiveFeedForward(PredictiveFeedForward):
    """``adaptive_rls`` plus a feed-forward of the estimated target motion (the paper's
    future work): the paper's PI loop keeps the level, and the velocity of the target
    trajectory ``z*`` (surface motion and the depth change along the path) predicted at the
    command's arrival by :class:`baselines.motion.FourierMotionEKF` is fed forward
    (:class:`PredictiveFeedForward` with ``level="pi"``).

    Its first version (a Kalman filter on force, tool position integrated from one velocity
    sample per step, and tool velocity) fed forward mostly noise: ``python -m
    baselines.studies.ff_diagnostics`` measured 6.6 mm/s of feed-forward error against 2.2 mm/s of
    surface velocity on pulsating_membrane (correlation 0.39). The tool's motion now comes
    from the whole step (:class:`ReferenceTracker`).
    """

    name = "adaptive_rls_ff"

    def __init__(
        self,
        env,
        level: str = "pi",
        slope_weight: float = 0.7,
        jerk_std_m_s3: float = 0.03,
        **kwargs,
    ):
        super().__init__(
            env, level=level, slope_weight=slope_weight, jerk_std_m_s3=jerk_std_m_s3, **kwargs
        )


class PredictiveLockIn(PredictiveFeedForward):
    """``predictive_ff`` with the gated lock-in estimator
    (:class:`baselines.estimators.LockInEstimator`, the best on the estimator bench) on the
    probe channel instead of the paper's RLS: the same loop, listed apart so the leaderboard
    shows what a better estimate buys inside it (``python -m baselines.studies.estimator_bench --loop``
    measures the same pair)."""

    name = "predictive_ff_lockin"
    estimator_name = "lockin"
