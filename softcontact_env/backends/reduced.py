"""The reduced 1-DOF robot backend: N environments at once, numpy or numba.

:class:`ReducedBackend` is :class:`~softcontact_env.backends.base.Backend` with a tool face
that follows its reference through a 2nd-order lag (exact zero-order-hold discretisation);
its ``step_path`` ``"compiled"`` runs whole steps in the numba kernels of
:mod:`softcontact_env.kernels` (N <= ``ROWS_MAX``, one row per environment).
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import expm

from softcontact_env.backends.base import Backend, choose_step_path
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
    #: the most environments the compiled step (:meth:`_step_compiled`) runs;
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
        # for the compiled step's kernels (StepConsts)
        self._phi, self._gamma = np.ascontiguousarray(phi), np.ascontiguousarray(gamma)
        self._select_step_path(step_path)

    def _reset_robot(self, i: int, z0_m: float) -> None:
        self.z[i] = z0_m
        self.v[i] = 0.0

    def _kernel_robot(self) -> tuple[np.ndarray, np.ndarray]:
        return self.z, self.v

    def _run_kernel(self, plan: StepPlan, lateral: list[float] | None, consts, rows) -> tuple:
        # the robot, the contact and the rest of the step in one compiled call, row by row
        from softcontact_env.kernels import reduced_step_rows

        lp, bp = self.physics.control_filter, self.physics.probe_filter
        # (plain tuples: numba types them faster than the NamedTuples)
        return reduced_step_rows(tuple(consts), tuple(rows), self._delay_pos, lp._pos, bp._start)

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
