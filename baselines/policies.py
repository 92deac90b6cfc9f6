"""The classical reference policies: plain objects with ``reset(info=None)`` and
``act(obs, info) -> action``, built with :func:`make_policy`.

=================== ===========================================================================
name                what it does
=================== ===========================================================================
``fixed``           the paper's non-adaptive controller: constant gains, ``K_hat`` = the
                    stiffest operating stiffness along the path (stable everywhere)
``adaptive_rls``    the paper's method: ``K_hat`` from :class:`RLSAdaptiveForgetting` on the
                    probe channel, PI gains critically damped for ``K_hat = K``
``adaptive_rls_exp`` the same with exponential-forgetting RLS
``adaptive_kf``     the same with a random-walk Kalman filter (filterpy)
``oracle``          PRIVILEGED: ``adaptive_rls`` with a perfect estimator (``K_hat`` = the
                    true probe stiffness from ``info``)
``adaptive_lockin`` the same with the gated lock-in estimator
``adaptive_rls_ff`` beyond the paper (its future work): the paper's PI loop plus the predicted
                    velocity of the target trajectory fed forward (``gains_ff``)
``predictive_ff``   motion compensation after Yuen et al. 2010: the target height from the
                    force and the stiffness estimate, a Fourier-series EKF of its motion,
                    predicted across the loop delay and commanded (``gains_ff``)
``predictive_ff_lockin`` the same with the lock-in estimator
``clairvoyant``     PRIVILEGED: the task's limit (the exact future target trajectory)
=================== ===========================================================================

The adaptive policies hold the fixed policy's safe ``K_hat`` until the tool has been in
contact for ``warmup_s`` (the estimate needs the probe's force response), then use the
estimate, clipped to the action's range, with three safeguards that the paper does not
describe but its stability analysis motivates (under-estimation destabilises, over-estimation
only slows): an estimate is accepted only after ``clean_steps`` steps whose residuals stayed
below ``gate_n`` (the model explains the probe channel -- not so while the band-pass rings
after a sharp stiffness edge); ``K_hat`` rises at once but falls by at most ``max_drop`` per
step; after ``fallback_s`` without a clean step it returns to the safe value.
"""

from __future__ import annotations

import functools

import numpy as np

from baselines.estimators import ESTIMATORS, force_delay_s, make_estimator
from baselines.motion import FourierMotionEKF
from baselines.stability import LoopModel, critically_damped_gains
from softcontact_env.groundtruth import operating_stiffness, target_trajectory

__all__ = ["Policy", "make_policy", "POLICIES"]


def _clip(v: float, lo: float, hi: float) -> float:
    """``float(np.clip(v, lo, hi))`` for floats, in floats: a NaN ``v`` or bound gives NaN,
    below ``lo`` gives ``lo``, then above ``hi`` gives ``hi``, else ``v`` itself (numpy's
    clip: a zero keeps its sign against a bound of the other sign;
    ``tests/baselines/test_motion_replay.py::test_float_clip_equals_np_clip`` checks it)."""
    if v != v:
        return float(v)
    if lo != lo:
        return float(lo)
    m = lo if v < lo else v
    if hi != hi:
        return float(hi)
    return float(hi if m > hi else m)


@functools.lru_cache(maxsize=256)
def _stiffest_probe(scenario, tissue) -> float:
    """``max`` of :func:`softcontact_env.groundtruth.operating_stiffness`'s probe stiffness
    (N/m), cached per (scenario, tissue): its bisection costs ~40 ms, and a leaderboard cell
    builds and resets one policy per seed on the same configs."""
    op = operating_stiffness(scenario, tissue)
    return float(np.max(op["stiffness_probe_n_per_m"]))


class Policy:
    """Base class: reads the env's action mapping and observation layout once."""

    name = "policy"
    privileged = False
    #: reads its env's simulation state while it acts (``env.unwrapped.sim``): the
    #: leaderboard then steps its episodes each in its own env, not as rows of one backend
    reads_sim = False
    #: the env's ``action_mode`` the policy acts in
    action_mode = "gains"

    def __init__(self, env, kp: float | None = None, ki: float | None = None):
        base = env.unwrapped
        self.env = base
        self.scenario = base.scenario
        self.mapper = base.mapper
        self.layout = base.obs_layout
        self.dt = self.scenario.task.dt_s
        self.step_dt = self.scenario.task.step_dt_s
        self.c = self.scenario.stiffness_scale
        t = self.scenario.task
        model = LoopModel.from_scenario(self.scenario)
        tuned_kp, tuned_ki = critically_damped_gains(model, t.kp_nominal)
        self.kp = tuned_kp if kp is None else kp
        self.ki = tuned_ki if ki is None else ki
        self.kp_mult = self.kp / t.kp_nominal
        self.ki_mult = self.ki / t.ki_nominal
        self.k_range = t.stiffness_range_n_per_m
        self._tissue = None
        self.k_safe = self._stiffest(None)

    def _stiffest(self, tissue) -> float:
        """The stiffest probe stiffness along the path at the operating depth (N/m)."""
        try:
            return _stiffest_probe(self.scenario, tissue)
        except TypeError:  # a config that cannot be hashed: no cache
            return _stiffest_probe.__wrapped__(self.scenario, tissue)

    def reset(self, info: dict | None = None) -> None:
        # the episode's tissue (procedural scenarios draw one per reset)
        tissue = getattr(self.env, "tissue_config", None)
        if tissue is not None and tissue is not self._tissue:
            self._tissue = tissue
            self.k_safe = self._stiffest(tissue)

    def _action(self, k_hat: float, vff: float = 0.0) -> np.ndarray:
        k = _clip(float(k_hat), *self.k_range)
        return self.mapper.from_params(k, self.kp_mult, self.ki_mult, vff)

    def act(self, obs: np.ndarray, info: dict | None = None) -> np.ndarray:
        raise NotImplementedError


class FixedGains(Policy):
    """The paper's non-adaptive controller: ``K_hat`` tuned for the stiffest patch."""

    name = "fixed"

    def act(self, obs, info=None):
        return self._action(self.k_safe)


class Oracle(Policy):
    """PRIVILEGED: the adaptive controller with a perfect estimator, ``K_hat`` = the true
    probe stiffness from ``info`` (what ``adaptive_rls`` would use if its estimate were
    exact and instantaneous). An upper bound on what stiffness *estimation* can give; not on
    tracking, which other gains or a feed-forward can improve."""

    name = "oracle"
    privileged = True

    def act(self, obs, info=None):
        if not info or info.get("stiffness_probe_true", 0.0) <= 0.0:
            return self._action(self.k_safe)
        return self._action(float(info["stiffness_probe_true"]))


class AdaptiveStiffness(Policy):
    """``K_hat`` from an online estimator on the probe channel (paper Sec. IV-B/C)."""

    name = "adaptive_rls"
    estimator_name = "rls"

    def __init__(
        self,
        env,
        kp=None,
        ki=None,
        warmup_s: float = 0.3,
        contact_force_n: float | None = None,
        gate_n: float = 0.015,
        clean_steps: int = 3,
        max_drop: float = 0.15,
        fallback_s: float = 0.5,
        **estimator_kwargs,
    ):
        super().__init__(env, kp, ki)
        if warmup_s < 0:
            raise ValueError(f"warmup_s={warmup_s!r}: must be >= 0")
        if not 0 < max_drop < 1:
            raise ValueError(f"max_drop={max_drop!r}: must lie in (0, 1)")
        probe = self.scenario.probe
        self.inertia_n_per_m = probe.mass_kg * (2 * np.pi * probe.frequency_hz) ** 2
        self.clean_steps = int(clean_steps)
        self.max_drop = max_drop
        self.fallback_s = fallback_s
        if not gate_n > 0:
            raise ValueError(f"gate_n={gate_n!r}: must be > 0")
        self.warmup_s = warmup_s
        self.gate_n = gate_n
        self.contact_force_n = (
            0.2 * self.scenario.task.force_desired_n if contact_force_n is None else contact_force_n
        )
        self.estimator = make_estimator(
            self.estimator_name,
            self.dt,
            **instrument_kwargs(env, self.estimator_name, estimator_kwargs),
        )
        self.reset()

    def reset(self, info=None):
        super().reset(info)
        self.estimator.reset()
        self.contact_time_s = 0.0
        self.k_hat = self.k_safe
        self.gated = False
        self._clean = 0
        self._gated_s = 0.0

    def update_estimate(self, obs) -> float:
        """Run the estimator on the step's probe channel; return the ``K_hat`` to use."""
        disp = obs[self.layout["probe_displacement"]]
        force = obs[self.layout["probe_force"]]
        # the largest |residual| of the step's ticks (N)
        worst = self.estimator.update_ticks(disp, force)
        in_contact = obs[self.layout["force_filtered"]][0] > self.contact_force_n
        self.contact_time_s = self.contact_time_s + self.step_dt if in_contact else 0.0
        # F = K d + D d' has no mass term, so the probe's own inertia m p'' = -m w^2 p reads as
        # a stiffness lower by m w^2 at the excitation frequency: add it back (the probe's
        # mass is a property of the instrument, known to its user)
        est = float(self.estimator.stiffness) + self.inertia_n_per_m
        # gate: a residual above gate_n means the model does not explain the probe channel
        # (e.g. the band-pass ringing after a sharp stiffness edge): hold the last estimate
        self.gated = worst > self.gate_n
        self._clean = 0 if self.gated else self._clean + 1
        self._gated_s = self._gated_s + self.step_dt if self.gated else 0.0
        if not in_contact:
            self.k_hat = self.k_safe
        elif self._gated_s > self.fallback_s:
            # the estimator has not been trusted for a while: fall back to the safe side
            self.k_hat = max(self.k_hat, self.k_safe)
        elif (
            self.contact_time_s >= self.warmup_s
            and self._clean >= self.clean_steps
            and np.isfinite(est)
            and est > 0
        ):
            # under-estimating destabilises, over-estimating only slows: rise at once, fall
            # by at most max_drop per step
            self.k_hat = max(est, (1.0 - self.max_drop) * self.k_hat)
        return self.k_hat

    def act(self, obs, info=None):
        return self._action(self.update_estimate(obs))


class AdaptiveRLSExp(AdaptiveStiffness):
    name = "adaptive_rls_exp"
    estimator_name = "rls_exp"


class AdaptiveKF(AdaptiveStiffness):
    name = "adaptive_kf"
    estimator_name = "kf"


class AdaptiveLockIn(AdaptiveStiffness):
    """``adaptive_rls`` with the gated lock-in estimator
    (:class:`baselines.estimators.LockInEstimator`): only the probe's 20 Hz content, the
    window restarted after the ringing of an edge."""

    name = "adaptive_lockin"
    estimator_name = "lockin"


def instrument_kwargs(env, estimator: str, kwargs: dict) -> dict:
    """``kwargs`` plus what the estimator ``estimator`` takes about the instrument of ``env``
    and was not given: the force channel's delay behind the probe shaft
    (:func:`baselines.estimators.force_delay_s`; the lock-in takes it, the RLS variants
    assume none)."""
    import inspect

    out = dict(kwargs)
    params = inspect.signature(ESTIMATORS[estimator]).parameters
    if "force_delay_s" in params and "force_delay_s" not in out:
        out["force_delay_s"] = force_delay_s(env)
    return out


def robot_lag_s(env, lag_s: float | None = None) -> float:
    """The delay with which the robot follows a slowly moving reference, s: ``lag_s`` if
    given; 0 on the PyBullet arm (its resolved-rate command feeds the reference's rate
    forward); ``2 zeta / omega`` for the reduced backend's 2nd-order lag."""
    if lag_s is None:
        if getattr(env.unwrapped, "backend_name", "") == "pybullet":
            return 0.0
        robot = env.unwrapped.scenario.robot
        return 2.0 * robot.damping_ratio / robot.natural_frequency_rad_s
    if not (np.isfinite(lag_s) and lag_s >= 0):
        raise ValueError(f"lag_s={lag_s!r}: must be a finite number >= 0")
    return float(lag_s)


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

    def reset(self, info=None):
        super().reset(info)
        self.motion = FourierMotionEKF(self.step_dt, **self._motion_kwargs)
        if hasattr(self, "tracker"):
            self.tracker.reset()
        self._sent = None
        self.predicting = False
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

    def act(self, obs, info=None):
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
            log_k = float(np.log(k_probe))
            if self._log_k is None:
                self._log_k = log_k
            self._log_k += self.stiffness_smoothing * (log_k - self._log_k)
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
            vff = _clip(float(vff), -limit, limit)
            k = _clip(float(k_probe), *self.k_range)
            if self.level == "deadbeat":
                a = self.mapper.from_params(k, self.kp_floor, self.kp_floor, vff)
            else:
                a = self.mapper.from_params(k, self.kp_mult, self.ki_mult, vff)
        self._sent = np.asarray(a, dtype=float)
        return a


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


def centred_rate_limit(z_m: np.ndarray, max_step_m: float) -> np.ndarray:
    """The sequence ``z_m`` made to move by at most about ``max_step_m`` per sample, centred
    on its jumps: the mean of a forward and a backward rate limiter at twice the step. A
    jump ``h`` becomes the ramp at ``max_step_m`` per sample from ``h / (2 v)`` before to
    ``h / (2 v)`` after it (the least-squares optimum under the rate limit; at the jump's own
    sample both limiters move, so that one step is twice as large); anything slower passes
    unchanged."""
    step = 2.0 * max_step_m
    fwd = np.empty_like(z_m)
    bwd = np.empty_like(z_m)
    fwd[0] = z_m[0]
    for k in range(1, z_m.size):
        fwd[k] = fwd[k - 1] + min(max(z_m[k] - fwd[k - 1], -step), step)
    bwd[-1] = z_m[-1]
    for k in range(z_m.size - 2, -1, -1):
        bwd[k] = bwd[k + 1] + min(max(z_m[k] - bwd[k + 1], -step), step)
    return 0.5 * (fwd + bwd)


class Clairvoyant(Policy):
    """PRIVILEGED: the limit of the task -- what a controller with full knowledge of the
    tissue field, the surface motion and the path achieves.

    From the first contact on, it knows the exact future tool-face trajectory that gives
    ``F_d`` (:func:`softcontact_env.groundtruth.target_trajectory`:
    ``z*(t) = z_s(t) - d*(s(t))``), made feasible under the robot's rate limit by centring
    each jump (:func:`centred_rate_limit`: edges are anticipated), and drives the reference
    onto it through the feed-forward action, across the command latency and the robot's lag
    (its ``K_hat`` is the true probe stiffness, like ``oracle``'s)::

        r(t_end) = z*(t_end + T_lat + tau),   v_ff = (r(t_end) - r(t_now)) / h

    (``h`` the step, ``T_lat`` the command latency, ``tau`` the robot's lag: ``2 zeta / omega``
    for the reduced backend's 2nd-order lag, 0 for the PyBullet arm, ``r`` the admittance
    reference read from the simulator). The PI loop is turned down to its floor (multipliers
    at their minimum): it only sees the 0.1 s-delayed force and would add its noise; what it still
    adds is read back from the reference at the next step. What the model leaves (on the
    arm: its compliance; Hunt-Crossley damping) is removed by a slow integral of the true
    force error of each step through the true wrist stiffness (``bias_gain`` per step; the
    correction arrives after the latency, so keep it well below 0.5). Before contact it approaches like
    ``fixed``. Listed on the leaderboard, never ranked: it defines each cell's 100 of the
    normalised score.
    """

    name = "clairvoyant"
    privileged = True
    reads_sim = True
    action_mode = "gains_ff"

    def __init__(self, env, lag_s: float | None = None, bias_gain: float = 0.1):
        super().__init__(env)
        if not (np.isfinite(bias_gain) and 0.0 <= bias_gain < 0.5):
            raise ValueError(f"bias_gain={bias_gain!r}: must lie in [0, 0.5)")
        self.bias_gain = float(bias_gain)
        #: the bias integral starts this long after the first contact (the impact is over), s
        self.settle_s = 0.5
        if self.mapper.dim != 4:
            raise ValueError(
                "clairvoyant needs the feed-forward action: make the env with "
                "action_mode='gains_ff'"
            )
        self.sim = self.env.sim
        robot = self.scenario.robot
        # tau: 0 on the arm (measured: tau = 0 gives 0.037 / 0.043 N on pulsating_membrane /
        # cardiac, tau = 6 ms 0.082 / 0.081 N); 2 zeta / omega for the reduced backend
        self.lag_s = robot_lag_s(env, lag_s)
        self.latency_s = self.sim.latency * self.dt
        self.max_step_m = robot.max_speed_m_s * self.dt
        self._gain_floor = float(self.scenario.task.gain_multiplier_range[0])
        self.reset()

    def reset(self, info=None):
        super().reset(info)
        self._plan_t = None
        self._plan_z = None
        self.offset_m = 0.0
        self._contact_s = 0.0

    def _make_plan(self) -> None:
        t = self.scenario.task
        t0 = float(self.sim.time_s[0])
        horizon = t.duration_s + self.latency_s + self.lag_s + 2 * self.step_dt - t0
        times = t0 + self.dt * np.arange(int(np.ceil(max(horizon, 0.0) / self.dt)) + 2)
        target = target_trajectory(self.sim, 0, times)["target_m"]
        self._plan_t = times
        self._plan_z = centred_rate_limit(target, self.max_step_m)

    def act(self, obs, info=None):
        if not bool(self.sim.had_contact[0]):
            return self._action(self.k_safe)
        if self._plan_t is None:
            self._make_plan()
        t_now = float(self.sim.time_s[0])
        # r(t_end) = z*(t_end + T_lat + tau)
        arrive = t_now + self.step_dt + self.latency_s + self.lag_s
        self._contact_s += self.step_dt
        if self._contact_s > self.settle_s and info and "force_true_ticks" in info:
            # what the model leaves (the arm's own compliance, damping forces): integrate
            # the true force error of the last step through the true wrist stiffness
            k_w = float(info["stiffness_tool_true"] + info["stiffness_probe_true"])
            err = float(np.mean(info["force_true_ticks"])) - self.scenario.task.force_desired_n
            if k_w > 0 and np.isfinite(err):
                self.offset_m += self.bias_gain * err / k_w
        r_target = float(np.interp(arrive, self._plan_t, self._plan_z)) + self.offset_m
        r_now = float(self.sim.controller.reference_m[0])
        vff = (r_target - r_now) / self.step_dt
        limit = self.mapper.ff_limit
        vff = min(max(vff, -limit), limit)
        k_true = float(info.get("stiffness_probe_true", 0.0)) if info else 0.0
        k = k_true if k_true > 0 else self.k_safe
        return self.mapper.from_params(
            float(np.clip(k, *self.k_range)), self._gain_floor, self._gain_floor, vff
        )


POLICIES = {
    cls.name: cls
    for cls in (
        FixedGains,
        AdaptiveStiffness,
        AdaptiveRLSExp,
        AdaptiveKF,
        AdaptiveLockIn,
        Oracle,
        AdaptiveFeedForward,
        Clairvoyant,
        PredictiveFeedForward,
        PredictiveLockIn,
    )
}


def make_policy(name: str, env, **kwargs) -> Policy:
    """Build a reference policy by name (see the module docstring) for ``env``."""
    if name not in POLICIES:
        raise ValueError(f"policy={name!r}: must be one of {sorted(POLICIES)}")
    return POLICIES[name](env, **kwargs)
