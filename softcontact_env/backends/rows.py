"""Views of one row of a batched backend as a single env's pieces: :class:`RowEnv` (what a
policy reads of its env when it is built and reset), :class:`RowInfo` (the row of a batched
step ``info``) and :class:`RowSim` (the backend's constants). The leaderboard's batched cells
and the agents' motion features (:class:`agents.features.VecMotionFeatures`) build the
reference policies on them, one per row of one backend."""

from __future__ import annotations

from collections.abc import Mapping

import gymnasium as gym

__all__ = ["RowEnv", "RowInfo", "RowSim"]


class RowInfo(Mapping):
    """Row ``i`` of a batched step ``info`` as a single env's ``info`` (read on access:
    Python scalars for the (N,) entries, the row's (T,) trace for the ``*_ticks`` ones, as
    :func:`softcontact_env.envs._first` makes them)."""

    __slots__ = ("_info", "_i")

    def __init__(self, info: dict, i: int):
        self._info, self._i = info, i

    def __getitem__(self, key):
        v = self._info[key]
        return v[self._i].item() if v.ndim == 1 else v[self._i]

    def __iter__(self):
        return iter(self._info)

    def __len__(self) -> int:
        return len(self._info)


class RowSim:
    """What a :class:`RowEnv` shows of its backend: the constants that describe it (its
    name and the wrist sensor's delay), none of its state."""

    def __init__(self, sim):
        self.name = sim.name
        self.sensor_delay_ticks = sim.sensor_delay_ticks


class RowEnv(gym.Env):
    """Row ``i`` of a batched reduced backend as the policies see an env when they are built
    and reset: its scenario, action mapping, observation layout and spaces, and the row's
    tissue and motion (a ``gymnasium.Env`` for the SB3 views a trained agent builds on its
    spaces). It is never stepped itself: the leaderboard's batched cells
    (``leaderboard.cells``) and :class:`agents.vec_env.BatchedVecEnv` step the rows. Its
    ``sim`` is a :class:`RowSim`, no state: a policy that reads the simulation's state
    (``reads_sim``: ``clairvoyant``) needs an env of its own. ``scenario``: the scenario the
    policy is told (default the backend's; under domain randomisation the nominal one, see
    :class:`agents.vec_env.RandomizedBatchedVecEnv`).
    """

    backend_name = "reduced"

    def __init__(self, sim, i: int, scenario=None):
        self._sim, self._i = sim, i
        self.sim = RowSim(sim)
        self.scenario = sim.scenario if scenario is None else scenario
        self.mapper = sim.mapper
        self.obs_layout = sim.task.layout
        self.observation_space = sim.task.observation_space
        self.action_space = sim.mapper.space

    @property
    def tissue_config(self):
        return self._sim.tissue_configs[self._i]

    @property
    def motion_config(self):
        return self._sim.motion_configs[self._i]
