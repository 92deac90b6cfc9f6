"""The scheduling variable as an observation for SB3 vector envs (``observe_estimator`` in
``configs/training/agents.yaml``): :class:`VecSchedulingFeatures` appends a reference
estimator's ``K_hat`` and its uncertainty (:mod:`baselines.scheduling`: the features, their
units and ranges) to every sub-env's observation, all sub-envs' estimators stepped as one
batch.

At a reset the features are the fresh estimator's (no sample fed: a reset observation carries
no probe response); every later observation's probe samples are fed, one step's ticks in
order, before its features are read. An episode's last observation (SB3's
``infos[i]["terminal_observation"]``) gets the features of its samples, then that sub-env's
estimator starts over. ``agents.policy.LearnedPolicy`` computes the same features for one env
of either backend, so an agent acts on the leaderboard with what it trained on.
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper

from baselines.scheduling import FEATURE_HIGH, FEATURE_LOW, SchedulingFeatures

__all__ = ["VecSchedulingFeatures", "augmented_space"]


def augmented_space(space) -> spaces.Box:
    """``space`` (a ``Box``) with the scheduling features' bounds appended."""
    if not isinstance(space, spaces.Box):
        raise ValueError(f"observation_space={space!r}: must be a Box")
    low = np.concatenate([space.low, FEATURE_LOW]).astype(np.float32)
    high = np.concatenate([space.high, FEATURE_HIGH]).astype(np.float32)
    return spaces.Box(low, high, dtype=np.float32)


class VecSchedulingFeatures(VecEnvWrapper):
    """Appends :class:`baselines.scheduling.SchedulingFeatures` to a softcontact vector env's
    observations (an :class:`agents.vec_env.BatchedVecEnv`, or a ``DummyVecEnv`` of
    ``SoftContactEnv``).

    Parameters
    ----------
    venv : VecEnv
        Its sub-envs expose ``scenario`` and ``obs_layout`` (``get_attr``).
    estimator : str
        One of :data:`baselines.estimators.ESTIMATORS` (``rls``: the paper's).
    force_delay_s : float
        The force channel's delay behind the probe, s (0 on the reduced backend).
    """

    def __init__(self, venv: VecEnv, estimator: str = "rls", force_delay_s: float = 0.0):
        scenario = venv.get_attr("scenario", [0])[0]
        layout = venv.get_attr("obs_layout", [0])[0]
        self.features = SchedulingFeatures(
            scenario, layout, estimator, venv.num_envs, force_delay_s
        )
        super().__init__(venv, observation_space=augmented_space(venv.observation_space))

    def reset(self) -> np.ndarray:
        obs = self.venv.reset()
        self.features.reset()
        return self._append(np.asarray(obs), self.features.features())

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        done = np.flatnonzero(dones)
        # the samples of each sub-env's step: an ended episode's are in its last observation
        stepped = np.array(obs, copy=True)
        for i in done:
            stepped[i] = infos[i]["terminal_observation"]
        feats = self.features(stepped)
        for i in done:
            infos[i]["terminal_observation"] = self._append(stepped[i][None], feats[i][None])[0]
        if done.size:
            self.features.reset(done)
            feats = self.features.features()
        return self._append(obs, feats), rewards, dones, infos

    @staticmethod
    def _append(obs: np.ndarray, feats: np.ndarray) -> np.ndarray:
        return np.concatenate([np.asarray(obs, dtype=np.float32), feats], axis=1)
