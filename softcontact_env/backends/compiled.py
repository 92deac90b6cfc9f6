"""``step_path="compiled"``: a whole decision step in the numba kernels.

:class:`CompiledStep` is the part of :class:`~softcontact_env.backends.base.Backend` that
hands a step to :mod:`softcontact_env.kernels`: it prepares the step's plan as the
plain-float step (N = 1, :meth:`~softcontact_env.backends.float_step.FloatStep._plan_one`)
or the batched loop (N > 1) does, builds the kernels' two argument bundles
(:meth:`CompiledStep._bundles`: the run's :class:`~softcontact_env.kernels.StepConsts` and
the rows' :class:`~softcontact_env.kernels.StepRows`), runs the kernel
(:meth:`CompiledStep._run_kernel`: the reduced robot's
:func:`~softcontact_env.kernels.reduced_step_rows`, or the PyBullet arm's own ticks and then
:func:`~softcontact_env.kernels.finish_step`) and takes the state and the results back. Each
row gets the numbers of its single environment, which are the batched loop's, bit for bit
(``tests/backends/test_fast_paths.py``, ``tests/env/test_envs_reduced.py``).
"""

from __future__ import annotations

import numpy as np

from softcontact_env.backends.float_step import _SINGLE_VALUES, REWARD_TERMS
from softcontact_env.backends.state import BackendState
from softcontact_env.physics.contact import StepPlan

__all__ = ["CompiledStep"]


class CompiledStep(BackendState):
    """The compiled step of :class:`~softcontact_env.backends.base.Backend` (a mixin: it uses
    the backend's physics, controller, task and episode state)."""

    #: the reduced robot's discretisation ``(Phi, Gamma)`` for the kernels (a robot whose
    #: ticks run outside them leaves the zeros)
    _phi = np.zeros((2, 2))
    _gamma = np.zeros(2)

    def _step_compiled(self, action: np.ndarray, active: np.ndarray | None):
        """:meth:`step` in one kernel call (:meth:`_run_kernel`): the operations of the
        plain-float step (N = 1) and of the batched loop in their order, so the same results
        bit for bit, without the step's Python and numpy calls. At N > 1 the rows run one
        after the other (:func:`softcontact_env.kernels.reduced_step_rows`); below
        ``ROWS_MAX`` environments that is faster than the batched loop, whose cost is per
        numpy call (about 20 a tick) where this one's is per row and tick."""
        n, T = self.n_envs, self.ticks
        phys, ctl = self.physics, self.controller
        if n == 1:
            a, av = self.mapper.check_one(action)
            ctl.set_gains(*self.mapper.to_params_one(av))
            plan, lateral = self._plan_one(float(self.time_s[0]))
            lateral_end = np.array([lateral[-1]])
        else:
            a = self.mapper.check(action, n)
            ctl.set_gains(*self.mapper.to_params(a))
            times = self.time_s[:, None] + self._tick_offsets[None, :]
            s = self.lateral_distance(times)
            x = self._path_start[0] + self._path_dir[0] * s
            y = self._path_start[1] + self._path_dir[1] * s
            plan = phys.prepare(self.time_s, x, y, active, sensor_offset=False)
            lateral, lateral_end = None, np.ascontiguousarray(s[:, -1])
        noise = np.ascontiguousarray(phys.noise.take(T, active))
        consts, rows = self._bundles(plan, noise, a, lateral_end)
        lp, bp = phys.control_filter, phys.probe_filter
        self._delay_pos, lp._pos, bp._start = self._run_kernel(plan, lateral, consts, rows)
        # the state back, the results as views of the outputs
        if n == 1:  # in floats, as the plain-float step keeps it
            (t, steps, had, last, slide, first, integral), (e_prev, ref) = (
                rows.ep[0].tolist(),
                rows.adm[0].tolist(),
            )
            self.time_s[0], self.step_count[0], self.had_contact[0] = t, int(steps), bool(had)
            self.last_contact_s[0], self.slide_start_s[0] = last, slide
            self.first_contact_s[0], self.error_integral[0] = first, integral
            ctl.error_prev[0], ctl.reference_m[0] = e_prev, ref
        else:  # each a row of one fresh copy
            (
                self.time_s,
                steps,
                had_contact,
                self.last_contact_s,
                self.slide_start_s,
                self.first_contact_s,
                self.error_integral,
            ) = rows.ep.T.copy()
            self.step_count = steps.astype(np.int64)
            self.had_contact = had_contact != 0.0
            ctl.error_prev, ctl.reference_m = rows.adm.T.copy()
        self.last_action = a
        plan.sensor_offset_n = None  # drawn inside the kernel, not kept
        values, flags = list(rows.values.T), list(rows.flags.T)
        f_true, _, k_tool, k_probe, _, z, _, f_raw, _ = rows.rows.transpose(1, 0, 2)
        info = dict(zip(_SINGLE_VALUES, values[:11], strict=True))
        info.update(
            in_contact=flags[2],
            unsafe=flags[0],
            unsafe_overforce=flags[3],
            unsafe_contact_loss=flags[4],
            unsafe_nonfinite=flags[5],
            force_true_ticks=f_true,
            force_ticks=f_raw,
            stiffness_probe_true_ticks=k_probe,
            stiffness_tool_true_ticks=k_tool,
            surface_position_ticks=plan.surface_m,
            surface_velocity_ticks=plan.surface_rate_m_s,
            probe_shaft_ticks=plan.probe_measured_m,
            tool_position_ticks=z,
        )
        for name, value in zip(REWARD_TERMS, values[12:], strict=True):
            info[f"reward_{name}"] = value
        return rows.obs, values[11], flags[0], flags[1], info

    def _step_consts(self):
        """The run's :class:`~softcontact_env.kernels.StepConsts` (made on first use, again
        when a reset brings a tissue of another layer count)."""
        tissue = self.physics.tissue
        consts = self.__dict__.get("_consts")
        if consts is not None and consts.n_layers == tissue._n_layers:
            return consts
        from softcontact_env.kernels import LAW_CODES, StepConsts
        from softcontact_env.task import REWARD_SETTLE_S

        s, t, phys = self.scenario, self.scenario.task, self.physics
        sc = s.sensor
        self._consts = StepConsts(
            phi=self._phi,
            gamma=self._gamma,
            law=LAW_CODES[tissue.contact_law],
            plane=tissue._plane,
            tau=tissue.damping_time_constant_s,
            alpha=tissue.hunt_crossley_alpha_s_per_m,
            tool_radius=phys.tool_radius_m,
            probe_radius=phys.probe_radius_m,
            n_layers=tissue._n_layers,
            c1=float(tissue._fit[0]),
            c2=float(tissue._fit[1]),
            sensor=np.array(
                [sc.bias_n, sc.noise_std_n, sc.resolution_n or 0.0, sc.saturation_n or 0.0],
                dtype=float,
            ),
            lp_h=phys.control_filter._h,
            bp_H=phys.probe_filter._H,
            max_step=self.controller.max_step,
            task=np.array(
                [
                    t.force_desired_n,
                    t.dt_s,
                    t.contact_loss_timeout_s,
                    t.step_dt_s,
                    t.slide_delay_s,
                    t.force_max_n,
                    t.max_episode_steps,
                    t.overshoot_tolerance_n,
                    t.weight_overshoot,
                    t.weight_action_rate,
                    t.weight_unsafe,
                    REWARD_SETTLE_S,
                ],
                dtype=float,
            ),
            tick_offsets=self._tick_offsets,
            obs_low=self.task._obs_low64,
            obs_high=self.task._obs_high64,
        )
        return self._consts

    def _bundles(self, plan: StepPlan, noise: np.ndarray, action: np.ndarray, lateral_end):
        """The kernels' arguments of this step, built in this one place: the run's
        :class:`~softcontact_env.kernels.StepConsts` and the rows'
        :class:`~softcontact_env.kernels.StepRows` (the plan ``plan``, the sensor's unit
        noise ``noise`` (N, T), the clipped ``action`` (N, M), the distance along the path
        at the step's end ``lateral_end`` (N,), m, and the backend's state; fresh output
        buffers, which the step's ``info`` keeps)."""
        from softcontact_env.kernels import StepRows

        n, T = self.n_envs, self.ticks
        ctl, phys, tissue = self.controller, self.physics, self.physics.tissue
        robot_z, robot_v = self._kernel_robot()
        # the episode state as the kernel's rows: [time, steps, had_contact, last_contact,
        # slide_start, first_contact, error_integral]; the admittance law's state and gains
        if n == 1:  # from floats: a few numpy calls fewer, in the step of one environment
            ep = np.array(
                [
                    [
                        float(self.time_s[0]),
                        float(self.step_count[0]),
                        float(self.had_contact[0]),
                        float(self.last_contact_s[0]),
                        float(self.slide_start_s[0]),
                        float(self.first_contact_s[0]),
                        float(self.error_integral[0]),
                    ]
                ]
            )
            adm = np.array([[float(ctl.error_prev[0]), float(ctl.reference_m[0])]])
            gains = np.array([[ctl._ckp, ctl._ckidt, ctl._ffdt]], dtype=float)
        else:
            ep = np.empty((n, 7))
            ep[:, 0] = self.time_s
            ep[:, 1] = self.step_count
            ep[:, 2] = self.had_contact
            ep[:, 3] = self.last_contact_s
            ep[:, 4] = self.slide_start_s
            ep[:, 5] = self.first_contact_s
            ep[:, 6] = self.error_integral
            adm = np.empty((n, 2))
            adm[:, 0], adm[:, 1] = ctl.error_prev, ctl.reference_m
            gains = np.empty((n, 3))
            gains[:, 0], gains[:, 1], gains[:, 2] = ctl._ckp, ctl._ckidt, ctl._ffdt
        # the plan's (tick-major) arrays as C-contiguous rows: each row's slice then has the
        # single env's types. (Positional, in the fields' order: a NamedTuple made from
        # keywords costs a few microseconds more, a few percent of the step at N = 1.)
        c = np.ascontiguousarray
        rows = StepRows(
            robot_z,  # z
            robot_v,  # v
            c(plan.surface_m),  # surface
            c(plan.surface_rate_m_s),  # surface_rate
            c(plan.indentor_offset_m[1]),  # probe
            c(plan.indentor_rate_m_s[1]),  # probe_rate
            c(plan.probe_inertia_n),  # inertia
            c(plan.field.modulus_pa),  # modulus
            c(plan.field.depth_gain_pa),  # gains
            c(plan.probe_measured_m),  # probe_measured
            noise,  # noise
            tissue._depths,  # depths
            tissue._scale,  # scales
            tissue._cut,  # cuts
            self._delay,  # line
            phys.control_filter._buf[0],  # lp_ring
            phys.probe_filter._x,  # bp_x
            adm,  # adm
            gains,  # adm_gains
            ep,  # ep
            action,  # action
            np.array(self.last_action, dtype=float),  # last_action
            lateral_end,  # lateral_end
            np.empty((n, 9, T)),  # rows
            np.empty((n, 2, T)),  # band
            np.empty((n, 16)),  # values
            np.empty((n, 6), dtype=bool),  # flags
            np.empty((n, self.task.core_dim), dtype=np.float32),  # obs
        )
        return self._step_consts(), rows

    def _kernel_robot(self) -> tuple[np.ndarray, np.ndarray]:
        """The kernels' robot state ``(z, z')`` (N,), m and m/s, in and out: the reduced
        robot's; a robot whose ticks run outside the kernels gives zeros."""
        return np.zeros(self.n_envs), np.zeros(self.n_envs)

    def _run_kernel(self, plan: StepPlan, lateral: list[float] | None, consts, rows) -> tuple:
        """The compiled step's kernel call on the bundles ``consts``, ``rows``; returns the
        new positions of the latency line, the low-pass ring and the band-pass history.
        This default (N = 1) runs the ticks with :meth:`_float_ticks` (the robot's own
        calls, along the distances ``lateral``, m), then
        :func:`softcontact_env.kernels.finish_step`."""
        from softcontact_env.kernels import finish_step

        pos, L, T = self._delay_pos, self.latency, self.ticks
        held = self._delay[0].tolist()
        refs = [held[(pos + j) % L] for j in range(T)]
        rows.rows[0, :7] = np.array(self._float_ticks(plan, refs, lateral)).T
        # the ticks measured the probe (the slide encoder's reading, into the plan)
        rows = rows._replace(probe_measured=np.ascontiguousarray(plan.probe_measured_m))
        lp, bp = self.physics.control_filter, self.physics.probe_filter
        # (plain tuples: numba types them faster than the NamedTuples)
        return finish_step(tuple(consts), tuple(rows), 0, pos, lp._pos, bp._start)
