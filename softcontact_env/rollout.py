"""The episode loop: one implementation for the leaderboard, the paper reproduction, the
diagnostics, the video recorder, the dataset recorder and ``softcontact-eval``.

A policy is anything with the :class:`Policy` protocol (the reference policies of
:mod:`baselines.policies`, a trained agent :class:`agents.policy.LearnedPolicy`, a user's
class)::

    from baselines.policies import make_policy
    from softcontact_env.envs import SoftContactEnv
    from softcontact_env.rollout import rollout

    env = SoftContactEnv("pulsating_membrane", backend="reduced")
    result = rollout(env, make_policy("adaptive_rls", env), seed=0, trace=True)
    result.metrics["rmse_n"], result.force_n, result.trace["k_hat_n_per_m"]

The metrics are those of :class:`softcontact_env.metrics.EpisodeMetrics` (errors of the true
contact force against ``F_d`` per 1 kHz tick) plus ``k_hat_error``, the median of
``|K_hat / K_probe - 1|`` over the steps in contact after first contact + ``settle_s``:
``K_hat`` the stiffness the action selects, ``K_probe`` the true probe stiffness; and what a
policy reports of the episode itself (its ``episode_metrics()``, if it has one: floats by
name, e.g. ``mapped_ff``'s ``map_median_error``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import gymnasium as gym
import numpy as np

from softcontact_env.metrics import EpisodeMetrics

__all__ = ["Policy", "Rollout", "RolloutResult", "rollout"]


@runtime_checkable
class Policy(Protocol):
    """What the episode loop needs of a policy.

    ``action_mode`` is the env's action mode it acts in (``"gains"``, ``"gains_ff"``, ...);
    ``privileged`` is True when it reads the ground truth in ``info`` (the oracle,
    clairvoyant). ``reset(info)`` starts an episode with the reset's ``info``;
    ``act(obs, info)`` returns the action for the observation and the previous step's
    ``info``."""

    action_mode: str
    privileged: bool

    def reset(self, info: dict | None = None) -> None: ...

    def act(self, obs: np.ndarray, info: dict | None = None) -> np.ndarray: ...


@dataclass
class RolloutResult:
    """One episode.

    Attributes
    ----------
    metrics : dict
        :meth:`EpisodeMetrics.summary` (floats; ``steps``, ``unsafe``, ``unsafe_cause``) and
        ``k_hat_error``.
    force_n : numpy.ndarray
        The true contact force per tick (N).
    stiffness_probe_n_per_m : numpy.ndarray
        The true probe stiffness per tick (N/m).
    dt_s : float
        The tick (s).
    force_start_s : float
        The time of the tick before ``force_n``'s first (s): 0, or a two-pass episode's
        pass 2's start (``force_n`` and ``stiffness_probe_n_per_m`` are pass 2's).
    trace : dict of numpy.ndarray or None
        With ``trace=True``, per step: ``time_s`` (end of the step, s), ``action`` (steps x
        action size, as the policy returned it), ``k_hat_n_per_m`` (the stiffness the clipped
        action selects), ``stiffness_probe_n_per_m`` (true, end of the step),
        ``in_contact`` and ``reward``.
    """

    metrics: dict[str, Any]
    force_n: np.ndarray
    stiffness_probe_n_per_m: np.ndarray
    dt_s: float
    trace: dict[str, np.ndarray] | None = None
    force_start_s: float = 0.0


@dataclass
class Rollout:
    """The episode loop of one env and one policy; :meth:`run` plays one episode.

    Parameters
    ----------
    env : gymnasium.Env
        A single environment of this package (``SoftContactEnv`` or one ``gym.make`` made,
        possibly wrapped).
    policy : Policy
        Acts in ``env``'s action mode.
    settle_s : float
        The settling time after first contact left out of ``rmse_n`` and ``k_hat_error``
        (s; default 1 s, :class:`EpisodeMetrics`'s).
    trace : bool
        Keep the per-step trace (:class:`RolloutResult`).
    max_steps : int or None
        Stop after this many steps (None: at termination or truncation).
    after_reset : callable or None
        ``after_reset(obs, info)`` after the reset, before the policy's.
    before_step : callable or None
        ``before_step(obs, info, action)`` after the policy acted, before the env steps.
    after_step : callable or None
        ``after_step(action, obs, reward, info)`` after each env step.

    Notes
    -----
    When :meth:`run` raises (the policy did, or it returned a non-finite action), ``steps``
    holds the number of steps played.
    """

    env: gym.Env
    policy: Policy
    settle_s: float = 1.0
    trace: bool = False
    max_steps: int | None = None
    after_reset: Callable[[np.ndarray, dict], None] | None = None
    before_step: Callable[[np.ndarray, dict, np.ndarray], None] | None = None
    after_step: Callable[[np.ndarray, np.ndarray, float, dict], None] | None = None
    steps: int = field(default=0, init=False)

    def run(self, seed: int | None = None, options: dict | None = None) -> RolloutResult:
        """Reset with ``seed``, play until the episode ends; ``ValueError`` if the policy
        returns a non-finite action (the message names the time)."""
        env, policy = self.env, self.policy
        base = env.unwrapped
        mapper = base.mapper
        self.steps = 0
        obs, info = env.reset(seed=seed, options=options)
        if self.after_reset is not None:
            self.after_reset(obs, info)
        policy.reset(info)
        metrics = EpisodeMetrics(base.scenario.task.dt_s, self.settle_s)
        keep: dict[str, list] = {k: [] for k in _TRACE} if self.trace else {}
        ratios: list[float] = []
        first = None
        while self.max_steps is None or self.steps < self.max_steps:
            action = policy.act(obs, info)
            a = np.asarray(action, dtype=float)
            if not np.all(np.isfinite(a)):
                raise ValueError(
                    f"act() returned a non-finite action {a.tolist()} at t={info.get('time', 0.0)} s"
                )
            if self.before_step is not None:
                self.before_step(obs, info, action)
            obs, reward, term, trunc, info = env.step(action)
            self.steps += 1
            metrics.add(reward, info)
            if self.after_step is not None:
                self.after_step(action, obs, reward, info)
            k_true = info["stiffness_probe_true"]
            # (two passes: pass 2's first contact, its start; pass 1 is not scored)
            if first is None and info["in_contact"] and info.get("pass", 2) != 1:
                first = info["time"]
            settled = first is not None and info["time"] >= first + self.settle_s
            k_hat = None
            if (k_true > 0 and settled) or self.trace:
                # the stiffness the (clipped) action selects, N/m
                k_hat = float(mapper.stiffness(np.clip(a[:1], -1.0, 1.0))[0])
            if k_true > 0 and settled:
                ratios.append(abs(k_hat / k_true - 1.0))
            if self.trace:
                for key, value in zip(
                    _TRACE,
                    (info["time"], a, k_hat, k_true, info["in_contact"], reward),
                    strict=True,
                ):
                    keep[key].append(value)
            if term or trunc:
                break
        out = metrics.summary()
        out["k_hat_error"] = float(np.median(ratios)) if ratios else float("nan")
        # a policy's own metrics of the episode (e.g. mapped_ff's map), floats by name
        extra = getattr(policy, "episode_metrics", None)
        if callable(extra):
            out.update({str(k): float(v) for k, v in extra().items()})
        stiffness = metrics.stiffness_probe
        return RolloutResult(
            metrics=out,
            force_n=metrics.force_trace,
            stiffness_probe_n_per_m=np.concatenate(stiffness) if stiffness else np.zeros(0),
            dt_s=metrics.dt_s,
            trace={k: np.asarray(v, dtype=float) for k, v in keep.items()} if self.trace else None,
            force_start_s=metrics.first_pass_force_trace.size * metrics.dt_s,
        )


#: the per-step trace's arrays, in the order the loop fills them
_TRACE = ("time_s", "action", "k_hat_n_per_m", "stiffness_probe_n_per_m", "in_contact", "reward")


def rollout(env: gym.Env, policy: Policy, seed: int | None = None, **kwargs: Any) -> RolloutResult:
    """One episode of ``policy`` in ``env`` from ``env.reset(seed=seed)``; ``kwargs`` are
    :class:`Rollout`'s (``settle_s``, ``trace``, ``max_steps``, ``after_reset``,
    ``before_step``, ``after_step``)."""
    return Rollout(env, policy, **kwargs).run(seed)
