"""The full-arm backend: a KUKA LBR iiwa in PyBullet carrying the wrist sensor, tool and probe.

The only module of the project that imports ``pybullet``. Each backend owns its own physics
client (``DIRECT``, or ``GUI`` for ``render_mode="human"``), so several environments in one
process do not interfere, and it runs inside SubprocVecEnv.

The model
---------
``pybullet_data``'s ``kuka_iiwa/model.urdf`` (an LBR iiwa 14 R820-like kinematic chain from
the ``lbr_iiwa`` xacro; the paper used the LBR iiwa R820) extended by the shipped template
``assets/iiwa_probe.urdf.template``: a fixed flange mount carrying the wrist F/T sensor (read
with ``enableJointForceTorqueSensor``), a tool whose link frame sits on its face, and a
prismatic probe slide whose link frame sits on the tip. Differences from the paper's robot:
the URDF's masses and inertias are rough (link 0 is massless, fixed base), joint friction and
the KUKA's own joint-impedance loop are not modelled (PyBullet's position motors are stiff
constraints), and the arm's collision shapes are removed -- contact with the tissue is the
physics core's analytic law applied with ``applyExternalForce``.

The 1 kHz loop (like KUKA FRI)
------------------------------
1. apply the contact forces of the current state to the tool face and probe tip
   (``applyExternalForce`` is cleared after every step);
2. joint references: resolved rate on the Cartesian reference of the tool face (lateral:
   the scenario's path; normal: the admittance law's delayed reference; orientation: tool
   axis along the surface normal), ``dq = pinv(J) dx`` (paper, joint-control equation) with
   a small correction of the measured Cartesian error, integrated; the probe slide gets its
   20 Hz command with velocity feed-forward;
3. ``stepSimulation``; read joint states, the tool and tip frames, and the wrist sensor, tared
   for the tool's weight like a real sensor.

With the compiled step (``step_path="compiled"``, the default) a step's ticks run in one
loop, :meth:`PyBulletBackend._inline_ticks`, the state in local variables; the plain-float
step (``"float"``) and the batched loop (``"reference"``) run the same calls tick by tick
through :meth:`~PyBulletBackend._arm_tick` (same results, bit for bit).

The Jacobian (``calculateJacobian`` needs every movable joint, the probe slide included) and
its damped pseudo-inverse are refreshed every ``jacobian_every`` ticks (default 20, one step):
the tool moves ~0.2 mm in that time, and the correction term removes what the linearisation
misses (the lateral tracking error stays below 50 um for any interval from 1 to 80 ticks,
tested).

PyBullet's constraint solver runs ``solver_iterations`` (default 10; PyBullet's default is
50): the position motors of the chain converge well before that (the contact force differs
from a 50-iteration run by less than a tenth of the sensor noise, tested), and the step is
cheaper.
"""

from __future__ import annotations

import hashlib
import math
import os
import sys
import tempfile
import time
from importlib import resources
from pathlib import Path

import numpy as np
import pybullet
import pybullet_data
from pybullet_utils import bullet_client

from softcontact_env.backends.base import Backend
from softcontact_env.backends.pybullet.client import quiet_stdout
from softcontact_env.backends.pybullet.picture import PictureMixin
from softcontact_env.config import ScenarioConfig, load_scenario
from softcontact_env.physics.contact import ContactState, StepPlan
from softcontact_env.tools.io import write_text_atomic

__all__ = ["PyBulletBackend", "robot_urdf", "available_render_modes", "bench_bare_step"]

ARM_JOINTS = tuple(f"lbr_iiwa_joint_{i}" for i in range(1, 8))
TOOL_LENGTH_M = 0.06
TOOL_MASS_KG = 0.1
SENSOR_THICKNESS_M = 0.0157
#: world position of the surface's origin (scenario (0, 0) at rest height 0)
SURFACE_ORIGIN_M = (0.5, 0.0, 0.2)
#: lateral speed (m/s) below which Coulomb friction is regularised, F = -mu F_n v /
#: sqrt(|v|^2 + v_eps^2) (chosen: the shipped slides run at 10 mm/s, where this gives 98 % of
#: mu F_n; the equivalent viscous damping near rest, mu F_n / v_eps, stays small enough for
#: the force applied from the previous tick's velocity not to ring)
FRICTION_REGULARISATION_M_S = 2e-3
#: a joint configuration near the work area, the seed of the first inverse kinematics
Q_SEED = (0.0, 0.6, 0.0, -1.4, 0.0, 1.15, 0.0)


def robot_urdf(scenario: ScenarioConfig) -> str:
    """Path of the extended iiwa URDF for the scenario's tool and probe radii.

    The shipped template's mesh paths are resolved to ``pybullet_data`` and the result is
    written once per distinct content to the temporary folder.
    """
    template = resources.files("softcontact_env") / "assets" / "iiwa_probe.urdf.template"
    text = template.read_text().format(
        meshes=os.path.join(pybullet_data.getDataPath(), "kuka_iiwa", "meshes"),
        tool_radius=scenario.tool.radius_m,
        tool_length=TOOL_LENGTH_M,
        tool_offset=SENSOR_THICKNESS_M + TOOL_LENGTH_M,
        tool_visual_z=-TOOL_LENGTH_M / 2,
        tool_mass=TOOL_MASS_KG,
        probe_radius=scenario.probe.radius_m,
        probe_mass=scenario.probe.mass_kg,
    )
    digest = hashlib.sha1(text.encode()).hexdigest()[:12]
    path = Path(tempfile.gettempdir()) / f"softcontact_iiwa_probe_{digest}.urdf"
    if not path.exists():
        write_text_atomic(path, text)  # concurrent processes never read a partial file
    return str(path)


#: what the backend can render: an RGB frame, or PyBullet's own GUI window
RENDER_MODES = ("rgb_array", "human")


def available_render_modes() -> tuple[str, ...]:
    """The render modes usable in this process: ``"human"`` (PyBullet's GUI, X11 on Linux)
    only where a display is available."""
    if sys.platform.startswith("linux") and not os.environ.get("DISPLAY"):
        return ("rgb_array",)
    return RENDER_MODES


class PyBulletBackend(PictureMixin, Backend):
    """The KUKA iiwa backend (N = 1); see the module docstring.

    Parameters
    ----------
    scenario : ScenarioConfig
    n_envs : int
        Must be 1 (one environment per physics client).
    action_mode : {"gains", "gains_ff"}
    render_mode : {None, "rgb_array", "human"}
        ``"human"`` opens PyBullet's GUI client.
    jacobian_every : int
        Ticks between Jacobian refreshes (default 20, one step).
    cartesian_gain : float
        Fraction of the measured Cartesian position error corrected per tick, in [0, 1).
    lateral_tolerance_m : float
        Lateral distance of the tool face from its planned path (m) beyond which the tissue
        field is evaluated at the measured position instead of the planned one.
    solver_iterations : int
        PyBullet constraint-solver iterations per step (default 10).
    """

    name = "pybullet"
    batch_exact = False  # one environment per physics client: no batch to agree with
    #: the flange sensor reads the previous tick's contact (it is applied during the next
    #: stepSimulation): the force channel lags the probe shaft by one tick
    sensor_delay_ticks = 1

    @property
    def render_modes(self) -> tuple[str, ...]:
        """See :func:`available_render_modes`."""
        return available_render_modes()

    def __init__(
        self,
        scenario: ScenarioConfig,
        n_envs: int = 1,
        action_mode: str = "gains",
        render_mode: str | None = None,
        jacobian_every: int = 20,
        cartesian_gain: float = 0.05,
        lateral_tolerance_m: float = 5e-5,
        solver_iterations: int = 10,
        step_path: str = "auto",
    ):
        if n_envs != 1:
            raise ValueError(f"n_envs={n_envs}: the pybullet backend runs one environment")
        if render_mode not in (None, *RENDER_MODES):
            raise ValueError(f"render_mode={render_mode!r}: must be one of {RENDER_MODES} or None")
        if render_mode == "human" and "human" not in available_render_modes():
            # PyBullet's GUI client would end the process ("cannot connect to X server")
            raise ValueError(
                "render_mode='human': PyBullet's GUI needs a display and DISPLAY is not set; "
                "use render_mode='rgb_array'"
            )
        if not (isinstance(jacobian_every, int) and jacobian_every >= 1):
            raise ValueError(f"jacobian_every={jacobian_every!r}: must be an integer >= 1")
        if not (isinstance(solver_iterations, int) and solver_iterations >= 1):
            raise ValueError(f"solver_iterations={solver_iterations!r}: must be an integer >= 1")
        if not 0 <= cartesian_gain < 1:
            raise ValueError(f"cartesian_gain={cartesian_gain!r}: must lie in [0, 1)")
        super().__init__(scenario, 1, action_mode)
        self.render_mode = render_mode
        self.jacobian_every = jacobian_every
        self.cartesian_gain = cartesian_gain
        self.lateral_tolerance_m = lateral_tolerance_m
        if render_mode == "human":
            self._p = bullet_client.BulletClient(connection_mode=pybullet.GUI)
        else:
            with quiet_stdout():
                self._p = bullet_client.BulletClient(connection_mode=pybullet.DIRECT)
        self._closed = False
        p = self._p
        p.setTimeStep(self.dt)
        p.setPhysicsEngineParameter(numSolverIterations=solver_iterations)
        p.setGravity(0.0, 0.0, -9.81)
        self.robot = p.loadURDF(robot_urdf(scenario), useFixedBase=True)
        names = {
            p.getJointInfo(self.robot, j)[1].decode(): j for j in range(p.getNumJoints(self.robot))
        }
        self.arm = [names[n] for n in ARM_JOINTS]
        self.ft_joint = names["ft_mount"]
        self.tool_link = names["tool_mount"]  # a joint's index is its child link's index
        self.probe_joint = names["probe_slide"]
        self.movable = self.arm + [self.probe_joint]
        self._read_joints = [self.probe_joint, self.ft_joint]
        #: on a tick before a Jacobian refresh the inline loop reads the arm's joints too
        self._read_all = self.arm + self._read_joints
        self._arm_q_read: list[float] | None = None  # those positions, until the refresh
        self._cid = p._client
        #: the tick's ``stepSimulation`` (an attribute so that perf can time it in place)
        self._step_simulation = pybullet.stepSimulation
        self._zeros8 = [0.0] * 8
        self._dx = np.array([0.0, 0.0, 0.0, 1.0])  # [dx; 1], m
        self._resolved_rate = np.zeros((14, 4))
        self._motor_command = np.zeros(16)  # _inline_ticks' joint targets and their rates
        self._wrist_n = 0.0
        self._encoder = scenario.probe.encoder_resolution_m
        self._lateral_tol2 = lateral_tolerance_m**2
        p.enableJointForceTorqueSensor(self.robot, self.ft_joint, 1)
        # the KUKA's own position loop is stiff; the probe slide needs positionGain ~1 and
        # velocity feed-forward to follow 20 Hz x 0.05 mm (measured; docs/physics.md)
        self._gains_pos = [0.3] * 7 + [1.0]
        self._gains_vel = [1.0] * 8
        self._forces = [300.0] * 7 + [50.0]
        self.origin = np.asarray(SURFACE_ORIGIN_M, dtype=float)
        # the 1 kHz loop computes in plain floats (numpy scalars would cost ~10x as much)
        self._origin_floats = tuple(float(c) for c in SURFACE_ORIGIN_M)
        self._surface = None  # the SurfaceMesh, made at the first render
        self._pending = (0.0, 0.0)
        self._mu = 0.0  # tissue.friction_coefficient of the episode (set at reset)
        self._bias = [0.0] * 6
        self._q_cmd = np.zeros(7)
        self._tick = 0
        # the step's block (sensor, filters, admittance law, bookkeeping) compiled; the ticks
        # stay the arm's own PyBullet calls
        self._select_step_path(step_path)
        self._resolved_rate_kernel = None
        if self.compiled:
            from softcontact_env.kernels import resolved_rate

            self._resolved_rate_kernel = resolved_rate

    # -- setup ---------------------------------------------------------------------------
    def _face_target(self, x_m: float, y_m: float, z_m: float) -> np.ndarray:
        return self.origin + np.array([x_m, y_m, z_m])

    def _reset_robot(self, i: int, z0_m: float) -> None:
        p = self._p
        if self._surface is not None and self.scenario.random_tissue is not None:
            # a new procedural tissue: redraw its stiffness map on the next render
            self._surface.remove_from(p)
            self._surface.close()
            self._surface = None
        self._mu = float(self.tissue_configs[i].friction_coefficient)
        start = self._path_start
        target = self._face_target(start[0], start[1], z0_m)
        down = p.getQuaternionFromEuler((np.pi, 0.0, 0.0))  # tool axis along world -z
        for j, q in zip(self.arm, Q_SEED, strict=True):
            p.resetJointState(self.robot, j, q, 0.0)
        p0, _ = self.physics.probe.command(np.zeros(1))
        p.resetJointState(self.robot, self.probe_joint, float(p0[0]), 0.0)
        for _ in range(20):
            sol = p.calculateInverseKinematics(
                self.robot,
                self.tool_link,
                target.tolist(),
                down,
                maxNumIterations=100,
                residualThreshold=1e-9,
            )
            for j, q in zip(self.arm, sol[:7], strict=True):
                p.resetJointState(self.robot, j, q, 0.0)
        self._q_cmd = np.array([p.getJointState(self.robot, j)[0] for j in self.arm])
        self._bias = [0.0] * 6
        self._read_state(rotation=True)
        self._orientation = self._face_rot.copy()
        self._x_ref_prev = tuple(self._face)
        self._pending = (0.0, 0.0)
        # tare: hold still, let the sensor settle, take its mean as the bias
        self._refresh_jacobian()
        self._command(*self._face, float(p0[0]), 0.0)
        readings = []
        for n in range(100):
            p.stepSimulation()
            if n >= 50:
                readings.append(p.getJointState(self.robot, self.ft_joint)[2])
        self._bias = np.mean(readings, axis=0).tolist()
        self._tick = 0
        self._read_state(rotation=True)

    def _read_state(self, rotation: bool = False) -> None:
        """Joint states, tool-face pose and velocity, and the tared wrist reading; the face's
        rotation matrix only when ``rotation`` (it changes slowly; refreshed with the
        Jacobian)."""
        pb, cid = pybullet, self._cid
        # every tick needs only the probe slide and the wrist sensor; the arm's joints only
        # when the Jacobian is refreshed (:attr:`_q`)
        slide, wrist = pb.getJointStates(self.robot, self._read_joints, physicsClientId=cid)
        self._q7, self._qd7 = slide[0], slide[1]
        tool = pb.getLinkState(
            self.robot,
            self.tool_link,
            computeLinkVelocity=1,
            computeForwardKinematics=1,
            physicsClientId=cid,
        )
        self._face = tool[4]
        if rotation:
            self._face_rot = np.asarray(pb.getMatrixFromQuaternion(tool[5])).reshape(3, 3)
        self._face_vel = tool[6]
        # wrist F/T in the mount frame (tool axis +z into the tissue): after taring, a push
        # of the tissue on the tool reads as +Fz (checked against applied forces in the tests)
        self._wrist_n = wrist[2][2] - self._bias[2]

    @property
    def _q(self) -> list[float]:
        """Positions of the movable joints (arm, then probe slide), rad and m."""
        states = pybullet.getJointStates(self.robot, self.arm, physicsClientId=self._cid)
        return [s[0] for s in states] + [self._q7]

    def _refresh_jacobian(self, q: list[float] | None = None) -> None:
        """``pinv(J)`` at the current joints ``q`` (movable joints, rad and m; None: read
        them, :attr:`_q`), and the joint increment that corrects the orientation error (both
        held for ``jacobian_every`` ticks)."""
        pb, cid = pybullet, self._cid
        self._arm_q_read = None  # used (or superseded by a read now)
        lin, ang = pb.calculateJacobian(
            self.robot,
            self.tool_link,
            [0.0, 0.0, 0.0],
            self._q if q is None else q,
            self._zeros8,
            self._zeros8,
            physicsClientId=cid,
        )
        jac = np.array(lin + ang)[:, :7]
        # damped pseudo-inverse J^T (J J^T + l^2 I)^-1 = (solve(J J^T + l^2 I, J))^T
        jjt = jac @ jac.T
        jjt.flat[::7] += 1e-8
        jpinv = np.linalg.solve(jjt, jac).T
        # orientation error e_o = 1/2 sum_i r_i x r_d,i (columns of the measured and the held,
        # tool-down attitude), via M = R R_d^T: sum_i r_i x d_i = (M12 - M21, M20 - M02, M01 - M10)
        m = self._face_rot @ self._orientation.T
        e_o = 0.5 * np.array([m[1, 2] - m[2, 1], m[2, 0] - m[0, 2], m[0, 1] - m[1, 0]])
        # half the error corrected by the next refresh, spread over the ticks until then (a
        # per-tick gain that ignored the refresh interval made the attitude loop unstable
        # once it exceeded 2 per interval: jacobian_every = 40 with 0.05 per tick diverged)
        dq_orientation = jpinv[:, 3:] @ ((0.5 / self.jacobian_every) * e_o)
        # one product per tick gives the joint increments and their rates:
        # [dq; dq / dt] = [[J+_pos, dq_o]; [J+_pos, dq_o] / dt] [dx; 1]
        rr = self._resolved_rate
        rr[:7, :3] = jpinv[:, :3]
        rr[:7, 3] = dq_orientation
        rr[7:] = rr[:7] * (1.0 / self.dt)
        self._tip_axis = self._face_rot[:, 2].tolist()

    def _command(self, x: float, y: float, z: float, probe_m: float, probe_rate_m_s: float) -> None:
        """Resolved-rate joint references towards the tool-face reference ``(x, y, z)``
        (world, m), from the state read after the last step."""
        if self.compiled and self._resolved_rate_kernel is not None:
            # the same equations compiled (the product through the same BLAS kernel)
            out = self._resolved_rate_kernel(
                self._resolved_rate,
                self._dx,
                self._q_cmd,
                x,
                y,
                z,
                self._x_ref_prev,
                self._face,
                self.cartesian_gain,
            )
        else:
            g = self.cartesian_gain
            px, py, pz = self._x_ref_prev
            fx, fy, fz = self._face
            # dx = feed-forward of the reference + a fraction of the measured error
            dx = self._dx
            dx[0] = x - px + g * (x - fx)
            dx[1] = y - py + g * (y - fy)
            dx[2] = z - pz + g * (z - fz)
            # dq = pinv(J) dx  (paper: dq = J^+ C dF), integrated into the joint references
            out = self._resolved_rate @ dx
            self._q_cmd += out[:7]
        self._x_ref_prev = (x, y, z)
        targets = self._q_cmd.tolist()
        targets.append(probe_m)
        rates = out[7:].tolist()
        rates.append(probe_rate_m_s)
        pybullet.setJointMotorControlArray(
            self.robot,
            self.movable,
            pybullet.POSITION_CONTROL,
            targetPositions=targets,
            targetVelocities=rates,
            positionGains=self._gains_pos,
            velocityGains=self._gains_vel,
            forces=self._forces,
            physicsClientId=self._cid,
        )

    # -- the 1 kHz tick --------------------------------------------------------------------
    def _arm_tick(self, k: int, z_ref_world_m: float) -> None:
        """Apply the pending contact forces, command the joints towards tick ``k``'s face
        reference (normal height ``z_ref_world_m``, world frame, m), step, read the state."""
        pb, cid = pybullet, self._cid
        f_tool, f_probe = self._pending
        face = self._face
        if f_tool:
            pb.applyExternalForce(
                self.robot,
                self.tool_link,
                [0.0, 0.0, f_tool],
                face,
                pybullet.WORLD_FRAME,
                physicsClientId=cid,
            )
        if f_probe:
            # the tip sits the slide's travel along the tool axis
            a, q7 = self._tip_axis, self._q7
            tip = [face[0] + a[0] * q7, face[1] + a[1] * q7, face[2] + a[2] * q7]
            pb.applyExternalForce(
                self.robot,
                self.probe_joint,
                [0.0, 0.0, f_probe],
                tip,
                pybullet.WORLD_FRAME,
                physicsClientId=cid,
            )
        if self._mu and (f_tool or f_probe):
            self._apply_friction(f_tool, f_probe)
        if self._tick % self.jacobian_every == 0:
            self._refresh_jacobian()
        x, y = self._targets_x[k], self._targets_y[k]
        self._command(x, y, z_ref_world_m, self._probe_cmd[k], self._probe_rate[k])
        self._step_simulation(physicsClientId=cid)
        self._tick += 1
        self._read_state(rotation=self._tick % self.jacobian_every == 0)

    def _apply_friction(self, f_tool: float, f_probe: float) -> None:
        """Coulomb friction (``tissue.friction_coefficient``) on the tool face and the probe
        tip, against the face's lateral velocity; added to the normal forces already applied
        this tick (PyBullet sums a link's external forces until the step)."""
        pb, cid = pybullet, self._cid
        face, (vx, vy) = self._face, self._face_vel[:2]
        # F_t = -mu F_n v_xy / sqrt(|v_xy|^2 + v_eps^2)   (regularised Coulomb friction)
        scale = -self._mu / math.sqrt(vx * vx + vy * vy + FRICTION_REGULARISATION_M_S**2)
        if f_tool:
            force = [scale * f_tool * vx, scale * f_tool * vy, 0.0]
            pb.applyExternalForce(
                self.robot, self.tool_link, force, face, pybullet.WORLD_FRAME, physicsClientId=cid
            )
        if f_probe:
            a, q7 = self._tip_axis, self._q7
            tip = [face[0] + a[0] * q7, face[1] + a[1] * q7, face[2] + a[2] * q7]
            force = [scale * f_probe * vx, scale * f_probe * vy, 0.0]
            pb.applyExternalForce(
                self.robot, self.probe_joint, force, tip, pybullet.WORLD_FRAME, physicsClientId=cid
            )

    @property
    def wrist_tangential_n(self) -> np.ndarray:
        """The wrist sensor's tared tangential reading ``(F_x, F_y)`` after the last tick, N,
        in the mount frame (x along world +x, y along world -y with the tool pointing down):
        the friction of ``tissue.friction_coefficient`` shows here (the observation carries
        the normal channel only)."""
        reading = pybullet.getJointState(self.robot, self.ft_joint, physicsClientId=self._cid)[2]
        return np.array([reading[0] - self._bias[0], reading[1] - self._bias[1]])

    def _measure(self, plan: StepPlan, k: int):
        """After tick ``k``: tool-face height and velocity along the normal, the slide's
        travel and rate (floats; m, m/s), and the tissue field at the measured lateral
        position (None while the face is on the planned path). Stores the slide encoder's
        reading in the plan (it feeds the probe channel)."""
        face, o = self._face, self._origin_floats
        q_probe = self._q7
        res = self._encoder
        plan.probe_measured_m[0, k] = round(q_probe / res) * res if res else q_probe
        field = None
        dxl, dyl = face[0] - self._targets_x[k], face[1] - self._targets_y[k]
        if dxl * dxl + dyl * dyl > self._lateral_tol2:
            field = self.physics.tissue.field(
                np.array([face[0] - o[0]]), np.array([face[1] - o[1]])
            )
        return face[2] - o[2], self._face_vel[2], q_probe, self._qd7, field

    def _float_ticks(self, plan: StepPlan, refs_m: list[float], lateral_m: list[float]) -> list:
        # the arm and the contact in plain floats (Backend._step_one runs the rest on the block);
        # the compiled step writes the same ticks out in one loop
        if self.compiled:
            return self._inline_ticks(plan, refs_m, lateral_m)
        self._load_step(plan, lateral_m)
        oz = self._origin_floats[2]
        surface = plan.surface_m[0].tolist()
        surface_rate = plan.surface_rate_m_s[0].tolist()
        modulus = plan.field.modulus_pa[0].tolist()
        gains = plan.field.depth_gain_pa[0].tolist() if plan.field.depth_gain_pa.shape[-1] else None
        contact_at = self.physics.contact_at
        rows = []
        for k, ref in enumerate(refs_m):
            self._arm_tick(k, oz + ref)
            # the sensor read now felt the previous tick's contact (this tick's is applied
            # during the next step), plus the tool's and the probe slide's inertia
            wrist = self._wrist_n
            z, v, q, qd, field = self._measure(plan, k)
            if field is None:
                e, g = modulus[k], None if gains is None else gains[k]
            else:
                e = float(field.modulus_pa[0])
                g = field.depth_gain_pa[0] if gains is not None else None
            f_t, f_p, k_t, k_p, d_t = contact_at(0, surface[k], surface_rate[k], z, v, q, qd, e, g)
            self._pending = (f_t, f_p)
            rows.append((f_t + f_p, wrist, k_t, k_p, d_t, z, v))
        return rows

    def _inline_ticks(self, plan: StepPlan, refs_m: list[float], lateral_m: list[float]) -> list:
        """:meth:`_float_ticks` of the compiled path with each tick's work written out in one
        loop: the same PyBullet calls with the same arguments (positional, in their keyword
        order), the resolved rate and the contact law compiled
        (:func:`~softcontact_env.kernels.resolved_rate_into`,
        :func:`~softcontact_env.kernels.contact_one`: the same operations on the same floats
        in the same order), so the same rows and the same arm state bit for bit
        (``tests/backends/test_arm_fast_path.py``, against ``step_path="reference"``); the
        state lives in local variables during the step instead of attributes and the tick's
        helpers (:meth:`_arm_tick`, :meth:`_command`, :meth:`_read_state`, :meth:`_measure`)
        are not called (they remain the plain-float step's, the batched loop's and the
        reset's)."""
        from softcontact_env.kernels import contact_one, resolved_rate_into

        self._load_step(plan, lateral_m)
        pb, cid, robot = pybullet, self._cid, self.robot
        apply_force, control = pb.applyExternalForce, pb.setJointMotorControlArray
        joint_states, link_state = pb.getJointStates, pb.getLinkState
        step_simulation = self._step_simulation
        world, position_control = pybullet.WORLD_FRAME, pybullet.POSITION_CONTROL
        tool_link, probe_joint, read_joints, movable = (
            self.tool_link, self.probe_joint, self._read_joints, self.movable,
        )  # fmt: skip
        gains_pos, gains_vel, forces = self._gains_pos, self._gains_vel, self._forces
        rr, dx, q_cmd, gain = self._resolved_rate, self._dx, self._q_cmd, self.cartesian_gain
        command = self._motor_command  # [targets (8); target velocities (8)]
        every, mu, bias_z = self.jacobian_every, self._mu, self._bias[2]
        res, tol2, tissue = self._encoder, self._lateral_tol2, self.physics.tissue
        ox, oy, oz = self._origin_floats
        targets_x, targets_y = self._targets_x, self._targets_y
        probe_cmd, probe_rate = self._probe_cmd, self._probe_rate
        surface = plan.surface_m[0].tolist()
        surface_rate = plan.surface_rate_m_s[0].tolist()
        modulus = plan.field.modulus_pa[0].tolist()
        # the rows (Q,) of the depth gains (T, Q), Q = 0 without depth structure
        gain_rows = list(plan.field.depth_gain_pa[0])
        kc = self._step_consts()
        consts = (
            kc.law, kc.plane, kc.tau, kc.alpha, kc.tool_radius, kc.probe_radius,
            tissue._depths[0], tissue._scale[0], tissue._cut[0], kc.n_layers, kc.c1, kc.c2,
        )  # fmt: skip
        # the arm's state after the last tick (what _read_state stored)
        f_tool, f_probe = self._pending
        face, face_vel, q7, qd7 = self._face, self._face_vel, self._q7, self._qd7
        tip_axis, tick, q_arm = self._tip_axis, self._tick, self._arm_q_read
        read_all = self._read_all
        (px, py, pz), (fx, fy, fz) = self._x_ref_prev, face
        wrist_n = self._wrist_n
        encoder, rows = [], []
        for k, ref in enumerate(refs_m):
            # -- _arm_tick: the pending contact forces, at the face and at the probe tip ----
            if f_tool:
                apply_force(robot, tool_link, [0.0, 0.0, f_tool], face, world, cid)
            if f_probe:
                # the tip sits the slide's travel along the tool axis
                a = tip_axis
                tip = [fx + a[0] * q7, fy + a[1] * q7, fz + a[2] * q7]
                apply_force(robot, probe_joint, [0.0, 0.0, f_probe], tip, world, cid)
            if mu and (f_tool or f_probe):
                self._face, self._face_vel, self._q7 = face, face_vel, q7
                self._apply_friction(f_tool, f_probe)
            if tick % every == 0:
                self._face, self._q7 = face, q7  # _face_rot is kept up to date below
                # the arm's joints read after the last step (the same numbers _q reads now)
                self._refresh_jacobian(None if q_arm is None else q_arm + [q7])
                tip_axis, q_arm = self._tip_axis, None
            # -- _command: resolved rate towards the face reference (compiled) -------------
            x, y = targets_x[k], targets_y[k]
            z = oz + ref
            resolved_rate_into(
                rr, dx, q_cmd, x, y, z, px, py, pz, fx, fy, fz, gain, probe_cmd[k],
                probe_rate[k], command,
            )  # fmt: skip
            px, py, pz = x, y, z
            cmd = command.tolist()
            control(
                robot, movable, position_control, cmd[:8], cmd[8:], forces, gains_pos, gains_vel,
                cid,
            )  # fmt: skip
            step_simulation(physicsClientId=cid)
            tick += 1
            # -- _read_state ----------------------------------------------------------------
            if tick % every == 0:  # the next tick refreshes the Jacobian: all joints at once
                *arm, slide, wrist = joint_states(robot, read_all, cid)
                q_arm = [j[0] for j in arm]
            else:
                slide, wrist = joint_states(robot, read_joints, cid)
            q7, qd7 = slide[0], slide[1]
            tool = link_state(robot, tool_link, 1, 1, cid)
            face = tool[4]
            if tick % every == 0:
                self._face_rot = np.asarray(pb.getMatrixFromQuaternion(tool[5])).reshape(3, 3)
            face_vel = tool[6]
            wrist_n = wrist[2][2] - bias_z
            # -- _measure: the slide encoder; the tissue field off the planned path --------
            encoder.append(round(q7 / res) * res if res else q7)
            fx, fy, fz = face
            e, g = modulus[k], gain_rows[k]
            dxl, dyl = fx - targets_x[k], fy - targets_y[k]
            if dxl * dxl + dyl * dyl > tol2:
                field = tissue.field(np.array([fx - ox]), np.array([fy - oy]))
                e, g = float(field.modulus_pa[0]), field.depth_gain_pa[0]
            z_m, v = fz - oz, face_vel[2]
            # -- the contact of this tick (applied during the next step) -------------------
            f_tool, f_probe, k_t, k_p, d_t = contact_one(
                *consts, surface[k], surface_rate[k], z_m, v, q7, qd7, e, g
            )
            # the sensor read now felt the previous tick's contact, plus the tool's and the
            # probe slide's inertia
            rows.append((f_tool + f_probe, wrist_n, k_t, k_p, d_t, z_m, v))
        plan.probe_measured_m[0, : len(encoder)] = encoder
        self._pending = (f_tool, f_probe)
        self._face, self._face_vel, self._q7, self._qd7 = face, face_vel, q7, qd7
        self._x_ref_prev, self._tick, self._wrist_n = (px, py, pz), tick, wrist_n
        self._arm_q_read = q_arm
        return rows

    def _ticks(self, plan: StepPlan, tr) -> None:
        # the batched loop of Backend (used when the latency is shorter than a step)
        self._load_step(plan, tr.lateral_position[0].tolist())
        super()._ticks(plan, tr)

    def _robot_tick(self, plan: StepPlan, k: int, reference_m: np.ndarray):
        # the batched loop of Backend (used when the latency is shorter than a step)
        self._arm_tick(k, self.origin[2] + float(reference_m[0]))
        z, v, q, qd, field = self._measure(plan, k)
        return np.array([z]), np.array([v]), field, (np.array([q]), np.array([qd]))

    def _wrist_force(self, plan: StepPlan, k: int, contact: ContactState) -> np.ndarray:
        # this tick's contact is applied during the next step; the sensor read now felt the
        # previous tick's contact (plus the tool's and the probe slide's inertia)
        self._pending = (float(contact.force_tool_n[0]), float(contact.force_probe_n[0]))
        return np.array([self._wrist_n])

    def _load_step(self, plan: StepPlan, lateral_m: list[float]) -> None:
        """This step's Cartesian targets (world, m) at the distances ``lateral_m`` along the
        path, and its probe commands, as plain floats."""
        (ox, oy, _), (x0, y0), (dx, dy) = (
            self._origin_floats,
            self._path_start.tolist(),
            self._path_dir.tolist(),
        )
        self._targets_x = [ox + x0 + dx * s for s in lateral_m]
        self._targets_y = [oy + y0 + dy * s for s in lateral_m]
        self._probe_cmd = plan.probe_m[0].tolist()
        self._probe_rate = plan.probe_rate_m_s[0].tolist()

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            if self._surface is not None:
                self._surface.close()
            try:
                self._p.disconnect()
            except pybullet.error:  # already gone
                pass

    def __del__(self):  # pragma: no cover - best effort
        try:
            self.close()
        except Exception:
            pass


# -- benchmark (the env-level one is softcontact_env.tools.perf.bench_env_tick) --------------------
def bench_bare_step(seconds: float = 2.0, repeats: int = 3) -> float:
    """Microseconds per bare ``stepSimulation`` of the same URDF (no control, no contact)."""
    with quiet_stdout():
        p = bullet_client.BulletClient(connection_mode=pybullet.DIRECT)
    p.setTimeStep(1e-3)
    p.setGravity(0, 0, -9.81)
    robot = p.loadURDF(robot_urdf(load_scenario("static_cubes")), useFixedBase=True)
    for j, q in enumerate(Q_SEED):  # joints 0-6 are the arm's
        p.resetJointState(robot, j, q)
    best = np.inf
    for _ in range(repeats):
        n, t0 = 0, time.perf_counter()
        while time.perf_counter() - t0 < seconds:
            for _ in range(100):
                p.stepSimulation()
            n += 100
        best = min(best, (time.perf_counter() - t0) / n)
    p.disconnect()
    return best * 1e6
