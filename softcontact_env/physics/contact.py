"""The engine-agnostic physics of one step, shared by both backends.

:class:`ContactPhysics` owns the tissue, surface motion, probe, force sensor, noise and the two
FIR filters for a batch of N environments, and exposes the three things a backend's 1 kHz
loop does with them:

* :meth:`ContactPhysics.prepare` -- once per step, everything that does not depend on the
  loop: surface position and velocity, probe command, and the tissue field along the tool's
  lateral path for all T ticks (one vectorised evaluation instead of T);
  :meth:`ContactPhysics.prepare_ahead` the same for the coming K steps of one environment;
* :meth:`ContactPhysics.contact` -- the tool and probe contact forces and local stiffnesses at
  the current normal position of the tool face (:meth:`ContactPhysics.contact_at`: the same
  for one environment in plain floats);
* :meth:`ContactPhysics.sense` -- the sensor reading and the low-passed control channel
  (:meth:`ContactPhysics.sense_block`: the same for a whole step at once);
* :meth:`ContactPhysics.probe_channel` -- once per step, the band-passed probe displacement and
  force of the step's ticks (nothing inside the step feeds back on them).

Geometry along the surface normal (+z out of the tissue; SI units): the surface rest height is
0 and it moves as ``z_s(t)``; the tool face is at height ``z``; the probe tip protrudes ``p(t)``
beyond the face. Indentations: tool ``d_t = z_s - z``, probe ``d_p = z_s - z + p``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from softcontact_env.config import ScenarioConfig
from softcontact_env.physics.filters import BlockFIR, StreamingFIR, bandpass_taps, lowpass_taps
from softcontact_env.physics.motion import SurfaceMotion
from softcontact_env.physics.probe import ProbeExcitation
from softcontact_env.physics.sensor import ForceSensor, NoiseStream
from softcontact_env.physics.tissue import FLOAT_OPS, FieldSample, Tissue

__all__ = ["ContactPhysics", "StepPlan", "ContactState"]


@dataclass
class StepPlan:
    """What is known at the start of a step, each (N, T)."""

    time_s: np.ndarray
    surface_m: np.ndarray
    surface_rate_m_s: np.ndarray
    probe_m: np.ndarray
    probe_rate_m_s: np.ndarray
    probe_inertia_n: np.ndarray  # m_p p'': the force that accelerates the probe slide
    probe_measured_m: np.ndarray
    field: FieldSample
    sensor_offset_n: np.ndarray  # bias + noise of the sensor at each tick
    indentor_offset_m: np.ndarray  # (2, N, T): 0 for the tool, the protrusion p for the probe
    indentor_rate_m_s: np.ndarray  # (2, N, T): surface rate (+ p' for the probe)


class ContactState:
    """Contact at one tick: rows tool, probe of ``force_n_rows`` (N) and
    ``stiffness_rows`` (N/m), each (2, N); their sum ``force_n`` (N) and the tool's
    ``indentation_m`` (m), each (N,)."""

    __slots__ = ("force_n_rows", "stiffness_rows", "force_n", "indentation_m")

    def __init__(
        self, force_rows: np.ndarray, stiffness_rows: np.ndarray, indentation_m: np.ndarray
    ):
        self.force_n_rows = force_rows
        self.stiffness_rows = stiffness_rows
        self.force_n = force_rows[0] + force_rows[1]
        self.indentation_m = indentation_m

    @property
    def force_tool_n(self) -> np.ndarray:
        return self.force_n_rows[0]

    @property
    def force_probe_n(self) -> np.ndarray:
        return self.force_n_rows[1]

    @property
    def stiffness_tool_n_per_m(self) -> np.ndarray:
        return self.stiffness_rows[0]

    @property
    def stiffness_probe_n_per_m(self) -> np.ndarray:
        return self.stiffness_rows[1]


def _tick_major(a: np.ndarray) -> np.ndarray:
    """``a`` (N, T) as an (N, T) view of (T, N) storage: column ``[:, k]`` is contiguous."""
    return np.ascontiguousarray(a.T).T


class ContactPhysics:
    """Tissue + probe + sensor + filters for N environments (see the module docstring)."""

    def __init__(self, scenario: ScenarioConfig, n_envs: int, rngs=None, batch_exact: bool = True):
        self.scenario = scenario
        self.n_envs = n_envs
        fs = 1.0 / scenario.task.dt_s
        self.tissue = Tissue([scenario.tissue] * n_envs)
        # each reset draws its environment's motion (jitter, beat-to-beat schedules over the
        # episode, plus a second of margin); until then the nominal one
        self.motion = SurfaceMotion(
            [scenario.motion] * n_envs, horizon_s=scenario.task.episode_s + 1.0, nominal=True
        )
        self.probe = ProbeExcitation(scenario.probe)
        self.sensor = ForceSensor(scenario.sensor)
        f = scenario.filters
        # the probe channel feeds nothing inside a step: filtered a step at a time
        self.probe_filter = BlockFIR(
            bandpass_taps(f.probe_numtaps, f.probe_band_hz, fs),
            n_envs,
            channels=2,
            block=scenario.task.decision_ticks,
            fs_hz=fs,
            # fixed row chunks make a batch equal N single environments bit for bit
            chunk=BlockFIR.CHUNK if batch_exact else None,
        )
        self.control_filter = StreamingFIR(
            lowpass_taps(f.control_numtaps, f.control_cutoff_hz, fs), n_envs, channels=1, fs_hz=fs
        )
        if rngs is None:
            rngs = [np.random.default_rng(i) for i in range(n_envs)]
        self.noise = NoiseStream(rngs, block=max(1000, scenario.task.decision_ticks))
        self.tool_radius_m = scenario.tool.radius_m
        self.probe_radius_m = scenario.probe.radius_m
        # tool and probe are evaluated as one (2, N) batch of indentors
        self._radii = np.array([[self.tool_radius_m], [self.probe_radius_m]])
        self._depth2 = np.zeros((2, n_envs))
        # -m_p w^2: the wrist feels m_p p'' = -m_p w^2 (p - p0) of the probe's inertia
        self._probe_inertia = (
            -scenario.probe.mass_kg * (2 * np.pi * scenario.probe.frequency_hz) ** 2
        )
        self._rate2 = np.zeros((2, n_envs))
        #: times of a step's ticks after its start, s
        self._offsets_s = scenario.task.dt_s * np.arange(1, scenario.task.decision_ticks + 1)

    def reset(self, i: int, rng: np.random.Generator, tissue=None, motion=None) -> None:
        """Reset environment ``i``: new tissue/motion if given, filters at rest, noise from ``rng``."""
        if tissue is not None:
            self.tissue.set_config(i, tissue)
        self.motion.set_config(i, motion if motion is not None else self.scenario.motion, rng)
        self.noise.reset(i, rng)
        p0 = self.probe.measure(self.probe.command(np.zeros(1))[0])[0]
        self.probe_filter.reset(np.array([p0, 0.0]), env=i)
        self.control_filter.reset(np.array([0.0]), env=i)

    def prepare(
        self,
        start_s: np.ndarray,
        x_m: np.ndarray,
        y_m: np.ndarray,
        active: np.ndarray | None = None,
        sensor_offset: bool = True,
    ) -> StepPlan:
        """The step's loop-independent signals for the ticks after ``start_s`` (N,), s, at
        the tool's lateral positions ``x_m``, ``y_m`` (N, T). ``sensor_offset=False`` leaves
        ``sensor_offset_n`` None and the noise streams untouched (a caller that draws the
        step's noise itself: the compiled step)."""
        time_s = start_s[:, None] + self._offsets_s[None, :]
        # the surface moves with the motion's spatial shape at the tool's lateral position
        zs, vs = self.motion.evaluate(time_s, x_m, y_m)
        p, pr = self.probe.command_block(start_s, self._offsets_s)
        t = time_s.shape[1]
        # everything the 1 kHz loop reads is stored tick-major, so that tick k's column is
        # contiguous; the fields are (N, T) (or (2, N, T)) views of that storage
        indentor = np.zeros((t, 2, self.n_envs))
        indentor[:, 1] = p.T
        rate = np.empty((t, 2, self.n_envs))
        rate[:, 0] = vs.T
        rate[:, 1] = (vs + pr).T
        field = self.tissue.field(x_m, y_m)
        field = FieldSample(
            _tick_major(field.modulus_pa),
            np.ascontiguousarray(field.depth_gain_pa.transpose(1, 0, 2)).transpose(1, 0, 2),
        )
        return StepPlan(
            time_s=time_s,
            surface_m=_tick_major(zs),
            surface_rate_m_s=_tick_major(vs),
            probe_m=p,
            probe_rate_m_s=pr,
            # p'' = -w^2 (p - p0) for the sinusoidal command
            probe_inertia_n=_tick_major(
                self._probe_inertia * (p - self.scenario.probe.protrusion_m)
            ),
            probe_measured_m=_tick_major(self.probe.measure(p)),
            field=field,
            sensor_offset_n=(
                _tick_major(self.sensor.offset(self.noise.take(t, active)))
                if sensor_offset
                else None
            ),
            indentor_offset_m=indentor.transpose(1, 2, 0),
            indentor_rate_m_s=rate.transpose(1, 2, 0),
        )

    def prepare_ahead(self, starts_s: np.ndarray, x_m: np.ndarray, y_m: np.ndarray) -> list:
        """:meth:`prepare` of the one environment (N = 1) for K consecutive steps at once,
        starting at ``starts_s`` (K,), s, at lateral positions ``x_m``, ``y_m`` (K, T): the
        same signals element for element from one evaluation of each (at N = 1 their cost
        is per numpy call, not per element). Returns K plans whose ``sensor_offset_n`` is
        None: it draws noise, which :meth:`draw_sensor_offset` does when the step runs."""
        steps, t = x_m.shape
        time_s = starts_s[:, None] + self._offsets_s[None, :]
        # the surface moves with the motion's spatial shape at the tool's lateral position
        zs, vs = (
            a.reshape(steps, t)
            for a in self.motion.evaluate(
                time_s.reshape(1, -1), x_m.reshape(1, -1), y_m.reshape(1, -1)
            )
        )
        p, pr = self.probe.command_block(starts_s, self._offsets_s)
        # p'' = -w^2 (p - p0) for the sinusoidal command
        inertia = self._probe_inertia * (p - self.scenario.probe.protrusion_m)
        measured = self.probe.measure(p)
        indentor = np.zeros((steps, 2, 1, t))
        indentor[:, 1, 0] = p
        rate = np.empty((steps, 2, 1, t))
        rate[:, 0, 0] = vs
        rate[:, 1, 0] = vs + pr
        field = self.tissue.field(x_m.reshape(1, -1), y_m.reshape(1, -1))
        modulus = field.modulus_pa.reshape(steps, t)
        gains = field.depth_gain_pa.reshape(steps, t, -1)
        return [
            StepPlan(
                time_s=time_s[j : j + 1],
                surface_m=zs[j : j + 1],
                surface_rate_m_s=vs[j : j + 1],
                probe_m=p[j : j + 1],
                probe_rate_m_s=pr[j : j + 1],
                probe_inertia_n=inertia[j : j + 1],
                probe_measured_m=measured[j : j + 1].copy(),  # the PyBullet loop writes it
                field=FieldSample(modulus[j : j + 1], gains[j : j + 1]),
                sensor_offset_n=None,
                indentor_offset_m=indentor[j],
                indentor_rate_m_s=rate[j],
            )
            for j in range(steps)
        ]

    def draw_sensor_offset(self, plan: StepPlan, active: np.ndarray | None = None) -> StepPlan:
        """Fill a :meth:`prepare_ahead` plan's sensor offsets (bias + noise) as
        :meth:`prepare` does, drawing the step's noise now."""
        t = plan.surface_m.shape[1]
        plan.sensor_offset_n = self.sensor.offset(self.noise.take(t, active))
        return plan

    def contact(
        self,
        plan: StepPlan,
        k: int,
        z_m: np.ndarray,
        v_m_s: np.ndarray,
        field: FieldSample | None = None,
        probe: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> ContactState:
        """Contact forces at tick ``k`` of the plan for tool-face height ``z_m`` and velocity
        ``v_m_s`` (N,). ``field`` overrides the planned field (e.g. at a measured position),
        ``probe`` the commanded protrusion and its rate (e.g. by the measured ones), m, m/s."""
        sample = plan.field.at(k) if field is None else field
        # d_t = z_s - z ;  d_p = d_t + p  (rows: tool, probe)
        d_tool = plan.surface_m[:, k] - z_m
        if probe is None:
            depth = d_tool + plan.indentor_offset_m[:, :, k]
            rate = plan.indentor_rate_m_s[:, :, k] - v_m_s
        else:  # the measured protrusion and its rate (PyBullet's probe slide)
            p, pr = probe
            depth, rate = self._depth2, self._rate2
            depth[0] = d_tool
            depth[1] = d_tool + p
            rate[0] = plan.surface_rate_m_s[:, k] - v_m_s
            rate[1] = rate[0] + pr
        f, stiff = self.tissue.force(depth, rate, self._radii, sample)
        return ContactState(f, stiff, d_tool)

    def contact_at(
        self,
        env: int,
        surface_m: float,
        surface_rate_m_s: float,
        z_m: float,
        v_m_s: float,
        probe_m: float,
        probe_rate_m_s: float,
        modulus_pa: float,
        depth_gain_pa: np.ndarray | None = None,
        probe_surface_rate_m_s: float | None = None,
    ) -> tuple[float, float, float, float, float]:
        """:meth:`contact` for one environment at one tick, in plain floats (a loop over one
        environment, where numpy calls on 1-element arrays would cost more than the
        arithmetic): surface height and rate, tool-face height and velocity, protrusion and
        its rate, surface modulus (Pa) and depth gains ((Q,) Pa, or None).

        ``probe_surface_rate_m_s``: the commanded probe's ``z_s' + p'`` of the plan
        (``indentor_rate_m_s[1]``), m/s; given, the probe's rate is ``(z_s' + p') - z'`` in
        the rounding order of :meth:`contact` without ``probe`` (the reduced robot), else
        ``(z_s' - z') + p'`` as with a measured probe (``probe_rate_m_s`` is then unused).

        Returns ``(F_tool, F_probe, K_tool, K_probe, d_tool)`` in N, N/m and m, equal bit for
        bit to :meth:`contact`'s."""
        # d_t = z_s - z ;  d_p = d_t + p  (as in contact())
        d_tool = surface_m - z_m
        d_probe = d_tool + probe_m
        r_tool = surface_rate_m_s - v_m_s
        if probe_surface_rate_m_s is None:
            r_probe = r_tool + probe_rate_m_s
        else:
            r_probe = probe_surface_rate_m_s - v_m_s
        law, tissue, ops = self.tissue.law, self.tissue, FLOAT_OPS
        if depth_gain_pa is None:
            f_t, k_t = law(d_tool, r_tool, self.tool_radius_m, modulus_pa, None, ops)
            f_p, k_p = law(d_probe, r_probe, self.probe_radius_m, modulus_pa, None, ops)
        else:
            e, de = tissue.modulus_at(env, modulus_pa, depth_gain_pa, d_tool, self.tool_radius_m)
            f_t, k_t = law(d_tool, r_tool, self.tool_radius_m, e, de, ops)
            e, de = tissue.modulus_at(env, modulus_pa, depth_gain_pa, d_probe, self.probe_radius_m)
            f_p, k_p = law(d_probe, r_probe, self.probe_radius_m, e, de, ops)
        return f_t, f_p, k_t, k_p, d_tool

    def sense(self, plan: StepPlan, k: int, force_n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Sensor reading for the force the wrist feels, ``force_n`` (N,); returns
        ``(raw, low-passed)`` readings (N)."""
        raw = self.sensor.measure(force_n, offset_n=plan.sensor_offset_n[:, k])
        return raw, self.control_filter.step(raw[None])[0]

    def sense_block(self, plan: StepPlan, force_n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`sense` for all the step's ticks at once, ``force_n`` (N, T), N: for a loop
        in which nothing reads the readings before the step ends; returns ``(raw,
        low-passed)`` (N, T)."""
        raw = self.sensor.measure(force_n, offset_n=plan.sensor_offset_n)
        return raw, self.control_filter.run_block(raw[None])[0]

    def probe_channel(self, plan: StepPlan, raw_n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Band-passed probe displacement (m) and sensor force (N) for the step's ticks, from
        the step's raw readings ``raw_n`` (N, T); each (N, T)."""
        y = self.probe_filter.run(np.stack((plan.probe_measured_m, raw_n)))
        return y[0], y[1]
