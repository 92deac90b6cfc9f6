"""``step_path="float"``: one environment's step in plain floats.

:class:`FloatStep` is the part of :class:`~softcontact_env.backends.base.Backend` that steps
N = 1 without numpy's per-call cost on 1-element arrays: the robot and the contact tick by
tick in floats (the subclass's ``_float_ticks``), the sensor model, the control low-pass and
the admittance law once on the step's block, the bookkeeping and the reward in floats, in
the batched loop's rounding order, so the same numbers bit for bit. Its plans of the coming
steps (:meth:`FloatStep._plan_one`) serve the compiled step at N = 1 too.
"""

from __future__ import annotations

import math

import numpy as np

from softcontact_env.backends.state import BackendState
from softcontact_env.physics.contact import StepPlan
from softcontact_env.physics.tissue import _numpy_sum
from softcontact_env.task import REWARD_SETTLE_S, StepTrace

__all__ = ["FloatStep", "REWARD_TERMS"]

#: the reward's terms, in the order the fast paths store them after the reward
REWARD_TERMS = ("tracking", "overshoot", "action_rate", "unsafe")
#: the fast paths' scalar values of a step, in their order in the step's value vector (the
#: compiled kernels' ``values`` too)
_SINGLE_VALUES = (
    "force",
    "force_filtered",
    "force_true",
    "force_desired",
    "stiffness_tool_true",
    "stiffness_probe_true",
    "surface_position",
    "indentation",
    "tool_position",
    "lateral_position",
    "time",
)


def _single_info(one: list, flags: np.ndarray, reward_names, **ticks) -> dict:
    """The ``info`` of a plain-float step: ``one`` the step's values as (1,) views
    (:data:`_SINGLE_VALUES`, the reward at 11, its terms from 12), ``flags`` (unsafe,
    truncated, in contact, over-force, contact loss, non-finite), ``ticks`` the per-tick
    traces."""
    info = {name: one[i] for i, name in enumerate(_SINGLE_VALUES)}
    info.update(
        in_contact=flags[2:3],
        unsafe=flags[0:1],
        unsafe_overforce=flags[3:4],
        unsafe_contact_loss=flags[4:5],
        unsafe_nonfinite=flags[5:6],
        **ticks,
    )
    for i, name in enumerate(reward_names):
        info[f"reward_{name}"] = one[12 + i]
    return info


class FloatStep(BackendState):
    """The plain-float step of :class:`~softcontact_env.backends.base.Backend` (a mixin: it
    uses the backend's physics, controller, task and episode state)."""

    def _step_one(self, action: np.ndarray, active: np.ndarray | None):
        """:meth:`step` for one environment, its equations in plain floats in the batched
        path's rounding order (numpy's sums of fewer than 129 terms reproduced by
        :func:`_numpy_sum`), so the results are equal bit for bit, without the ~200 numpy
        calls on 1-element arrays a step costs there. When the command latency covers the
        step, every reference the robot follows in it was computed before it: only the robot
        and the contact run tick by tick (:meth:`_float_ticks`); the sensor model and the
        control low-pass run once on the step's block (``sense_block``), and the admittance
        law after them (``AdmittanceController.run_one``). Transcendental functions stay
        numpy's (surface motion, probe, tissue field, the action's exponentials)."""
        t = self.scenario.task
        T, L, dt = self.ticks, self.latency, self.dt
        a, av = self.mapper.check_one(action)
        self.controller.set_gains(*self.mapper.to_params_one(av))
        t0 = float(self.time_s[0])
        plan, lateral = self._plan_one(t0)
        self.physics.draw_sensor_offset(plan, active)
        times = [t0 + o for o in self._tick_offsets_list]
        # the references of this step's ticks left the admittance law `latency` ticks ago
        pos = self._delay_pos
        slots = self._slots.get(pos)
        if slots is None:
            slots = self._slots[pos] = np.arange(pos, pos + T) % L
        line = self._delay[0]
        held = line.tolist()
        rows = self._float_ticks(plan, [held[i] for i in slots.tolist()], lateral)
        f_true, wrist, k_tool, k_probe, depth, z, vel = columns = list(zip(*rows, strict=True))
        cols = np.array(columns)
        raw, lp = self.physics.sense_block(plan, cols[1:2])
        line[slots] = self.controller.run_one(lp[0].tolist())
        self._delay_pos = (pos + T) % L
        pdisp, pforce = self.physics.probe_channel(plan, raw)
        lp_l, raw_last = lp[0].tolist(), float(raw[0, -1])
        # -- _finish_step in floats ---------------------------------------------------------
        fd = t.force_desired_n
        t_end = times[-1]
        self.time_s[0] = t_end
        self.step_count[0] += 1
        # error integral of the measured (low-passed) force, N s
        self.error_integral[0] = (
            float(self.error_integral[0]) + _numpy_sum([fd - f for f in lp_l]) * dt
        )
        prev_had = bool(self.had_contact[0])
        had = prev_had
        last = float(self.last_contact_s[0]) if prev_had else -math.inf
        lost, first_time, timeout = False, None, t.contact_loss_timeout_s
        for tk, f in zip(times, f_true, strict=True):
            if f > 0.0:
                last, had = max(last, tk), True
                if first_time is None:
                    first_time = tk
            if had and tk - last > timeout:
                lost = True
        if not prev_had and first_time is not None:
            self.first_contact_s[0] = first_time
            # the slide starts on the first decision boundary after contact + slide_delay
            step_dt = t.step_dt_s
            start = float(math.ceil((first_time + t.slide_delay_s) / step_dt - 1e-9)) * step_dt
            self.slide_start_s[0] = max(start, t_end)
        self.had_contact[0] = had
        self.last_contact_s[0] = last if math.isfinite(last) else 0.0
        finite = all(map(math.isfinite, f_true)) and all(map(math.isfinite, z))
        over = any(f > t.force_max_n for f in f_true)
        unsafe = over or lost or not finite
        truncated = not unsafe and int(self.step_count[0]) >= t.max_episode_steps
        # reward_terms in floats (a non-finite force counts as 10 F_max): -mean s min(d^2, 1)
        # with d = (F_d - F) / F_d, -w_o mean max(0, F - F_d - tol) / F_d,
        # -w_a mean (a - a_prev)^2, -(w_u + steps left) if unsafe
        fr = [f if math.isfinite(f) else t.force_max_n * 10 for f in f_true]
        tol = t.overshoot_tolerance_n
        prev = self.last_action[0].tolist()
        t_c = float(self.first_contact_s[0])
        t_s = t_c + (REWARD_SETTLE_S - 0.5 * dt)
        ds = [(fd - f) / fd for f in fr]
        err2 = [
            min(d * d, 1.0) if (tk < t_c or tk >= t_s) else 0.0
            for d, tk in zip(ds, times, strict=True)
        ]
        left = float(t.max_episode_steps - int(self.step_count[0]))
        terms = {
            "tracking": -(_numpy_sum(err2) / T),
            "overshoot": -t.weight_overshoot
            * (_numpy_sum([max(f - fd - tol, 0.0) for f in fr]) / T)
            / fd,
            "action_rate": -t.weight_action_rate
            * (_numpy_sum([(q - r) * (q - r) for q, r in zip(av, prev, strict=True)]) / len(av)),
            "unsafe": -(t.weight_unsafe + left) * float(unsafe),
        }
        reward = 0
        for value in terms.values():
            reward = reward + value
        tr = StepTrace(
            force_true=cols[0:1],
            force_raw=raw,
            force_filtered=lp,
            stiffness_tool=cols[2:3],
            stiffness_probe=cols[3:4],
            surface_position=plan.surface_m,
            indentation=cols[4:5],
            tool_position=cols[5:6],
            tool_velocity=cols[6:7],
            probe_displacement=pdisp,
            probe_force=pforce,
            lateral_position=np.array([lateral]),
        )
        obs = self.task.observe(tr, self.error_integral, a)
        self.last_action = a
        values = np.array(
            [
                raw_last,
                lp_l[-1],
                f_true[-1],
                fd,
                k_tool[-1],
                k_probe[-1],
                float(plan.surface_m[0, -1]),
                depth[-1],
                z[-1],
                lateral[-1],
                t_end,
                reward,
                *terms.values(),
            ]
        )
        flags = np.array([unsafe, truncated, f_true[-1] > 0, over, lost, not finite])
        one = [values[i : i + 1] for i in range(values.size)]
        info = _single_info(
            one,
            flags,
            terms,
            force_true_ticks=tr.force_true,
            force_ticks=raw,
            stiffness_probe_true_ticks=tr.stiffness_probe,
            stiffness_tool_true_ticks=tr.stiffness_tool,
            surface_position_ticks=plan.surface_m,
            surface_velocity_ticks=plan.surface_rate_m_s,
            tool_position_ticks=tr.tool_position,
            probe_shaft_ticks=plan.probe_measured_m,
        )
        return obs, one[11], flags[0:1], flags[1:2], info

    def _plan_one(self, t0: float) -> tuple[StepPlan, list[float]]:
        """The plan of the step starting at ``t0`` (s) and its distances along the path (m),
        from plans of the coming :attr:`PLAN_AHEAD` steps made at once (the steps' start
        times follow as ``times[-1]`` does, the path from the slide's start; both checked,
        and a reset drops the plans)."""
        ss = float(self.slide_start_s[0])
        ahead = self._ahead
        if not ahead or ahead[0] != (t0, ss):
            starts = [t0]
            for _ in range(self.PLAN_AHEAD - 1):
                starts.append(starts[-1] + self._tick_offsets_list[-1])
            starts = np.array(starts)
            times = starts[:, None] + self._tick_offsets[None, :]
            s = self.lateral_distance(times)
            x = self._path_start[0] + self._path_dir[0] * s
            y = self._path_start[1] + self._path_dir[1] * s
            plans = self.physics.prepare_ahead(starts, x, y)
            ahead = self._ahead = [None, list(zip(plans, s.tolist(), strict=True))[::-1]]
        plan, lateral = ahead[1].pop()
        # the key of the next step's plan: its start and the slide start it was made with
        ahead[0] = (float(plan.time_s[0, -1]), ss) if ahead[1] else None
        return plan, lateral
