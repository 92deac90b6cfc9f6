"""stable-baselines3 view of the batched reduced backend: N environments in one process.

:class:`BatchedVecEnv` is an SB3 ``VecEnv`` over :class:`softcontact_env.backends.reduced.ReducedBackend`,
so SAC/PPO/TD3 train on 1 024 environments stepped by numpy, without a subprocess per
environment. SB3's conventions: an environment that ends is reset in the same step, its last
observation goes into ``infos[i]["terminal_observation"]`` and a time-limit end sets
``infos[i]["TimeLimit.truncated"]``. Sub-environment ``i`` is seeded ``seed + i`` like
gymnasium's vector envs, so it equals ``SoftContactEnv(backend="reduced")`` reset with that
seed.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from gymnasium.error import ResetNeeded
from gymnasium.utils import seeding
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from softcontact_env.backends.reduced import ReducedBackend
from softcontact_env.config import load_scenario

__all__ = ["BatchedVecEnv", "RandomizedBatchedVecEnv"]


class BatchedVecEnv(VecEnv):
    """SB3 ``VecEnv`` over the batched reduced backend.

    Parameters
    ----------
    scenario : str
        Shipped scenario name or path to a YAML file.
    num_envs : int
    action_mode : {"gains", "gains_ff"}
    overrides : mapping, optional
        Dotted config keys, as for ``gym.make``.
    info_keys : sequence of str
        Entries of the backend's step info copied into every sub-environment's info dict each
        step (e.g. ``"force_true_ticks"`` for evaluation metrics); none by default (training
        needs only the done flags' entries).
    """

    def __init__(
        self,
        scenario: str = "static_cubes",
        num_envs: int = 64,
        action_mode: str = "gains",
        overrides: Mapping[str, Any] | None = None,
        info_keys: Sequence[str] = (),
    ):
        cfg = load_scenario(scenario, **dict(overrides or {}))
        self.sim = ReducedBackend(cfg, num_envs, action_mode)
        self.render_mode = None
        super().__init__(num_envs, self.sim.task.observation_space, self.sim.mapper.space)
        self.scenario = cfg
        self._rngs = [seeding.np_random(None)[0] for _ in range(num_envs)]
        self._actions = np.zeros((num_envs, self.sim.mapper.dim), dtype=np.float32)
        self.info_keys = tuple(info_keys)
        self._needs_reset = True

    @property
    def obs_layout(self) -> dict[str, slice]:
        """Where each component sits in the observation (``SoftContactEnv.obs_layout``)."""
        return self.sim.task.layout

    def reset(self) -> np.ndarray:
        seeds = getattr(self, "_seeds", [None] * self.num_envs)
        obs = np.zeros((self.num_envs, self.observation_space.shape[0]), dtype=np.float32)
        for i in range(self.num_envs):
            if seeds[i] is not None:
                self._rngs[i], _ = seeding.np_random(int(seeds[i]))
            obs[i] = self.sim.reset(i, self._rngs[i])
        self._reset_seeds()
        self._needs_reset = False
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        """``actions`` of shape ``(num_envs, action dim)`` exactly: anything else (a transposed
        or flattened array) would scramble actions across environments. Out-of-range values
        are clipped to [-1, 1] (NaN stays NaN, and the backend refuses it); a step before
        :meth:`reset` raises ``gymnasium.error.ResetNeeded``."""
        if self._needs_reset:
            raise ResetNeeded("BatchedVecEnv.step before reset(): call reset() first")
        a = np.asarray(actions, dtype=np.float64)
        expected = (self.num_envs, self.sim.mapper.dim)
        if a.shape != expected:
            raise ValueError(f"actions.shape={a.shape}: must be (num_envs, dim) = {expected}")
        # clipped to the action space before the float32 cast, as SoftContactEnv clips: a
        # huge action (1e300) is the bound, not an overflow to inf (in range, the same bits)
        self._actions = np.clip(a, -1.0, 1.0).astype(np.float32)

    def step_wait(self):
        obs, reward, terminated, truncated, info = self.sim.step(self._actions)
        keys = self.info_keys
        if keys:
            infos: list[dict] = [{k: info[k][i] for k in keys} for i in range(self.num_envs)]
        else:  # training: empty dicts but where an episode ends (a dict comprehension per
            # env cost 0.11 ms a step at N = 256, the empty dicts 0.02 ms)
            infos = [{} for _ in range(self.num_envs)]
        done = terminated | truncated
        for i in np.flatnonzero(done):
            infos[i]["terminal_observation"] = obs[i].copy()
            infos[i]["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
            infos[i]["unsafe"] = bool(info["unsafe"][i])
            obs[i] = self.sim.reset(i, self._rngs[i])
        return obs, reward.astype(np.float32), done, infos

    def close(self) -> None:
        pass

    def _indices(self, indices) -> Sequence[int]:
        return self._get_indices(indices)

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        return [getattr(self, attr_name) for _ in self._indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        setattr(self, attr_name, value)

    def env_method(self, method_name: str, *args, indices=None, **kwargs) -> list[Any]:
        return [getattr(self, method_name)(*args, **kwargs) for _ in self._indices(indices)]

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False for _ in self._indices(indices)]


class RandomizedBatchedVecEnv(VecEnv):
    """Domain randomisation on the batched reduced backend: ``groups`` batched backends side
    by side (:class:`BatchedVecEnv`, ``num_envs / groups`` rows each), each built once with
    its own draw of ``ranges`` (:func:`agents.randomization.draw_overrides` from
    ``np.random.default_rng([1, draw_seed])``, group after group) and kept for the whole run.

    It stands in for :class:`agents.randomization.DomainRandomizedEnv` (a new draw every
    episode, one single env per sub-env) at the batched backend's throughput: one draw per
    group, so ``groups`` draws in all, each seen by ``num_envs / groups`` rows for the whole
    run. After
    ``seed(s)`` sub-env ``i`` is seeded ``s + i``, as in a :class:`BatchedVecEnv` of
    ``num_envs`` rows.

    ``scenario`` (``get_attr("scenario")``) is the nominal scenario: what the estimators and
    motion filters built on it believe (:class:`agents.features.VecMotionFeatures` builds its
    references on :attr:`sims` with it), as a controller deployed on a real robot knows its
    nominal loop delay and bandwidth, not the drawn ones. ``draws``: the groups' overrides
    given instead of drawn (one mapping of dotted keys per group).
    """

    def __init__(
        self,
        scenario: str,
        num_envs: int,
        action_mode: str,
        ranges: dict,
        groups: int,
        draw_seed: int,
        info_keys=(),
        draws: Sequence[Mapping[str, float]] | None = None,
    ):
        from agents.randomization import check_ranges, draw_overrides

        if isinstance(groups, bool) or not isinstance(groups, int) or groups < 1:
            raise ValueError(f"domain_randomization_groups={groups!r}: must be an int >= 1")
        if num_envs % groups:
            raise ValueError(f"domain_randomization_groups={groups}: must divide n_envs={num_envs}")
        check_ranges(ranges, scenario)
        nominal = load_scenario(scenario)
        # a stream of its own: [1, seed] is no integer seed, so no row's rng (seeding.np_random
        # of an integer) repeats the draws' numbers
        rng = np.random.default_rng([1, draw_seed])
        if draws is None:
            self.draws = [draw_overrides(ranges, nominal, rng) for _ in range(groups)]
        elif len(draws) != groups:
            raise ValueError(f"draws: {len(draws)} given, must be one per group ({groups})")
        else:  # given (a grid of loops, one group's draw again): overrides as load_scenario's
            self.draws = [dict(d) for d in draws]
        size = num_envs // groups
        self.groups = [
            BatchedVecEnv(scenario, size, action_mode, overrides=d, info_keys=info_keys)
            for d in self.draws
        ]
        first = self.groups[0]
        # the evaluation env's space is the nominal scenario's: every draw must keep it
        space = BatchedVecEnv(scenario, 1, action_mode).observation_space
        for g, venv in enumerate(self.groups):
            if venv.observation_space != space:
                raise ValueError(
                    f"domain_randomization={ranges!r}: draw {g} ({self.draws[g]}) changes "
                    "the observation space; randomise fields that leave it alone"
                )
        self.scenario = nominal
        self.render_mode = None
        self._size = size
        super().__init__(num_envs, space, first.action_space)

    @property
    def obs_layout(self) -> dict[str, slice]:
        """Where each component sits in the observation (``SoftContactEnv.obs_layout``)."""
        return self.groups[0].obs_layout

    @property
    def sims(self) -> list[ReducedBackend]:
        """The groups' backends, in row order."""
        return [venv.sim for venv in self.groups]

    def _parts(self):
        for g, venv in enumerate(self.groups):
            yield slice(g * self._size, (g + 1) * self._size), venv

    def reset(self) -> np.ndarray:
        seeds = self._seeds
        parts = []
        for rows, venv in self._parts():
            venv._seeds = list(seeds[rows])
            parts.append(venv.reset())
        self._reset_seeds()
        return np.concatenate(parts)

    def step_async(self, actions: np.ndarray) -> None:
        a = np.asarray(actions)
        expected = (self.num_envs, self.groups[0].sim.mapper.dim)
        if a.shape != expected:
            raise ValueError(f"actions.shape={a.shape}: must be (num_envs, dim) = {expected}")
        for rows, venv in self._parts():
            venv.step_async(a[rows])

    def step_wait(self):
        obs, rewards, dones, infos = [], [], [], []
        for _, venv in self._parts():
            o, r, d, i = venv.step_wait()
            obs.append(o)
            rewards.append(r)
            dones.append(d)
            infos.extend(i)
        return np.concatenate(obs), np.concatenate(rewards), np.concatenate(dones), infos

    def close(self) -> None:
        for venv in self.groups:
            venv.close()

    def get_attr(self, attr_name: str, indices=None) -> list:
        return [getattr(self, attr_name) for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value, indices=None) -> None:
        # on every group too (info_keys, ...: what a BatchedVecEnv reads of itself)
        setattr(self, attr_name, value)
        for venv in self.groups:
            venv.set_attr(attr_name, value)

    def env_method(self, method_name: str, *args, indices=None, **kwargs) -> list:
        method = getattr(self, method_name)
        return [method(*args, **kwargs) for _ in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]
