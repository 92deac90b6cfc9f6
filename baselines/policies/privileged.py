"""PRIVILEGED policies, which read what a real controller cannot: :class:`Oracle` (the true
probe stiffness from ``info``) and :class:`Clairvoyant` (the task's limit: the exact future
target trajectory, made feasible by :func:`centred_rate_limit`). Listed on the leaderboard,
never ranked."""

from __future__ import annotations

import numpy as np

from baselines.policies.base import Policy, robot_lag_s
from softcontact_env.groundtruth import target_trajectory

__all__ = ["Oracle", "Clairvoyant", "centred_rate_limit"]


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


def centred_rate_limit(z_m: np.ndarray, max_step_m: float) -> np.ndarray:
    """The sequence ``z_m`` made to move by at most about ``max_step_m`` per sample, centred
    on its jumps: the mean of a forward and a backward rate limiter at twice the step. A
    jump ``h`` becomes the ramp at ``max_step_m`` per sample from ``h / (2 v)`` before to
    ``h / (2 v)`` after it (the least-squares optimum under the rate limit; at the jump's own
    sample both limiters move, so that one step is twice as large); anything slower passes
    unchanged."""
    step = 2.0 * max_step_m
    fwd = np.empty_like(z_m)
    bwd = np.empty_like(z_m)
    fwd[0] = z_m[0]
    for k in range(1, z_m.size):
        fwd[k] = fwd[k - 1] + min(max(z_m[k] - fwd[k - 1], -step), step)
    bwd[-1] = z_m[-1]
    for k in range(z_m.size - 2, -1, -1):
        bwd[k] = bwd[k + 1] + min(max(z_m[k] - bwd[k + 1], -step), step)
    return 0.5 * (fwd + bwd)


class Clairvoyant(Policy):
    """PRIVILEGED: the limit of the task -- what a controller with full knowledge of the
    tissue field, the surface motion and the path achieves.

    From the first contact on, it knows the exact future tool-face trajectory that gives
    ``F_d`` (:func:`softcontact_env.groundtruth.target_trajectory`:
    ``z*(t) = z_s(t) - d*(s(t))``), made feasible under the robot's rate limit by centring
    each jump (:func:`centred_rate_limit`: edges are anticipated), and drives the reference
    onto it through the feed-forward action, across the command latency and the robot's lag
    (its ``K_hat`` is the true probe stiffness, like ``oracle``'s)::

        r(t_end) = z*(t_end + T_lat + tau),   v_ff = (r(t_end) - r(t_now)) / h

    (``h`` the step, ``T_lat`` the command latency, ``tau`` the robot's lag: ``2 zeta / omega``
    for the reduced backend's 2nd-order lag, 0 for the PyBullet arm, ``r`` the admittance
    reference read from the simulator). The PI loop is turned down to its floor (multipliers
    at their minimum): it only sees the 0.1 s-delayed force and would add its noise; what it still
    adds is read back from the reference at the next step. What the model leaves (on the
    arm: its compliance; Hunt-Crossley damping) is removed by a slow integral of the true
    force error of each step through the true wrist stiffness (``bias_gain`` per step; the
    correction arrives after the latency, so keep it well below 0.5). Before contact it approaches like
    ``fixed``. Listed on the leaderboard, never ranked: it defines each cell's 100 of the
    normalised score.
    """

    name = "clairvoyant"
    privileged = True
    reads_sim = True
    action_mode = "gains_ff"

    def __init__(self, env, lag_s: float | None = None, bias_gain: float = 0.1):
        super().__init__(env)
        if not (np.isfinite(bias_gain) and 0.0 <= bias_gain < 0.5):
            raise ValueError(f"bias_gain={bias_gain!r}: must lie in [0, 0.5)")
        self.bias_gain = float(bias_gain)
        #: the bias integral starts this long after the first contact (the impact is over), s
        self.settle_s = 0.5
        if self.mapper.dim != 4:
            raise ValueError(
                "clairvoyant needs the feed-forward action: make the env with "
                "action_mode='gains_ff'"
            )
        self.sim = self.env.sim
        robot = self.scenario.robot
        # tau: 0 on the arm (measured: tau = 0 gives 0.037 / 0.043 N on pulsating_membrane /
        # cardiac, tau = 6 ms 0.082 / 0.081 N); 2 zeta / omega for the reduced backend
        self.lag_s = robot_lag_s(env, lag_s)
        self.latency_s = self.sim.latency * self.dt
        self.max_step_m = robot.max_speed_m_s * self.dt
        self._gain_floor = float(self.scenario.task.gain_multiplier_range[0])
        self.reset()

    def reset(self, info=None):
        super().reset(info)
        self._plan_t = None
        self._plan_z = None
        self.offset_m = 0.0
        self._contact_s = 0.0

    def _make_plan(self) -> None:
        t = self.scenario.task
        t0 = float(self.sim.time_s[0])
        horizon = t.episode_s + self.latency_s + self.lag_s + 2 * self.step_dt - t0
        times = t0 + self.dt * np.arange(int(np.ceil(max(horizon, 0.0) / self.dt)) + 2)
        target = target_trajectory(self.sim, 0, times)["target_m"]
        self._plan_t = times
        self._plan_z = centred_rate_limit(target, self.max_step_m)

    def act(self, obs, info=None):
        if not bool(self.sim.had_contact[0]):
            return self._action(self.k_safe)
        if self._plan_t is None:
            self._make_plan()
        t_now = float(self.sim.time_s[0])
        # r(t_end) = z*(t_end + T_lat + tau)
        arrive = t_now + self.step_dt + self.latency_s + self.lag_s
        self._contact_s += self.step_dt
        if self._contact_s > self.settle_s and info and "force_true_ticks" in info:
            # what the model leaves (the arm's own compliance, damping forces): integrate
            # the true force error of the last step through the true wrist stiffness
            k_w = float(info["stiffness_tool_true"] + info["stiffness_probe_true"])
            err = float(np.mean(info["force_true_ticks"])) - self.scenario.task.force_desired_n
            if k_w > 0 and np.isfinite(err):
                self.offset_m += self.bias_gain * err / k_w
        r_target = float(np.interp(arrive, self._plan_t, self._plan_z)) + self.offset_m
        r_now = float(self.sim.controller.reference_m[0])
        vff = (r_target - r_now) / self.step_dt
        limit = self.mapper.ff_limit
        vff = min(max(vff, -limit), limit)
        k_true = float(info.get("stiffness_probe_true", 0.0)) if info else 0.0
        k = k_true if k_true > 0 else self.k_safe
        return self.mapper.from_params(
            float(np.clip(k, *self.k_range)), self._gain_floor, self._gain_floor, vff
        )
