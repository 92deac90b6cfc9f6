"""The paper's controllers: the fixed gains (:class:`FixedGains`) and the adaptive admittance
policy on an online stiffness estimate (:class:`AdaptiveStiffness`, with the paper's RLS;
its variants with the other estimators of :mod:`baselines.estimators`).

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

from baselines.estimators import ESTIMATORS, force_delay_s, make_estimator
from baselines.policies.base import Policy

__all__ = [
    "FixedGains",
    "AdaptiveStiffness",
    "AdaptiveRLSExp",
    "AdaptiveKF",
    "AdaptiveLockIn",
    "instrument_kwargs",
]


class FixedGains(Policy):
    """The paper's non-adaptive controller: ``K_hat`` tuned for the stiffest patch."""

    name = "fixed"

    def act(self, obs, info=None):
        return self._action(self.k_safe)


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
