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

:class:`VecMotionFeatures` (``observe_motion``) appends the motion filter's prediction
(:class:`baselines.scheduling.MotionFeatures`): one ``predictive_ff`` per sub-env follows the
actions the agent really sent. Its flow is the policy's own: at a reset it takes the reset
observation, every step the step's observation after the action that ran.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper

from baselines.scheduling import (
    FEATURE_HIGH,
    FEATURE_LOW,
    MOTION_HIGH,
    MOTION_LOW,
    MotionFeatures,
    SchedulingFeatures,
)

__all__ = ["VecSchedulingFeatures", "VecMotionFeatures", "augmented_space"]


def augmented_space(space, low=FEATURE_LOW, high=FEATURE_HIGH) -> spaces.Box:
    """``space`` (a ``Box``) with the features' bounds ``low``, ``high`` appended (default
    the scheduling features')."""
    if not isinstance(space, spaces.Box):
        raise ValueError(f"observation_space={space!r}: must be a Box")
    lo = np.concatenate([space.low, low]).astype(np.float32)
    hi = np.concatenate([space.high, high]).astype(np.float32)
    return spaces.Box(lo, hi, dtype=np.float32)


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


class VecMotionFeatures(VecEnvWrapper):
    """Appends :class:`baselines.scheduling.MotionFeatures` to the observations of a
    softcontact vector env (``action_mode="gains_ff"``): one motion-compensating reference
    policy per sub-env, fed the actions the agent sent (clipped to [-1, 1] and float32, as the
    env applies them).

    On an :class:`agents.vec_env.BatchedVecEnv` each reference is built on its row
    (:class:`softcontact_env.backends.rows.RowEnv`); on a ``DummyVecEnv`` of ``SoftContactEnv``
    on its sub-env. The references' RLS estimators step as one batch
    (:class:`baselines.estimators.RowBatch`; a sub-env whose episode ended steps its row alone
    on its reset observation, :meth:`~baselines.estimators.RowBatch.step_row`); other
    estimators (lock-in) each step on their own. Both give the features of one shadow
    reference per single env, bit for bit
    (``tests/agents/test_features.py::test_vec_motion_features_equal_one_shadow_per_env_across_a_reset``).

    Parameters
    ----------
    venv : BatchedVecEnv, RandomizedBatchedVecEnv or DummyVecEnv
        The plain envs (a ``RandomizedBatchedVecEnv``'s references are told its nominal
        scenario, not their group's draw).
    reference : str
        ``predictive_ff`` (default), ``predictive_ff_lockin`` or ``adaptive_rls_ff``.
    batch_estimators : bool
        Step the references' RLS estimators as one batch (default); False: each its own (the
        former form, for ``python -m softcontact_env.perf train``).
    residual_scale : float or None
        None (default): the agent's actions run as they are. A number ``s > 0``: the agent is
        a residual on its reference (:mod:`agents.residual`): sub-env ``i`` runs
        ``clip(a_ref_i + s a_i, -1, 1)``, ``a_ref_i`` the action reference ``i`` proposed on
        the observation the agent sees, and the reference follows that sum. With a zero
        action every sub-env runs the reference policy alone, bit for bit.
    """

    def __init__(
        self,
        venv,
        reference: str = "predictive_ff",
        batch_estimators: bool = True,
        residual_scale: float | None = None,
    ):
        from stable_baselines3.common.vec_env import DummyVecEnv

        from agents.vec_env import BatchedVecEnv, RandomizedBatchedVecEnv
        from baselines.estimators import RowBatch, share_estimators
        from softcontact_env.backends.rows import RowEnv

        envs: list[Any]  # RowEnv rows, or the DummyVecEnv's single envs
        if isinstance(venv, BatchedVecEnv):
            envs = [RowEnv(venv.sim, i) for i in range(venv.num_envs)]
            self._batched_env = True
        elif isinstance(venv, RandomizedBatchedVecEnv):
            # the rows of every group's backend, the references told the nominal scenario
            nominal = venv.scenario
            envs = [RowEnv(s, i, nominal) for s in venv.sims for i in range(s.n_envs)]
            self._batched_env = True
        elif isinstance(venv, DummyVecEnv):
            envs = venv.envs
            self._batched_env = False
        else:
            raise ValueError(
                f"venv={type(venv).__name__}: must be a BatchedVecEnv, a "
                "RandomizedBatchedVecEnv or a DummyVecEnv of plain envs"
            )
        self.motion = [MotionFeatures(env, reference) for env in envs]
        policies = [m.policy for m in self.motion]
        # one batch for the references' RLS estimators (rows that can also step alone)
        alone = all(RowBatch.steps_rows_alone(p.estimator) for p in policies)
        self._batches = share_estimators(policies) if alone and batch_estimators else []
        layout = venv.get_attr("obs_layout", [0])[0]
        self._disp, self._force = layout["probe_displacement"], layout["probe_force"]
        self._sent: np.ndarray | None = None
        if residual_scale is not None and not residual_scale > 0:
            raise ValueError(f"residual_scale={residual_scale!r}: must be > 0")
        self.residual_scale = residual_scale
        super().__init__(
            venv,
            observation_space=augmented_space(venv.observation_space, MOTION_LOW, MOTION_HIGH),
        )

    def _reset_infos(self) -> list:
        if self._batched_env:  # a RowEnv gives its policy the row's tissue
            return [None] * self.num_envs
        return list(self.venv.reset_infos)

    def _step_batch(self, obs: np.ndarray) -> None:
        for batch in self._batches:
            batch.step(obs[:, self._disp], obs[:, self._force])

    def reset(self) -> np.ndarray:
        obs = np.asarray(self.venv.reset())
        infos = self._reset_infos()
        for m, info in zip(self.motion, infos, strict=True):
            m.reset(info)
        self._step_batch(obs)
        feats = [m(obs[i], infos[i], None) for i, m in enumerate(self.motion)]
        self._sent = None
        return VecSchedulingFeatures._append(obs, np.stack(feats))

    def step_async(self, actions: np.ndarray) -> None:
        if self.residual_scale is not None:
            from agents.residual import residual_sum

            proposed = [m.proposed for m in self.motion if m.proposed is not None]
            if len(proposed) != self.num_envs:
                raise RuntimeError("VecMotionFeatures: step before reset")
            # a = clip(a_ref + s a_agent, -1, 1); the references follow it (agents.residual)
            total = residual_sum(np.stack(proposed), actions, self.residual_scale)
            self._sent = total
            self.venv.step_async(total.astype(np.float32))
            return
        # what the envs apply: the action clipped to [-1, 1] as float32 (SoftContactEnv)
        a = np.clip(np.asarray(actions, dtype=np.float64), -1.0, 1.0).astype(np.float32)
        self._sent = a.astype(np.float64)
        self.venv.step_async(actions)

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        obs = np.asarray(obs)
        resets = self._reset_infos()
        sent = self._sent
        if sent is None:
            raise RuntimeError("VecMotionFeatures: step_wait before step_async")
        # the samples of each sub-env's step: an ended episode's are in its last observation
        stepped = np.array(obs, copy=True)
        for i in np.flatnonzero(dones):
            stepped[i] = infos[i]["terminal_observation"]
        self._step_batch(stepped)
        feats = []
        for i, m in enumerate(self.motion):
            if dones[i]:
                term = stepped[i]
                last = m(term, infos[i], sent[i])
                infos[i]["terminal_observation"] = np.concatenate([term, last]).astype(np.float32)
                m.reset(resets[i])
                for batch in self._batches:  # its row starts over on the reset observation
                    batch.step_row(i, obs[i, self._disp], obs[i, self._force])
                feats.append(m(obs[i], resets[i], None))
            else:
                feats.append(m(obs[i], infos[i], sent[i]))
        return VecSchedulingFeatures._append(obs, np.stack(feats)), rewards, dones, infos
