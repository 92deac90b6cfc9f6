"""The batched step of the force-tracking task that both backends share, and its one switch.

:class:`Backend` holds everything both simulations share -- the physics core, the admittance
controller, the action mapping, the episode bookkeeping, observation and reward -- and runs a
step as T ticks of::

    robot follows the delayed reference  ->  contact forces  ->  sensor + filters
        ->  admittance law  ->  new reference into the latency line

Subclasses supply only the robot: :class:`~softcontact_env.backends.reduced.ReducedBackend`
(a 2nd-order lag along the normal, N environments at once) and the PyBullet arm
(:mod:`softcontact_env.backends.pybullet`, N = 1).

Step paths
----------
A step runs on one of these paths, all giving the same numbers bit for bit (each fast path
has an ``==`` test against ``"reference"``); :func:`choose_step_path` picks it, once, at
construction (``step_path="auto"``, the default) or checks the one asked for:

* ``"reference"``: the batched loop, tick by tick over the N environments in numpy
  (:meth:`Backend._ticks`, :meth:`Backend._finish_step`): what every fast path is checked
  against, and ``"auto"`` beyond ``ROWS_MAX`` environments or where the command latency is
  shorter than the step;
* ``"float"``: N = 1, the robot and the contact in plain floats, the rest once per step
  (:meth:`Backend._step_one`): ``"auto"`` at N = 1 where the compiled step cannot run;
* ``"compiled"``: the numba kernels (:mod:`softcontact_env.kernels`): the whole step of the
  reduced robot in one call (N = 1: ``reduced_step``; N > 1: ``reduced_step_rows``, each row
  its single environment's numbers), or the PyBullet arm's ticks with the compiled step
  block (:meth:`Backend._step_compiled`).
"""

from __future__ import annotations

import math

import numpy as np

from softcontact_env.config import ScenarioConfig
from softcontact_env.physics.contact import ContactPhysics, ContactState, StepPlan
from softcontact_env.physics.scenarios import draw_tissue
from softcontact_env.physics.tissue import _numpy_sum
from softcontact_env.task import (
    REWARD_SETTLE_S,
    ActionMapper,
    AdmittanceController,
    ForceTrackingTask,
    StepTrace,
)

__all__ = ["Backend", "STEP_PATHS", "choose_step_path", "compiled_unusable"]

#: the values of the backends' ``step_path`` option
STEP_PATHS = ("auto", "reference", "float", "compiled")

#: the compiled step's checks of numba's BLAS against numpy's, by FIR shapes
_BLAS_CHECKS: dict[tuple, bool] = {}


def compiled_unusable(backend: Backend) -> str | None:
    """Why the compiled single-environment step cannot reproduce the batched loop here, or
    None where it can: numba importable, a step of at most 128 ticks and a tissue of at most
    128 depth terms (numpy's pairwise sums, reproduced up to 128 terms) and numba's BLAS
    giving numpy's bits on the step's two FIR products."""
    if backend.ticks > 128:
        return f"a step of {backend.ticks} ticks (numpy's sums reproduced up to 128)"
    terms = len(backend.physics.tissue._terms[0])
    if terms > 128:
        return f"a tissue of {terms} depth terms (numpy's sums reproduced up to 128)"
    try:
        from softcontact_env.kernels import blas_agrees
    except ImportError:
        return "numba missing"
    lp, bp = backend.physics.control_filter, backend.physics.probe_filter
    rows = -(-backend.ticks // 8) * 8
    key = (rows, lp._h.tobytes(), bp._H.shape, bp._H.tobytes())
    if key not in _BLAS_CHECKS:
        _BLAS_CHECKS[key] = blas_agrees(rows, lp._h, bp._H)
    if not _BLAS_CHECKS[key]:
        return "numba's BLAS does not sum as numpy's on the step's FIR products"
    return None


def choose_step_path(backend: Backend, requested: str = "auto") -> tuple[str, str]:
    """The step path of ``backend`` for the option ``step_path=requested`` (one of
    :data:`STEP_PATHS`), and the reason, e.g. ``("compiled", "compiled: numba available,
    N=1")``. ``"auto"`` takes the fastest path that runs here; a path asked for that cannot
    run raises ``ValueError`` saying why."""
    if requested not in STEP_PATHS:
        raise ValueError(f"step_path={requested!r}: must be one of {STEP_PATHS}")
    n, L, T, rows_max = backend.n_envs, backend.latency, backend.ticks, backend.ROWS_MAX
    if requested == "reference":
        return "reference", "reference: requested (the batched numpy loop)"
    covers = L >= T
    short = f"the command latency ({L} ticks) is shorter than the step ({T} ticks)"
    if requested == "float":
        if n != 1 or not covers:
            why = f"N={n} (it steps one environment)" if n != 1 else short
            raise ValueError(f"step_path='float': {why}")
        return "float", "float: requested, N=1"
    why_not = compiled_unusable(backend)
    if requested == "compiled":
        if why_not is not None:
            raise ValueError(f"step_path='compiled': {why_not}")
        if not covers:
            raise ValueError(f"step_path='compiled': {short}")
        if n > 1 and rows_max <= 1:
            raise ValueError(f"step_path='compiled': N={n} ({backend.name} compiles N = 1 only)")
        return "compiled", f"compiled: requested, numba available, N={n}"
    # auto
    if why_not is None and covers and n <= rows_max:
        more = "" if n == 1 else f" <= ROWS_MAX={rows_max}"
        return "compiled", f"compiled: numba available, N={n}{more}"
    if n == 1 and covers:
        return "float", f"float: {why_not}, N=1"
    if not covers:
        why = short
    elif n > rows_max:
        why = f"N={n} > ROWS_MAX={rows_max}"
    else:
        why = why_not
    return "reference", f"reference: {why}"


#: the reward's terms, in the order the single-env paths store them after the reward
REWARD_TERMS = ("tracking", "overshoot", "action_rate", "unsafe")
#: the single-env step's scalar values, in their order in the step's value vector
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
    """The ``info`` of a single-env step (both fast paths): ``one`` the step's values as
    (1,) views (:data:`_SINGLE_VALUES`, the reward at 11, its terms from 12), ``flags``
    (unsafe, truncated, in contact, over-force, contact loss, non-finite), ``ticks`` the
    per-tick traces."""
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


class Backend:
    """The batched force-tracking step; subclasses provide the robot (see module docstring)."""

    name = "abstract"
    #: batches give bit-identical results to single environments (costs padding at N = 1)
    batch_exact = True
    #: steps whose loop-independent signals :meth:`_step_one` prepares at once
    PLAN_AHEAD = 100
    #: ticks by which the wrist force lags the contact (and so the probe shaft reading)
    sensor_delay_ticks = 0

    #: the most environments the compiled rows step; more run the batched loop (1: the
    #: backend compiles N = 1 only)
    ROWS_MAX = 1

    def __init__(self, scenario: ScenarioConfig, n_envs: int = 1, action_mode: str = "gains"):
        if not (isinstance(n_envs, (int, np.integer)) and n_envs >= 1):
            raise ValueError(f"num_envs={n_envs!r}: must be an integer >= 1")
        self.scenario = scenario
        self.n_envs = int(n_envs)
        t = scenario.task
        self.dt = t.dt_s
        self.ticks = t.decision_ticks
        self.physics = ContactPhysics(scenario, self.n_envs, batch_exact=self.batch_exact)
        self.mapper = ActionMapper(scenario, action_mode)
        self.controller = AdmittanceController(self.n_envs, scenario)
        self.task = ForceTrackingTask(
            scenario,
            self.mapper,
            self.physics.sensor.bound_n,
            self.physics.probe_filter.gain_bound,
            self.physics.control_filter.gain_bound,
        )
        n = self.n_envs
        self.latency = max(scenario.control_latency_ticks, 1)
        self._delay = np.zeros((n, self.latency))
        self._delay_pos = 0
        self.time_s = np.zeros(n)
        self.step_count = np.zeros(n, dtype=np.int64)
        self.had_contact = np.zeros(n, dtype=bool)
        self.last_contact_s = np.zeros(n)
        self.slide_start_s = np.full(n, np.inf)
        self.first_contact_s = np.full(n, np.inf)
        self.error_integral = np.zeros(n)
        self.last_action = np.zeros((n, self.mapper.dim))
        path = np.asarray(t.path_end_m) - np.asarray(t.path_start_m)
        self.path_length_m = float(np.hypot(*path))
        self._path_dir = path / self.path_length_m if self.path_length_m > 0 else np.zeros(2)
        self._path_start = np.asarray(t.path_start_m, dtype=float)
        self._tick_offsets = self.dt * np.arange(1, self.ticks + 1)
        self._tick_offsets_list = self._tick_offsets.tolist()
        self.tissue_configs = [scenario.tissue] * n
        self.motion_configs = [scenario.motion] * n
        #: the path :meth:`step` runs (one of :data:`STEP_PATHS` but "auto"; set by
        #: :meth:`_select_step_path` at the end of a subclass's construction)
        self.step_path = "reference"
        #: why :func:`choose_step_path` chose it, e.g. "compiled: numba available, N=1"
        self.step_path_reason = ""
        self._kernel_out: tuple | None = None  # the compiled step's output buffers
        self._ahead: list | None = None  # _plan_one's plans of the coming steps
        self._slots: dict[int, np.ndarray] = {}  # latency-line slots of a step, by position

    def _select_step_path(self, requested: str) -> None:
        """Take the path :func:`choose_step_path` gives for ``requested`` (subclasses call
        this at the end of their construction, when the robot is set up)."""
        self.step_path, self.step_path_reason = choose_step_path(self, requested)

    @property
    def compiled(self) -> bool:
        """Whether :meth:`step` runs the compiled kernels (``step_path == "compiled"``)."""
        return self.step_path == "compiled"

    # -- robot interface (subclasses) -----------------------------------------------------
    def _reset_robot(self, i: int, z0_m: float) -> None:
        raise NotImplementedError

    def _robot_tick(
        self, plan: StepPlan, k: int, reference_m: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, object | None, tuple | None]:
        """Advance the robot one tick towards the normal reference ``reference_m`` (m); return
        ``(z, z', field, probe)``: tool-face height (m) and velocity (m/s), the tissue field at
        the measured lateral position (None: the plan's), and the measured probe protrusion and
        its rate (None: the commanded ones)."""
        raise NotImplementedError

    def _float_ticks(self, plan: StepPlan, refs_m: list[float], lateral_m: list[float]) -> list:
        """The step's ticks of the one environment in plain floats, for :meth:`_step_one`:
        the robot follows the normal references ``refs_m`` (m, one per tick; known before
        the step), the contact of each tick is evaluated, and the rows ``(F_true, F_wrist,
        K_tool, K_probe, d_tool, z, z')`` (N, N, N/m, N/m, m, m, m/s) come back, ``F_wrist``
        the force the wrist feels before the sensor model (:meth:`_wrist_force`);
        ``lateral_m`` is the distance along the path at each tick."""
        raise NotImplementedError

    def _wrist_force(self, plan: StepPlan, k: int, contact: ContactState) -> np.ndarray:
        """The normal force the wrist sensor feels (before the sensor model), N: the contact
        forces plus the force that accelerates the probe slide, ``m_p p''``."""
        return contact.force_n + plan.probe_inertia_n[:, k]

    # -- episode ---------------------------------------------------------------------------
    def start_height_m(self, i: int) -> float:
        """Initial tool-face height: ``start_height`` above the highest the surface reaches."""
        return (
            self.scenario.task.start_height_m
            + self.motion_configs[i].max_amplitude_m()
            + self.scenario.probe.protrusion_m
            + self.scenario.probe.amplitude_m
        )

    def reset(self, i: int, rng: np.random.Generator) -> np.ndarray:
        """Reset environment ``i`` drawing from ``rng``; returns its first observation (obs_dim,)."""
        self._ahead = None
        tissue, motion = draw_tissue(self.scenario, rng)
        self.tissue_configs[i] = tissue
        self.motion_configs[i] = motion
        procedural = self.scenario.random_tissue is not None
        self.physics.reset(i, rng, tissue=tissue if procedural else None, motion=motion)
        z0 = self.start_height_m(i)
        self._reset_robot(i, z0)
        self.controller.reset(i, z0)
        self._delay[i] = z0
        self.time_s[i] = 0.0
        self.step_count[i] = 0
        self.had_contact[i] = False
        self.last_contact_s[i] = 0.0
        self.slide_start_s[i] = np.inf
        self.first_contact_s[i] = np.inf
        self.error_integral[i] = 0.0
        self.last_action[i] = 0.0
        return self.task.initial_observation(1, self.last_action[i : i + 1])[0]

    def reset_info(self, envs: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """The ``info`` of environments just reset (time 0), for the indices ``envs`` (default
        all): the keys, dtypes and per-environment shapes of :meth:`step`'s info (Minari,
        vector envs and wrappers expect one structure). Before the first tick nothing has
        touched: forces, stiffnesses and rewards are 0, the indentation is the (negative) gap
        to the surface, and each ``*_ticks`` trace holds its time-0 value."""
        envs = np.arange(self.n_envs) if envs is None else np.asarray(envs)
        n, T = envs.size, self.ticks
        # at the path's start (the motion's spatial shape)
        x0, y0 = (np.full((self.n_envs, 1), c) for c in self._path_start)
        zs, vs = self.physics.motion.evaluate(np.zeros((self.n_envs, 1)), x0, y0)
        zs, vs = zs[envs], vs[envs]
        z0 = np.array([self.start_height_m(i) for i in envs], dtype=float)
        p0, _ = self.physics.probe.command(np.zeros(n))
        zero, false = np.zeros(n), np.zeros(n, dtype=bool)
        info = {
            "force": zero,
            "force_filtered": zero,
            "force_true": zero,
            "force_desired": np.full(n, self.scenario.task.force_desired_n),
            "stiffness_tool_true": zero,
            "stiffness_probe_true": zero,
            "surface_position": zs[:, 0],
            # d_t = z_s - z (negative: not in contact)
            "indentation": zs[:, 0] - z0,
            "tool_position": z0,
            "lateral_position": zero,
            "time": zero,
            "in_contact": false,
            "unsafe": false,
            "unsafe_overforce": false,
            "unsafe_contact_loss": false,
            "unsafe_nonfinite": false,
            "force_true_ticks": np.zeros((n, T)),
            "force_ticks": np.zeros((n, T)),
            "stiffness_probe_true_ticks": np.zeros((n, T)),
            "stiffness_tool_true_ticks": np.zeros((n, T)),
            "surface_position_ticks": np.repeat(zs, T, axis=1),
            "surface_velocity_ticks": np.repeat(vs, T, axis=1),
            "probe_shaft_ticks": np.repeat(self.physics.probe.measure(p0)[:, None], T, axis=1),
            "tool_position_ticks": np.repeat(z0[:, None], T, axis=1),
        }
        for name in ("tracking", "overshoot", "action_rate", "unsafe"):
            info[f"reward_{name}"] = zero
        return {k: v.copy() for k, v in info.items()}

    def lateral_distance(self, time_s: np.ndarray) -> np.ndarray:
        """Distance along the path at ``time_s`` (N, ...), m: still until the slide starts."""
        v = self.scenario.task.slide_speed_m_s
        idx = (slice(None),) + (None,) * (np.ndim(time_s) - 1)
        moving = np.clip(time_s - self.slide_start_s[idx], 0.0, None)
        return np.minimum(v * moving, self.path_length_m)

    def step(
        self, action: np.ndarray, active: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict]:
        """Advance every environment by one decision (T ticks).

        ``active`` (N,) bool marks the environments whose noise streams advance; the others
        (about to be reset by a vector env) are stepped on stale noise and their results are
        discarded.

        Returns ``(obs (N, D), reward (N,), terminated (N,), truncated (N,), info)`` with
        ``info`` a dict of arrays of shape (N,) (and ``(N, T)`` for ``*_ticks`` traces).
        """
        path = self.step_path
        # (at most 128 depth terms for the compiled step: numpy's pairwise sums are
        # reproduced up to 128; checked every step, since a reset may bring another tissue
        # than the one checked at construction; more run the float step or the batched loop)
        if path == "compiled" and self.physics.tissue._depths.shape[1] <= 128:
            if self.n_envs == 1:
                return self._step_compiled(action, active)
            return self._step_compiled_rows(action, active)
        if path == "float" or (path == "compiled" and self.n_envs == 1):
            return self._step_one(action, active)
        n, T = self.n_envs, self.ticks
        a = self.mapper.check(action, n)
        k_hat, kp, ki, vff = self.mapper.to_params(a)
        self.controller.set_gains(k_hat, kp, ki, vff)
        times = self.time_s[:, None] + self._tick_offsets[None, :]
        s = self.lateral_distance(times)
        x = self._path_start[0] + self._path_dir[0] * s
        y = self._path_start[1] + self._path_dir[1] * s
        plan = self.physics.prepare(self.time_s, x, y, active)
        tr = StepTrace.empty(n, T)
        tr.lateral_position[:] = s
        tr.surface_position[:] = plan.surface_m
        self._ticks(plan, tr)
        tr.probe_displacement, tr.probe_force = self.physics.probe_channel(plan, tr.force_raw)
        return self._finish_step(tr, a, times, plan)

    def _step_compiled(self, action: np.ndarray, active: np.ndarray | None):
        """:meth:`_step_one` with the compiled kernels of :mod:`softcontact_env.kernels`
        (:meth:`_run_kernel`): the same operations in the same order, so the same results
        bit for bit, without the step's Python and numpy calls."""
        a, av = self.mapper.check_one(action)
        self.controller.set_gains(*self.mapper.to_params_one(av))
        t0 = float(self.time_s[0])
        plan, lateral = self._plan_one(t0)
        phys, ctl = self.physics, self.controller
        noise = phys.noise.take(self.ticks, active)[0]
        k = self._kernel
        if self._kernel_out is None:
            T = self.ticks
            self._kernel_out = (
                np.empty((9, T)),
                np.empty((2, T)),
                np.empty(16),
                np.empty(6, dtype=bool),
            )
        rows, band, values, flags = self._kernel_out = tuple(o.copy() for o in self._kernel_out)
        obs = np.empty((1, self.task.obs_dim), dtype=np.float32)
        outs = (rows, band, values, flags, obs[0])
        ep, adm = k["ep"], k["adm"]
        ep[:] = (
            t0,
            float(self.step_count[0]),
            float(self.had_contact[0]),
            float(self.last_contact_s[0]),
            float(self.slide_start_s[0]),
            float(self.first_contact_s[0]),
            float(self.error_integral[0]),
        )
        adm[0], adm[1] = float(ctl.error_prev[0]), float(ctl.reference_m[0])
        k["adm_gains"][:] = (ctl._ckp, ctl._ckidt, ctl._ffdt)
        lp, bp = phys.control_filter, phys.probe_filter
        tail = (
            k["sensor"],
            self._delay[0],
            self._delay_pos,
            lp._buf[0, 0],
            lp._pos,
            lp._h,
            bp._x[:, 0, :],
            bp._start,
            bp._H,
            adm,
            k["adm_gains"],
            ctl.max_step,
            ep,
            k["task"],
            np.array(av),
            self.last_action[0].astype(float),
            self._tick_offsets,
            lateral[-1],
            self.task._obs_low64,
            self.task._obs_high64,
        )
        self._delay_pos, lp._pos, bp._start = self._run_kernel(plan, lateral, noise, tail, outs)
        self.time_s[0] = ep[0]
        self.step_count[0] = int(ep[1])
        self.had_contact[0] = bool(ep[2])
        self.last_contact_s[0] = ep[3]
        self.slide_start_s[0] = ep[4]
        self.first_contact_s[0] = ep[5]
        self.error_integral[0] = ep[6]
        ctl.error_prev[0], ctl.reference_m[0] = adm[0], adm[1]
        self.last_action = a
        plan.sensor_offset_n = None  # drawn inside the kernel, not kept
        one = list(values[:, None])  # (1,) views, one per value
        info = _single_info(
            one,
            flags,
            REWARD_TERMS,
            force_true_ticks=rows[0:1],
            force_ticks=rows[7:8],
            stiffness_probe_true_ticks=rows[3:4],
            stiffness_tool_true_ticks=rows[2:3],
            surface_position_ticks=plan.surface_m,
            surface_velocity_ticks=plan.surface_rate_m_s,
            tool_position_ticks=rows[5:6],
            probe_shaft_ticks=plan.probe_measured_m,
        )
        return obs, one[11], flags[0:1], flags[1:2], info

    @property
    def _kernel(self) -> dict:
        """The compiled step's constant inputs and state buffers (made on first use)."""
        k = self.__dict__.get("_kernel_args")
        if k is None:
            from softcontact_env.kernels import LAW_CODES

            s, t, tissue = self.scenario, self.scenario.task, self.physics.tissue
            sc = s.sensor
            k = self._kernel_args = {
                "law": LAW_CODES[tissue.contact_law],
                "plane": tissue._plane,
                "tau": tissue.damping_time_constant_s,
                "alpha": tissue.hunt_crossley_alpha_s_per_m,
                "n_layers": tissue._n_layers,
                "c1": float(tissue._fit[0]),
                "c2": float(tissue._fit[1]),
                "sensor": np.array(
                    [sc.bias_n, sc.noise_std_n, sc.resolution_n or 0.0, sc.saturation_n or 0.0],
                    dtype=float,
                ),
                "task": np.array(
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
                "ep": np.zeros(7),
                "adm": np.zeros(2),
                "adm_gains": np.zeros(3),
            }
        # the depth terms change with the tissue (drawn at reset by procedural scenarios)
        terms = self.physics.tissue._terms[0]
        if k.get("terms") is not terms:
            k["terms"] = terms
            # (a tissue drawn at a reset may have another number of layers)
            k["n_layers"] = self.physics.tissue._n_layers
            arr = np.array(terms, dtype=float).reshape(-1, 3)
            k["depths"], k["scales"], k["cuts"] = (np.ascontiguousarray(c) for c in arr.T)
        return k

    def _reset_robot(self, i: int, z0_m: float) -> None:
        self.z[i] = z0_m
        self.v[i] = 0.0

    def _run_kernel(self, plan: StepPlan, lateral: list[float], noise: np.ndarray, tail, outs):
        """The compiled step's kernel call: the ticks, then
        :func:`softcontact_env.kernels.finish_step` with the arguments ``tail`` and the
        outputs ``outs`` ``(rows, band, values, flags, obs)``; returns its positions. This
        default runs the ticks with :meth:`_float_ticks` (the robot's own calls)."""
        from softcontact_env.kernels import finish_step

        pos, L, T = self._delay_pos, self.latency, self.ticks
        held = self._delay[0].tolist()
        refs = [held[(pos + j) % L] for j in range(T)]
        rows = outs[0]
        rows[:7] = np.array(self._float_ticks(plan, refs, lateral)).T
        return finish_step(
            rows, float(plan.surface_m[0, -1]), plan.probe_measured_m[0], noise, *tail, *outs[1:]
        )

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

    def _ticks(self, plan: StepPlan, tr: StepTrace) -> None:
        """The step's T ticks, everything tick by tick, batched over the N environments."""
        delay = self._delay
        for k in range(self.ticks):
            # the reference computed `latency` ticks ago reaches the robot now
            u = delay[:, self._delay_pos]
            z, v, field, probe = self._robot_tick(plan, k, u)
            c = self.physics.contact(plan, k, z, v, field, probe)
            raw, lp = self.physics.sense(plan, k, self._wrist_force(plan, k, c))
            delay[:, self._delay_pos] = self.controller.tick(lp)
            self._delay_pos = (self._delay_pos + 1) % self.latency
            tr.force_true[:, k] = c.force_n
            tr.force_raw[:, k] = raw
            tr.force_filtered[:, k] = lp
            tr.stiffness_tool[:, k] = c.stiffness_rows[0]
            tr.stiffness_probe[:, k] = c.stiffness_rows[1]
            tr.indentation[:, k] = c.indentation_m
            tr.tool_position[:, k] = z
            tr.tool_velocity[:, k] = v

    def _finish_step(self, tr: StepTrace, a: np.ndarray, times: np.ndarray, plan: StepPlan):
        t = self.scenario.task
        dt = self.dt
        # sums over a step's ticks run on contiguous rows, so each environment's sum is the
        # same whatever the batch size (numpy's summation order depends on the layout)
        tr.force_true = np.ascontiguousarray(tr.force_true)
        tr.force_filtered = np.ascontiguousarray(tr.force_filtered)
        self.time_s = times[:, -1].copy()
        self.step_count += 1
        # error integral of the measured (low-passed) force, N s
        self.error_integral += (t.force_desired_n - tr.force_filtered).sum(axis=1) * dt
        # contact bookkeeping, vectorised over ticks: time of the latest contact at each tick
        contact = tr.force_true > 0.0
        prev_had = self.had_contact
        last = np.maximum.accumulate(np.where(contact, times, -np.inf), axis=1)
        last = np.maximum(last, np.where(prev_had, self.last_contact_s, -np.inf)[:, None])
        had = prev_had[:, None] | np.logical_or.accumulate(contact, axis=1)
        lost = had & ((times - last) > t.contact_loss_timeout_s)
        first_now = ~prev_had & contact.any(axis=1)
        first_time = times[np.arange(self.n_envs), np.argmax(contact, axis=1)]
        step_dt = t.step_dt_s
        # the slide starts on the first decision boundary after contact + slide_delay
        start = np.ceil((first_time + t.slide_delay_s) / step_dt - 1e-9) * step_dt
        self.slide_start_s = np.where(first_now, np.maximum(start, self.time_s), self.slide_start_s)
        self.first_contact_s = np.where(first_now, first_time, self.first_contact_s)
        self.had_contact = had[:, -1]
        self.last_contact_s = np.where(np.isfinite(last[:, -1]), last[:, -1], 0.0)
        finite = np.isfinite(tr.force_true).all(1) & np.isfinite(tr.tool_position).all(1)
        over = (tr.force_true > t.force_max_n).any(axis=1)
        unsafe = over | lost.any(axis=1) | ~finite
        terminated = unsafe
        truncated = ~terminated & (self.step_count >= t.max_episode_steps)
        scored = self.task.scored_ticks(times, self.first_contact_s)
        steps_left = (t.max_episode_steps - self.step_count).astype(float)
        terms = self.task.reward_terms(tr, a, self.last_action, unsafe, scored, steps_left)
        reward = sum(terms.values())
        obs = self.task.observe(tr, self.error_integral, a)
        self.last_action = a
        info = {
            "force": tr.force_raw[:, -1],
            "force_filtered": tr.force_filtered[:, -1],
            "force_true": tr.force_true[:, -1],
            "force_desired": np.full(self.n_envs, t.force_desired_n),
            "stiffness_tool_true": tr.stiffness_tool[:, -1],
            "stiffness_probe_true": tr.stiffness_probe[:, -1],
            "surface_position": tr.surface_position[:, -1],
            "indentation": tr.indentation[:, -1],
            "tool_position": tr.tool_position[:, -1],
            "lateral_position": tr.lateral_position[:, -1],
            "time": self.time_s.copy(),
            "in_contact": tr.force_true[:, -1] > 0,
            "unsafe": unsafe,
            "unsafe_overforce": over,
            "unsafe_contact_loss": lost.any(axis=1),
            "unsafe_nonfinite": ~finite,
            "force_true_ticks": tr.force_true,
            "force_ticks": tr.force_raw,
            "stiffness_probe_true_ticks": tr.stiffness_probe,
            "stiffness_tool_true_ticks": tr.stiffness_tool,
            "surface_position_ticks": tr.surface_position,
            "surface_velocity_ticks": plan.surface_rate_m_s,
            "probe_shaft_ticks": plan.probe_measured_m,
            "tool_position_ticks": tr.tool_position,
        }
        for name, value in terms.items():
            info[f"reward_{name}"] = value
        return obs, reward, terminated, truncated, info
