"""The reduced 1-DOF robot backend: N environments at once, numpy or numba.

:class:`ReducedBackend` is :class:`~softcontact_env.backends.base.Backend` with a tool face
that follows its reference through a 2nd-order lag (exact zero-order-hold discretisation);
its ``step_path`` ``"compiled"`` runs whole steps in the numba kernels of
:mod:`softcontact_env.kernels` (N = 1 and the compiled rows of N <= ``ROWS_MAX``).
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import expm

from softcontact_env.backends.base import (
    _SINGLE_VALUES,
    REWARD_TERMS,
    Backend,
    choose_step_path,
)
from softcontact_env.config import ScenarioConfig
from softcontact_env.physics.contact import StepPlan

__all__ = ["Backend", "ReducedBackend", "robot_discretisation", "choose_step_path"]


def robot_discretisation(
    omega_rad_s: float, zeta: float, dt_s: float
) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order-hold discretisation of ``z'' = w^2 (z_ref - z) - 2 zeta w z'``.

    Returns ``(Phi, Gamma)`` with ``[z, z']_{k+1} = Phi [z, z']_k + Gamma z_ref_k``.
    """
    a = np.array([[0.0, 1.0], [-(omega_rad_s**2), -2.0 * zeta * omega_rad_s]])
    b = np.array([[0.0], [omega_rad_s**2]])
    # exact ZOH via the augmented matrix exponential: expm([[A, B], [0, 0]] dt)
    m = np.zeros((3, 3))
    m[:2, :2] = a
    m[:2, 2:] = b
    e = expm(m * dt_s)
    return e[:2, :2], e[:2, 2]


class ReducedBackend(Backend):
    """Reduced-order robot: the tool face follows its reference through a 2nd-order lag
    (``omega = 300 rad/s``, ``zeta = 0.9``; paper Fig. 3), N environments at once."""

    name = "reduced"
    #: the most environments the compiled rows step (:meth:`_step_compiled_rows`) runs;
    #: more run the batched loop, ``step_path`` ``"reference"`` (``python -m
    #: softcontact_env.perf reduced`` times both)
    ROWS_MAX = 256

    def __init__(
        self,
        scenario: ScenarioConfig,
        n_envs: int = 1,
        action_mode: str = "gains",
        step_path: str = "auto",
    ):
        super().__init__(scenario, n_envs, action_mode)
        r = scenario.robot
        phi, gamma = robot_discretisation(r.natural_frequency_rad_s, r.damping_ratio, self.dt)
        (self._p00, self._p01), (self._p10, self._p11) = phi
        self._g0, self._g1 = gamma
        self.z = np.zeros(self.n_envs)
        self.v = np.zeros(self.n_envs)
        self._phi, self._gamma = np.ascontiguousarray(phi), np.ascontiguousarray(gamma)
        self._select_step_path(step_path)

    def _run_kernel(self, plan: StepPlan, lateral: list[float], noise: np.ndarray, tail, outs):
        # the robot, the contact and the rest of the step in one compiled call
        from softcontact_env.kernels import reduced_step

        k, phys = self._kernel, self.physics
        return reduced_step(
            self.z,
            self.v,
            self._phi,
            self._gamma,
            plan.surface_m[0],
            plan.surface_rate_m_s[0],
            plan.indentor_offset_m[1, 0],
            plan.indentor_rate_m_s[1, 0],
            plan.probe_inertia_n[0],
            plan.field.modulus_pa[0],
            plan.field.depth_gain_pa[0],
            plan.probe_measured_m[0],
            noise,
            k["law"],
            k["plane"],
            k["tau"],
            k["alpha"],
            phys.tool_radius_m,
            phys.probe_radius_m,
            k["depths"],
            k["scales"],
            k["cuts"],
            k["n_layers"],
            k["c1"],
            k["c2"],
            *tail,
            *outs,
        )

    def _step_compiled_rows(self, action: np.ndarray, active: np.ndarray | None):
        """:meth:`step` of N > 1 environments as N compiled single-environment steps in one
        kernel call (:func:`softcontact_env.kernels.reduced_step_rows`): each row gets the
        numbers :meth:`_step_compiled` gives it alone, which are the batched loop's, bit for
        bit (``tests/env/test_envs_reduced.py::test_compiled_rows_equal_the_batched_loop``). Below
        :attr:`ROWS_MAX` environments it is faster than the batched loop, whose cost is per
        numpy call (about 20 a tick) where this one's is per row and tick."""
        from softcontact_env.kernels import reduced_step_rows

        n, T = self.n_envs, self.ticks
        a = self.mapper.check(action, n)
        k_hat, kp, ki, vff = self.mapper.to_params(a)
        ctl, phys, tissue = self.controller, self.physics, self.physics.tissue
        ctl.set_gains(k_hat, kp, ki, vff)
        times = self.time_s[:, None] + self._tick_offsets[None, :]
        s = self.lateral_distance(times)
        x = self._path_start[0] + self._path_dir[0] * s
        y = self._path_start[1] + self._path_dir[1] * s
        plan = phys.prepare(self.time_s, x, y, active, sensor_offset=False)
        noise = phys.noise.take(T, active)
        k = self._kernel
        # the episode state as the kernel's rows: [time, steps, had_contact, last_contact,
        # slide_start, first_contact, error_integral]
        ep = np.stack(
            (
                self.time_s,
                self.step_count.astype(float),
                self.had_contact.astype(float),
                self.last_contact_s,
                self.slide_start_s,
                self.first_contact_s,
                self.error_integral,
            ),
            axis=1,
        )
        adm = np.stack((ctl.error_prev, ctl.reference_m), axis=1)
        gains = np.empty((n, 3))
        gains[:, 0], gains[:, 1], gains[:, 2] = ctl._ckp, ctl._ckidt, ctl._ffdt
        rows = np.empty((n, 9, T))
        band = np.empty((n, 2, T))
        values = np.empty((n, 16))
        flags = np.empty((n, 6), dtype=bool)
        obs = np.empty((n, self.task.obs_dim), dtype=np.float32)
        last = np.array(self.last_action, dtype=float)
        lp, bp = phys.control_filter, phys.probe_filter
        # the plan's (tick-major) arrays as C-contiguous rows: each row's slice then has the
        # single env's types, and the kernel calls the single env's compiled reduced_step
        c = np.ascontiguousarray
        self._delay_pos, lp._pos, bp._start = reduced_step_rows(
            self.z,
            self.v,
            self._phi,
            self._gamma,
            c(plan.surface_m),
            c(plan.surface_rate_m_s),
            c(plan.indentor_offset_m[1]),
            c(plan.indentor_rate_m_s[1]),
            c(plan.probe_inertia_n),
            c(plan.field.modulus_pa),
            c(plan.field.depth_gain_pa),
            c(plan.probe_measured_m),
            noise,
            k["law"],
            k["plane"],
            k["tau"],
            k["alpha"],
            phys.tool_radius_m,
            phys.probe_radius_m,
            tissue._depths,
            tissue._scale,
            tissue._cut,
            k["n_layers"],
            k["c1"],
            k["c2"],
            k["sensor"],
            self._delay,
            self._delay_pos,
            lp._buf[0],
            lp._pos,
            lp._h,
            bp._x,
            bp._start,
            bp._H,
            adm,
            gains,
            ctl.max_step,
            ep,
            k["task"],
            np.ascontiguousarray(a, dtype=float),
            last,
            self._tick_offsets,
            np.ascontiguousarray(s[:, -1]),
            self.task._obs_low64,
            self.task._obs_high64,
            rows,
            band,
            values,
            flags,
            obs,
        )
        self.time_s = ep[:, 0].copy()
        self.step_count = ep[:, 1].astype(np.int64)
        self.had_contact = ep[:, 2] != 0.0
        self.last_contact_s = ep[:, 3].copy()
        self.slide_start_s = ep[:, 4].copy()
        self.first_contact_s = ep[:, 5].copy()
        self.error_integral = ep[:, 6].copy()
        ctl.error_prev, ctl.reference_m = adm[:, 0].copy(), adm[:, 1].copy()
        self.last_action = a
        info = {name: values[:, i] for i, name in enumerate(_SINGLE_VALUES)}
        info.update(
            in_contact=flags[:, 2],
            unsafe=flags[:, 0],
            unsafe_overforce=flags[:, 3],
            unsafe_contact_loss=flags[:, 4],
            unsafe_nonfinite=flags[:, 5],
            force_true_ticks=rows[:, 0],
            force_ticks=rows[:, 7],
            stiffness_probe_true_ticks=rows[:, 3],
            stiffness_tool_true_ticks=rows[:, 2],
            surface_position_ticks=plan.surface_m,
            surface_velocity_ticks=plan.surface_rate_m_s,
            probe_shaft_ticks=plan.probe_measured_m,
            tool_position_ticks=rows[:, 5],
        )
        for i, name in enumerate(REWARD_TERMS):
            info[f"reward_{name}"] = values[:, 12 + i]
        return obs, values[:, 11], flags[:, 0], flags[:, 1], info

    def _float_ticks(self, plan: StepPlan, refs_m: list[float], lateral_m: list[float]) -> list:
        # the batched loop's robot and contact in its rounding order (contact_at is given the
        # planned probe rate z_s' + p', as contact() without a measured probe)
        surface = plan.surface_m[0].tolist()
        surface_rate = plan.surface_rate_m_s[0].tolist()
        probe = plan.indentor_offset_m[1, 0].tolist()
        probe_rate = plan.indentor_rate_m_s[1, 0].tolist()
        inertia = plan.probe_inertia_n[0].tolist()
        modulus = plan.field.modulus_pa[0].tolist()
        gains = plan.field.depth_gain_pa[0].tolist() if plan.field.depth_gain_pa.shape[-1] else None
        p00, p01, p10, p11, g0, g1 = self._p00, self._p01, self._p10, self._p11, self._g0, self._g1
        z, v = float(self.z[0]), float(self.v[0])
        contact_at = self.physics.contact_at
        rows = []
        for k, u in enumerate(refs_m):
            # [z, z']_{k+1} = Phi [z, z']_k + Gamma z_ref
            z, v = p00 * z + p01 * v + g0 * u, p10 * z + p11 * v + g1 * u
            f_t, f_p, k_t, k_p, d_t = contact_at(
                0,
                surface[k],
                surface_rate[k],
                z,
                v,
                probe[k],
                0.0,
                modulus[k],
                None if gains is None else gains[k],
                probe_rate[k],
            )
            f = f_t + f_p
            # the wrist feels the contact forces plus m_p p'' (_wrist_force)
            rows.append((f, f + inertia[k], k_t, k_p, d_t, z, v))
        self.z[0], self.v[0] = z, v
        return rows

    def _robot_tick(self, plan, k, reference_m):
        # [z, z']_{k+1} = Phi [z, z']_k + Gamma z_ref
        z = self._p00 * self.z + self._p01 * self.v + self._g0 * reference_m
        self.v = self._p10 * self.z + self._p11 * self.v + self._g1 * reference_m
        self.z = z
        return z, self.v, None, None
