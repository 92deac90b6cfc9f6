"""The force-tracking step that both backends share, and its batched loop (the reference).

:class:`Backend` holds everything both simulations share -- the physics core, the admittance
controller, the action mapping, the episode bookkeeping, observation and reward -- and runs a
step as T ticks of::

    robot follows the delayed reference  ->  contact forces  ->  sensor + filters
        ->  admittance law  ->  new reference into the latency line

Subclasses supply only the robot: :class:`~softcontact_env.backends.reduced.ReducedBackend`
(a 2nd-order lag along the normal, N environments at once) and the PyBullet arm
(:mod:`softcontact_env.backends.pybullet`, N = 1).

A step runs on one of the paths of :mod:`softcontact_env.backends.paths`, chosen once at
construction (``step_path``, :func:`~softcontact_env.backends.paths.choose_step_path`), all
giving the same numbers bit for bit: this module's batched loop (``"reference"``:
:meth:`Backend._ticks`, :meth:`Backend._finish_step`), the plain-float step (``"float"``,
:mod:`softcontact_env.backends.float_step`) and the compiled step (``"compiled"``,
:mod:`softcontact_env.backends.compiled`), which :class:`Backend` takes from its two mixins.
"""

from __future__ import annotations

import numpy as np

from softcontact_env.backends.compiled import CompiledStep
from softcontact_env.backends.float_step import FloatStep
from softcontact_env.backends.paths import STEP_PATHS, choose_step_path, compiled_unusable
from softcontact_env.config import ScenarioConfig
from softcontact_env.physics.contact import ContactPhysics, ContactState, StepPlan
from softcontact_env.physics.scenarios import draw_tissue
from softcontact_env.physics.sensing import EcgChannel, ImagingChannel
from softcontact_env.task import (
    ActionMapper,
    AdmittanceController,
    ForceTrackingTask,
    StepTrace,
)

__all__ = ["Backend", "STEP_PATHS", "choose_step_path", "compiled_unusable"]


class Backend(CompiledStep, FloatStep):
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
        # the optional sensing channels, read after each step (their noises drawn at reset)
        horizon = t.episode_s + 1.0
        sensor = scenario.sensor
        self.imaging = (
            None if sensor.imaging is None else ImagingChannel(sensor.imaging, self.n_envs, horizon)
        )
        self.ecg = None if sensor.ecg is None else EcgChannel(sensor.ecg, self.n_envs, horizon)
        for channel in (self.imaging, self.ecg):
            if channel is not None:
                self.task.extend(channel.NAMES, channel.bounds(scenario.motion))
        #: the two-pass protocol (``task.passes``): the observation's ``pass`` (1 or 2, the
        #: pass the coming step runs in) after the channels
        self.passes = t.passes
        if self.passes == 2:
            self.task.extend(("pass",), np.array([2.0]))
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
        # two passes: pass 2's start (s; inf until the first contact fixes it), its slide's
        # start (s) and the step at which the episode is truncated
        self.pass2_start_s = np.full(n, np.inf)
        self.slide2_start_s = np.full(n, np.inf)
        self.end_step = np.full(n, t.max_episode_steps, dtype=np.int64)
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
        """Put environment ``i``'s robot at rest with its tool face at ``z0_m`` (m)."""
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
        if self.passes == 2:
            self.pass2_start_s[i] = np.inf
            self.slide2_start_s[i] = np.inf
            # never touched by duration_s: the episode ends there, as a single pass does
            t = self.scenario.task
            self.end_step[i] = int(round(t.duration_s / t.step_dt_s))
        obs = self.task.initial_observation(1, self.last_action[i : i + 1])[0]
        if self.task.obs_dim == self.task.core_dim:
            return obs
        if self.imaging is not None:
            self.imaging.reset(i, rng)
        if self.ecg is not None:
            self.ecg.reset(i, rng, self.physics.motion, motion)
        return np.concatenate([obs, self._read_channels()[i]])

    def _read_channels(self) -> np.ndarray:
        """The observation's components after the core ones at every environment's time
        (N, obs_dim - core_dim), float32, in their order: the sensing channels' readings,
        then (two passes) the pass the coming step runs in."""
        parts = []
        if self.imaging is not None:
            parts.append(self.imaging.read(self.time_s, self.physics.motion, self._lateral_xy))
        if self.ecg is not None:
            parts.append(self.ecg.read(self.time_s))
        if self.passes == 2:
            parts.append(self.current_pass(self.time_s)[:, None].astype(float))
        return self.task.clip_extra(np.concatenate(parts, axis=1))

    def current_pass(self, time_s: np.ndarray) -> np.ndarray:
        """The pass (1 or 2, int) that runs after ``time_s`` (N,), s: 2 from pass 2's start
        (a decision boundary) on; always 1 with ``task.passes: 1``."""
        return np.where(time_s >= self.pass2_start_s - 0.5 * self.dt, 2, 1)

    def _lateral_xy(self, time_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The tool's lateral position (m) at ``time_s`` (N, ...)."""
        s = self.lateral_distance(time_s)
        return self._path_start[0] + self._path_dir[0] * s, self._path_start[1] + self._path_dir[
            1
        ] * s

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
        if self.passes == 2:
            info["pass"] = np.ones(n, dtype=np.int64)
        return {k: v.copy() for k, v in info.items()}

    def lateral_distance(self, time_s: np.ndarray) -> np.ndarray:
        """Distance along the path at ``time_s`` (N, ...), m: still until the slide starts.

        Two passes (``task.passes: 2``): pass 1 slides to the path's end at ``v_1`` and back
        at ``v_r``, then pass 2 holds at the start until its slide starts, ``t_2``, and slides
        at ``v``::

            s(t) = clip(min(v_1 tau, L) - v_r max(tau - L / v_1, 0), 0, L),  tau = max(t - t_1, 0)
            s(t) = min(v max(t - t_2, 0), L)                      (from pass 2's start on)
        """
        t = self.scenario.task
        v = t.slide_speed_m_s
        idx = (slice(None),) + (None,) * (np.ndim(time_s) - 1)
        moving = np.clip(time_s - self.slide_start_s[idx], 0.0, None)
        if self.passes == 1:
            return np.minimum(v * moving, self.path_length_m)
        length, v1, vr = self.path_length_m, t.first_pass_speed, t.return_speed_m_s
        out = np.minimum(v1 * moving, length) - vr * np.maximum(moving - length / v1, 0.0)
        first = np.clip(out, 0.0, length)
        second = np.minimum(v * np.clip(time_s - self.slide2_start_s[idx], 0.0, None), length)
        return np.where(time_s >= self.pass2_start_s[idx] - 0.5 * self.dt, second, first)

    def lateral_distance_env(self, i: int, time_s: np.ndarray) -> np.ndarray:
        """:meth:`lateral_distance` of environment ``i`` alone at ``time_s`` (any shape), m."""
        times = np.asarray(time_s, dtype=float)
        full = np.zeros((self.n_envs,) + times.shape)
        full[i] = times
        return self.lateral_distance(full)[i]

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
        out = self._step_core(action, active)
        if self.task.obs_dim == self.task.core_dim:
            return out
        obs, reward, terminated, truncated, info = out
        if self.passes == 2:
            # the pass the step ran in (its ticks all lie in one: pass 2 starts on a boundary)
            info["pass"] = self.current_pass(self.time_s - self.ticks * self.dt)
        return (
            np.concatenate([obs, self._read_channels()], axis=1),
            reward,
            terminated,
            truncated,
            info,
        )

    def _step_core(
        self, action: np.ndarray, active: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict]:
        """:meth:`step` without the sensing channels: the observation's core components."""
        path = self.step_path
        # (at most 128 depth terms for the compiled step: numpy's pairwise sums are
        # reproduced up to 128; checked every step, since a reset may bring another tissue
        # than the one checked at construction; more run the float step or the batched loop)
        if path == "compiled" and self.physics.tissue._depths.shape[1] <= 128:
            return self._step_compiled(action, active)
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

    def _plan_passes(self, first_now: np.ndarray) -> None:
        """Fix pass 2's start for the environments that touched first in this step: pass 1
        ends when the slide back reaches the path's start, ``t_1 + L / v_1 + L / v_r``;
        pass 2 starts on the next decision boundary, holds ``slide_delay_s`` (rounded up to
        a boundary) and slides; the episode ends ``duration_s`` after pass 2's start."""
        t = self.scenario.task
        h = t.step_dt_s
        back = self.slide_start_s + t.first_pass_s
        start = np.ceil(back / h - 1e-9) * h
        hold = t.second_pass_hold_s
        self.pass2_start_s = np.where(first_now, start, self.pass2_start_s)
        self.slide2_start_s = np.where(first_now, start + hold, self.slide2_start_s)
        end = np.rint(np.where(first_now, start + t.duration_s, 0.0) / h).astype(np.int64)
        self.end_step = np.where(first_now, end, self.end_step)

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
        if self.passes == 2 and first_now.any():
            self._plan_passes(first_now)
        self.had_contact = had[:, -1]
        self.last_contact_s = np.where(np.isfinite(last[:, -1]), last[:, -1], 0.0)
        finite = np.isfinite(tr.force_true).all(1) & np.isfinite(tr.tool_position).all(1)
        over = (tr.force_true > t.force_max_n).any(axis=1)
        unsafe = over | lost.any(axis=1) | ~finite
        terminated = unsafe
        if self.passes == 1:
            truncated = ~terminated & (self.step_count >= t.max_episode_steps)
            scored = self.task.scored_ticks(times, self.first_contact_s)
            steps_left = (t.max_episode_steps - self.step_count).astype(float)
            terms = self.task.reward_terms(tr, a, self.last_action, unsafe, scored, steps_left)
        else:
            truncated = ~terminated & (self.step_count >= self.end_step)
            # pass 2 is scored as a single pass whose first contact is pass 2's first tick
            # (as metrics.force_metrics does on pass 2's trace); of pass 1 only the approach
            # (before first contact) and the unsafe term count
            first_tick = self.pass2_start_s + dt
            scored = self.task.scored_ticks(times, self.first_contact_s, first_tick)
            steps_left = (self.end_step - self.step_count).astype(float)
            terms = self.task.reward_terms(tr, a, self.last_action, unsafe, scored, steps_left)
            second = times[:, 0] > self.pass2_start_s - 0.5 * dt
            terms["overshoot"] = np.where(second, terms["overshoot"], 0.0)
            terms["action_rate"] = np.where(second, terms["action_rate"], 0.0)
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
