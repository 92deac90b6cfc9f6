"""What every reference policy shares: the :class:`Policy` base (the env's action mapping,
observation layout and critically damped gains, read once), the fixed controller's safe
stiffness (:func:`_stiffest_probe`, cached), a float clip bit for bit numpy's, and the
robot's lag behind its reference (:func:`robot_lag_s`)."""

from __future__ import annotations

import functools

import numpy as np

from baselines.stability import LoopModel, critically_damped_gains
from softcontact_env.groundtruth import operating_stiffness

__all__ = ["Policy", "robot_lag_s"]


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
