"""Gymnasium wrappers that give learned agents what the reference policy knows."""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from baselines.estimators import make_estimator

__all__ = ["StiffnessEstimate"]


class StiffnessEstimate(gym.ObservationWrapper, gym.utils.RecordConstructorArgs):
    """Runs a stiffness estimator on the probe channel of every tick and appends
    ``[log K_hat, variance of K_hat, forgetting factor]`` to the observation.

    ``log K_hat`` is the natural log of the probe stiffness estimate in N/m (clipped to
    ``[0, 12]``, so non-positive estimates read 0); the variance is in (N/m)^2 relative to
    ``K_hat^2`` (i.e. of ``log K_hat``, clipped to ``[0, 1e3]``); the forgetting factor is the
    estimator's current ``mu`` (adaptive RLS) or ``lambda``.

    Parameters
    ----------
    env : gymnasium.Env
        A softcontact environment (single, not vector).
    estimator : {"rls", "rls_exp", "kf"}
        Which estimator (see :mod:`baselines.estimators`); keyword arguments go to it.
    """

    def __init__(self, env: gym.Env, estimator: str = "rls", **estimator_kwargs):
        gym.utils.RecordConstructorArgs.__init__(self, estimator=estimator, **estimator_kwargs)
        gym.ObservationWrapper.__init__(self, env)
        base = env.unwrapped
        self.layout = base.obs_layout
        self.estimator = make_estimator(estimator, base.scenario.task.dt_s, **estimator_kwargs)
        space = env.observation_space
        low = np.concatenate([space.low, np.array([0.0, 0.0, 0.0], np.float32)])
        high = np.concatenate([space.high, np.array([12.0, 1e3, 1.0], np.float32)])
        self.observation_space = gym.spaces.Box(low, high, dtype=np.float32)

    def reset(self, **kwargs):
        self.estimator.reset()
        return super().reset(**kwargs)

    def observation(self, observation):
        disp = observation[self.layout["probe_displacement"]]
        force = observation[self.layout["probe_force"]]
        for d, f in zip(disp, force, strict=True):
            self.estimator.update(float(d), float(f))
        k = float(self.estimator.stiffness)
        log_k = float(np.clip(np.log(k), 0.0, 12.0)) if k > 0 else 0.0
        rel_var = float(self.estimator.stiffness_variance) / max(k * k, 1.0)
        extra = np.array(
            [
                log_k,
                np.clip(rel_var, 0.0, 1e3),
                np.clip(float(np.mean(self.estimator.forgetting)), 0.0, 1.0),
            ],
            dtype=np.float32,
        )
        return np.concatenate([observation, extra]).astype(np.float32)
