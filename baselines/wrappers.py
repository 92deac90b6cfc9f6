"""Gymnasium wrappers that give learned agents what the reference policy knows."""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from baselines.scheduling import FEATURE_HIGH, FEATURE_LOW, SchedulingFeatures

__all__ = ["StiffnessEstimate"]


class StiffnessEstimate(gym.ObservationWrapper, gym.utils.RecordConstructorArgs):
    """Runs a stiffness estimator on the probe channel of every step's ticks and appends the
    scheduling variable (:mod:`baselines.scheduling`) to the observation:
    ``[k_hat_action, k_hat_log_rel_std]``, the estimate (plus the probe's inertia) as the
    action coordinate that selects it, in ``[-1, 1]``, and ``ln(sigma_K / K)``.

    The same features the agents trained with ``observe_estimator`` see
    (``agents.features.VecSchedulingFeatures``, the batched form).

    Parameters
    ----------
    env : gymnasium.Env
        A softcontact environment (single, not vector).
    estimator : str
        One of :data:`baselines.estimators.ESTIMATORS` (``rls``: the paper's).
    """

    def __init__(self, env: gym.Env, estimator: str = "rls"):
        from baselines.estimators import force_delay_s

        gym.utils.RecordConstructorArgs.__init__(self, estimator=estimator)
        gym.ObservationWrapper.__init__(self, env)
        base = env.unwrapped
        self.features = SchedulingFeatures(
            base.scenario, base.obs_layout, estimator, 1, force_delay_s(env)
        )
        space = env.observation_space
        low = np.concatenate([space.low, FEATURE_LOW])
        high = np.concatenate([space.high, FEATURE_HIGH])
        self.observation_space = gym.spaces.Box(low, high, dtype=np.float32)

    def reset(self, **kwargs):
        """At a reset the fresh estimator's features (a reset observation carries no probe
        response: nothing is fed)."""
        obs, info = self.env.reset(**kwargs)
        self.features.reset()
        return self._append(obs, self.features.features()[0]), info

    def observation(self, observation):
        """A step's observation: its probe samples fed to the estimator, then its features."""
        return self._append(observation, self.features(np.asarray(observation)[None])[0])

    @staticmethod
    def _append(observation, extra) -> np.ndarray:
        return np.concatenate([observation, extra]).astype(np.float32)
