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
``adaptive_rls_ff`` beyond the paper (its future work): ``adaptive_rls`` plus a Kalman filter
                    on force and tool motion estimating the surface velocity, fed forward
                    (needs ``action_mode="gains_ff"``)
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

import numpy as np
from filterpy.kalman import KalmanFilter

from baselines.estimators import make_estimator
from baselines.stability import LoopModel, critically_damped_gains
from softcontact_env.groundtruth import operating_stiffness

__all__ = ["Policy", "make_policy", "POLICIES"]


class Policy:
    """Base class: reads the env's action mapping and observation layout once."""

    name = "policy"
    privileged = False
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
        op = operating_stiffness(self.scenario, tissue)
        return float(np.max(op["stiffness_probe_n_per_m"]))

    def reset(self, info: dict | None = None) -> None:
        # the episode's tissue (procedural scenarios draw one per reset)
        tissue = getattr(self.env, "tissue_config", None)
        if tissue is not None and tissue is not self._tissue:
            self._tissue = tissue
            self.k_safe = self._stiffest(tissue)

    def _action(self, k_hat: float, vff: float = 0.0) -> np.ndarray:
        k = float(np.clip(k_hat, *self.k_range))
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
        self.estimator = make_estimator(self.estimator_name, self.dt, **estimator_kwargs)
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
        worst = 0.0
        for d, f in zip(disp, force, strict=True):
            self.estimator.update(d, f)
            worst = max(worst, abs(float(self.estimator.error)))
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


class AdaptiveFeedForward(AdaptiveStiffness):
    """``adaptive_rls`` plus surface-motion feed-forward (the paper's future work).

    A linear Kalman filter (filterpy) at the decision rate on the state of the paper's
    commented-out EKF extended by the surface acceleration, ``X = [F, z, z', z'', x, x']``
    (contact force N; surface and tool positions m, relative to the tool at first contact;
    velocities m/s; acceleration m/s^2)::

        F_{k+1}   = K (z - x)_{k+1} + D (z' - x')_{k+1}     (with z, x advanced one step)
        z_{k+1}   = z + z' h + z'' h^2 / 2,   z'_{k+1} = z' + z'' h,   z''_{k+1} = z'' + w
        x_{k+1}   = x + x' h,                 x'_{k+1} = x' + w_x

    measuring the raw wrist force, the tool velocity, and the tool position integrated from
    it. ``K, D`` are what the wrist feels, tool + probe: ``(c + 1)`` times the probe estimate
    (linear law). The feed-forward is the surface velocity predicted ``lead_s`` ahead,
    ``z' + z'' lead``: a command takes the loop's latency to reach the tool, but with this
    filter a lead of the loop latency made tracking worse on pulsating_membrane and cardiac
    (the acceleration estimate is too noisy), so the default is 0 -- try
    ``make_policy("adaptive_rls_ff", env, lead_s=0.06)``.
    """

    name = "adaptive_rls_ff"
    action_mode = "gains_ff"
    estimator_name = "rls"

    def __init__(
        self,
        env,
        jerk_std_m_s3: float = 0.5,
        force_std_n: float = 0.05,
        velocity_std_m_s: float = 2e-4,
        lead_s: float = 0.0,
        **kwargs,
    ):
        """The motion filter's noise levels and lead; ``kwargs`` go to
        :class:`AdaptiveStiffness` (gains, safeguards, estimator parameters)."""
        if env.unwrapped.mapper.dim != 4:
            raise ValueError(
                "adaptive_rls_ff needs the feed-forward action: make the env with "
                "action_mode='gains_ff'"
            )
        self.jerk_std = jerk_std_m_s3
        self.force_std = force_std_n
        self.velocity_std = velocity_std_m_s
        super().__init__(env, **kwargs)
        self.lead_s = float(lead_s)
        if self.lead_s < 0:
            raise ValueError(f"lead_s={lead_s!r}: must be >= 0")

    def reset(self, info=None):
        super().reset(info)
        h = self.step_dt
        kf = KalmanFilter(dim_x=6, dim_z=3)
        kf.x = np.zeros((6, 1))
        kf.P = np.diag([1.0, 1e-4, 1e-4, 1e-2, 1e-4, 1e-4])
        # white jerk on the surface, white acceleration on the tool (discrete Wiener models)
        qj = self.jerk_std**2
        surf = qj * np.array(
            [
                [h**5 / 20, h**4 / 8, h**3 / 6],
                [h**4 / 8, h**3 / 3, h**2 / 2],
                [h**3 / 6, h**2 / 2, h],
            ]
        )
        qa = (10 * self.velocity_std) ** 2 / h
        tool = qa * np.array([[h**3 / 3, h**2 / 2], [h**2 / 2, h]])
        q = np.zeros((6, 6))
        q[0, 0] = self.force_std**2
        q[1:4, 1:4] = surf
        q[4:, 4:] = tool
        kf.Q = q
        kf.R = np.diag([self.force_std**2, 1e-8, self.velocity_std**2])
        kf.H = np.zeros((3, 6))
        kf.H[0, 0] = kf.H[1, 4] = kf.H[2, 5] = 1.0
        self.kf = kf
        self.tool_position = 0.0
        self.tracking = False

    def _transition(self, k: float, d: float) -> np.ndarray:
        h = self.step_dt
        f = np.eye(6)
        f[1, 2], f[1, 3], f[2, 3] = h, 0.5 * h * h, h
        f[4, 5] = h
        # F_{k+1} = K (z_{k+1} - x_{k+1}) + D (z'_{k+1} - x'_{k+1}), in the current state
        f[0] = [0.0, k, k * h + d, 0.5 * k * h * h + d * h, -k, -(k * h + d)]
        return f

    def act(self, obs, info=None):
        k_probe = self.update_estimate(obs)
        force = float(obs[self.layout["force_raw"]][0])
        v_tool = float(obs[self.layout["tool_velocity"]][0])
        self.tool_position += v_tool * self.step_dt
        vff = 0.0
        if self.contact_time_s >= self.warmup_s:
            # the wrist feels tool + probe: (c + 1) K_probe for the linear law
            k_total = (self.c + 1.0) * k_probe
            d_total = max((self.c + 1.0) * float(self.estimator.damping), 0.0)
            if not self.tracking:  # start the filter at the current contact state
                x0 = [
                    force,
                    self.tool_position + force / k_total,
                    0.0,
                    0.0,
                    self.tool_position,
                    v_tool,
                ]
                self.kf.x = np.array(x0, dtype=float).reshape(6, 1)
                self.tracking = True
            self.kf.predict(F=self._transition(k_total, d_total))
            self.kf.update(np.array([[force], [self.tool_position], [v_tool]]))
            # z' + z'' lead: the surface velocity when the command reaches the tool
            vff = float(self.kf.x[2, 0] + self.kf.x[3, 0] * self.lead_s)
        else:
            self.tracking = False
        vff = float(np.clip(vff, -self.mapper.ff_limit, self.mapper.ff_limit))
        return self._action(k_probe, vff)


POLICIES = {
    cls.name: cls
    for cls in (
        FixedGains,
        AdaptiveStiffness,
        AdaptiveRLSExp,
        AdaptiveKF,
        Oracle,
        AdaptiveFeedForward,
    )
}


def make_policy(name: str, env, **kwargs) -> Policy:
    """Build a reference policy by name (see the module docstring) for ``env``."""
    if name not in POLICIES:
        raise ValueError(f"policy={name!r}: must be one of {sorted(POLICIES)}")
    return POLICIES[name](env, **kwargs)
