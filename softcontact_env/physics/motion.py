"""Surface motion along the average normal, ``z_s(t)``, and its exact derivative.

Each environment's motion is a sum of M sinusoids ``z_s(t) = sum_m A_m sin(2 pi f_m t + phi_m)``
(m, Hz, rad), so both the paper's 0.5 Hz pulsation and a physiological signal (heartbeat with
harmonics plus respiration) are exact and cheap to evaluate for a whole step at once.

Spatial shape (``motion.mode_shape``): ``uniform`` moves the whole surface as a rigid plate;
``membrane`` multiplies the motion by the first mode ``phi(x, y)`` of a clamped membrane
(rectangular: ``cos(pi dx / L_x) cos(pi dy / L_y)``; circular: ``J0(j_01 rho / R_m)``; both 1
at the centre and 0 on the rim and outside), so the amplitude under the tool depends on where
it is. With ``wave_speed_m_s = c > 0`` each sinusoid travels along +x,
``sin(w (t - (x - x_c) / c) + phi)``.

Beat-to-beat variability (``MotionConfig.beat_to_beat``: RR-interval variability, respiratory
sinus arrhythmia, ectopic beats, breath-to-breath depth and duration) replaces ``2 pi f_m t`` of
the heartbeat's and the breath's sinusoids by phases that rise by ``2 pi`` per beat (breath),
drawn at every reset (:mod:`softcontact_env.physics.heartbeat`): ``A_k sin(k psi_c(t) +
phi_k)`` and ``d_b A_r sin(psi_r(t))``. The velocity returned is ``dz_s/dt`` at a fixed lateral
position (the convective term of a sliding tool, ``grad(z_s) . v_xy``, is not included: with
the shipped 10 mm/s slides and 1 mm amplitude over 0.1 m it is under a tenth of ``dz_s/dt``).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.special import j0

from softcontact_env.config import MotionConfig
from softcontact_env.physics.heartbeat import BeatSchedule, beat_schedule

__all__ = ["SurfaceMotion", "motion_components", "motion_schedule", "mode_shape"]

TWO_PI = 2.0 * np.pi
#: first zero of the Bessel function J0 (the clamped circular membrane's first mode)
J0_FIRST_ZERO = 2.404825557695773
_UNIFORM, _RECTANGLE, _CIRCLE = 0, 1, 2
#: the schedule's horizon (s) when the caller gives none; past it the phases go on at their
#: last rates
HORIZON_DEFAULT_S = 60.0


def _shape_code(cfg: MotionConfig) -> int:
    if cfg.mode_shape == "uniform":
        return _UNIFORM
    return _RECTANGLE if cfg.membrane_shape == "rectangle" else _CIRCLE


def mode_shape(cfg: MotionConfig, x_m: np.ndarray, y_m: np.ndarray) -> np.ndarray:
    """The motion's spatial shape ``phi(x, y)`` (dimensionless, 1 at the membrane centre) of
    one configuration at lateral positions ``x_m``, ``y_m`` (m, any shape)."""
    code = np.array([_shape_code(cfg)])
    center = np.array([cfg.membrane_center_m], dtype=float)
    size = np.array([cfg.membrane_size_m], dtype=float)
    x, y = np.broadcast_arrays(np.asarray(x_m, dtype=float), np.asarray(y_m, dtype=float))
    return _shape(code, center, size, x[None], y[None])[0]


def _shape(code, center, size, x, y) -> np.ndarray:
    """``phi`` of N environments (codes, centres, sizes (N,), (N, 2), (N, 2)) at (N, ...)."""
    idx = (slice(None),) + (None,) * (x.ndim - 1)
    dx = x - center[:, 0][idx]
    dy = y - center[:, 1][idx]
    lx, ly = size[:, 0][idx], size[:, 1][idx]
    kind = code[idx]
    # rectangle: cos(pi dx / L_x) cos(pi dy / L_y) inside |dx| < L_x / 2, |dy| < L_y / 2
    inside = (np.abs(dx) < lx / 2) & (np.abs(dy) < ly / 2)
    rect = np.where(inside, np.cos(np.pi * dx / lx) * np.cos(np.pi * dy / ly), 0.0)
    phi = np.where(kind == _RECTANGLE, rect, 1.0)
    if (code == _CIRCLE).any():
        # circle: J0(j01 rho / R_m) inside rho < R_m = L_x / 2
        rho = np.hypot(dx, dy) / (lx / 2)
        circ = np.where(rho < 1.0, j0(J0_FIRST_ZERO * np.minimum(rho, 1.0)), 0.0)
        phi = np.where(kind == _CIRCLE, circ, phi)
    return phi


def motion_components(
    cfg: MotionConfig, rng: np.random.Generator | None = None, nominal: bool = False
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Amplitudes (m), frequencies (Hz) and phases (rad) of the sinusoids of one motion.

    With ``rate_jitter`` or ``amplitude_jitter`` set, rates and amplitudes are scaled by
    ``1 + U(-j, j)`` and phases drawn uniformly from ``rng`` (required then, unless
    ``nominal``: the undrawn rates, amplitudes and zero phases, a placeholder until a reset
    draws the motion). With beat-to-beat variability the breath's phase is 0: its start is
    drawn with its schedule (:func:`motion_schedule`).
    """
    if cfg.kind == "static":
        amp, freq = [], []
    elif cfg.kind == "sinusoid":
        amp, freq = [cfg.amplitude_m], [cfg.frequency_hz]
    else:
        amp = [cfg.cardiac_amplitude_m] + [
            cfg.cardiac_amplitude_m * h for h in cfg.cardiac_harmonics
        ]
        freq = [cfg.cardiac_rate_hz * (k + 1) for k in range(1 + len(cfg.cardiac_harmonics))]
        amp.append(cfg.respiration_amplitude_m)
        freq.append(cfg.respiration_rate_hz)
    amp = np.asarray(amp, dtype=float)
    freq = np.asarray(freq, dtype=float)
    phase = np.zeros_like(amp)
    if (cfg.rate_jitter or cfg.amplitude_jitter) and amp.size and not nominal:
        if rng is None:
            raise ValueError("rng=None: a motion with jitter needs a numpy Generator")
        n_cardiac = amp.size - 1 if cfg.kind == "physiological" else amp.size
        # one rate factor for the heartbeat (harmonics stay harmonics), one for respiration
        rate = 1.0 + rng.uniform(-cfg.rate_jitter, cfg.rate_jitter, size=2)
        gain = 1.0 + rng.uniform(-cfg.amplitude_jitter, cfg.amplitude_jitter, size=2)
        freq[:n_cardiac] *= rate[0]
        amp[:n_cardiac] *= gain[0]
        freq[n_cardiac:] *= rate[1]
        amp[n_cardiac:] *= gain[1]
        phase = rng.uniform(0.0, TWO_PI, size=amp.size)
        if cfg.beat_to_beat:
            # a depth changes where sin(psi_r) = 0: the breath has no phase of its own
            phase[-1] = 0.0
    return amp, freq, phase


def motion_schedule(
    cfg: MotionConfig,
    freq_hz: np.ndarray,
    rng: np.random.Generator | None,
    horizon_s: float = HORIZON_DEFAULT_S,
) -> BeatSchedule | None:
    """The beat and breath knots of one motion with beat-to-beat variability (None without),
    drawn from ``rng`` around the rates ``freq_hz`` of :func:`motion_components` (their first
    is the heart rate, their last the breathing rate, Hz)."""
    if not cfg.beat_to_beat:
        return None
    if rng is None:
        raise ValueError("rng=None: a motion with beat-to-beat variability needs a numpy Generator")
    return beat_schedule(
        rng,
        float(freq_hz[0]),
        float(freq_hz[-1]),
        horizon_s,
        rr_sd_fraction=cfg.rr_sd_fraction,
        rr_lf_hf_ratio=cfg.rr_lf_hf_ratio,
        rr_lf_hz=cfg.rr_lf_hz,
        rr_lf_width_hz=cfg.rr_lf_width_hz,
        ectopic_rate_per_min=cfg.ectopic_rate_per_min,
        ectopic_prematurity=cfg.ectopic_prematurity,
        respiration_interval_sd_fraction=cfg.respiration_interval_sd_fraction,
        respiration_depth_sd_fraction=cfg.respiration_depth_sd_fraction,
    )


def _padded(knots: np.ndarray, size: int) -> np.ndarray:
    """``knots`` extended to ``size`` by repeating its last interval."""
    if knots.size >= size:
        return knots
    step = knots[-1] - knots[-2]
    return np.concatenate([knots, knots[-1] + step * np.arange(1, size - knots.size + 1)])


def _phases(knots: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`~softcontact_env.physics.heartbeat.phase_at` of W rows at once: knots (W, B),
    times (W, P); the phase (rad) and its rate (rad/s), (W, P) each, and the interval index."""
    w, b = knots.shape
    first = knots[:, :1]
    span = knots[:, -1:] - first
    # one searchsorted over all rows: row r's knots shifted to [r S, r S + span_r]
    stride = float(span.max()) + 1.0
    shift = stride * np.arange(w)[:, None]
    flat = (knots - first + shift).ravel()
    query = np.clip(t - first, 0.0, span) + shift
    idx = np.searchsorted(flat, query.ravel(), side="right").reshape(t.shape) - 1
    idx = np.clip(idx - b * np.arange(w)[:, None], 0, b - 2)
    start = np.take_along_axis(knots, idx, 1)
    interval = np.take_along_axis(knots, idx + 1, 1) - start
    # psi = 2 pi (b + (t - tau_b) / (tau_{b+1} - tau_b)),  psi' = 2 pi / (tau_{b+1} - tau_b)
    return TWO_PI * (idx + (t - start) / interval), TWO_PI / interval, idx


class SurfaceMotion:
    """A batch of surface motions, one per environment.

    Parameters
    ----------
    configs : sequence of MotionConfig
        One per environment.
    rngs : sequence of numpy Generator, optional
        One per environment; needed when a config has jitter or beat-to-beat variability,
        unless ``nominal``.
    horizon_s : float
        How long (s) the beat-to-beat schedules drawn by this object cover; past it each
        phase goes on at its last rate. Default 60 s.
    nominal : bool
        Without generators, hold each config's undrawn motion (nominal rates and amplitudes,
        zero phases, no beat-to-beat variability) until :meth:`set_config` draws it: what a
        simulator holds between its construction and its first reset.
    """

    #: the per-environment arrays (rows) that :meth:`evaluate_env` views
    _ROWS = (
        "amplitude_m",
        "frequency_hz",
        "phase_rad",
        "_shape_code",
        "_center",
        "_size",
        "_wave_speed",
        "_warped",
        "_harmonic",
        "_breath_part",
        "_beats",
        "_breaths",
        "_depth",
    )

    def __init__(
        self,
        configs: Sequence[MotionConfig],
        rngs: Sequence[np.random.Generator] | None = None,
        horizon_s: float = HORIZON_DEFAULT_S,
        nominal: bool = False,
    ):
        self.n_envs = len(configs)
        self.horizon_s = float(horizon_s)
        comps = [
            motion_components(c, None if rngs is None else rngs[i], nominal=nominal)
            for i, c in enumerate(configs)
        ]
        m = max([1] + [a.size for a, _, _ in comps])
        self.amplitude_m = np.zeros((self.n_envs, m))
        self.frequency_hz = np.zeros((self.n_envs, m))
        self.phase_rad = np.zeros((self.n_envs, m))
        # beat-to-beat rows: harmonic number and breath flag of each sinusoid, the knots (s)
        # padded by their last interval, each breath's depth
        self._warped = np.zeros(self.n_envs, dtype=bool)
        self._harmonic = np.zeros((self.n_envs, m))
        self._breath_part = np.zeros((self.n_envs, m), dtype=bool)
        self._beats = np.tile(np.arange(3.0), (self.n_envs, 1))
        self._breaths = self._beats.copy()
        self._depth = np.ones((self.n_envs, 2))
        self._any_warped = False
        for i, comp in enumerate(comps):
            self._write(i, comp)
            if not nominal:
                rng = None if rngs is None else rngs[i]
                self._write_schedule(
                    i, configs[i], motion_schedule(configs[i], comp[1], rng, self.horizon_s)
                )
        self._shape_code = np.zeros(self.n_envs, dtype=int)
        self._center = np.zeros((self.n_envs, 2))
        self._size = np.ones((self.n_envs, 2))
        self._wave_speed = np.zeros(self.n_envs)
        for i, c in enumerate(configs):
            self._write_shape(i, c)

    def _write_shape(self, i: int, cfg: MotionConfig) -> None:
        self._shape_code[i] = _shape_code(cfg)
        self._center[i] = cfg.membrane_center_m
        self._size[i] = cfg.membrane_size_m
        self._wave_speed[i] = cfg.wave_speed_m_s
        self._shaped = bool(self._shape_code.any())
        self._travelling = bool(self._wave_speed.any())

    def _write(self, i: int, comp: tuple[np.ndarray, np.ndarray, np.ndarray]) -> None:
        amp, freq, phase = comp
        if amp.size > self.amplitude_m.shape[1]:
            pad = amp.size - self.amplitude_m.shape[1]
            self.amplitude_m = np.pad(self.amplitude_m, ((0, 0), (0, pad)))
            self.frequency_hz = np.pad(self.frequency_hz, ((0, 0), (0, pad)))
            self.phase_rad = np.pad(self.phase_rad, ((0, 0), (0, pad)))
            self._harmonic = np.pad(self._harmonic, ((0, 0), (0, pad)))
            self._breath_part = np.pad(self._breath_part, ((0, 0), (0, pad)))
        self.amplitude_m[i] = 0.0
        self.frequency_hz[i] = 0.0
        self.phase_rad[i] = 0.0
        self.amplitude_m[i, : amp.size] = amp
        self.frequency_hz[i, : amp.size] = freq
        self.phase_rad[i, : amp.size] = phase

    def _write_schedule(self, i: int, cfg: MotionConfig, schedule: BeatSchedule | None) -> None:
        """Row ``i``'s beat-to-beat schedule (None: a plain sum of sinusoids)."""
        self._warped[i] = schedule is not None
        self._any_warped = bool(self._warped.any())
        if schedule is None:
            return
        n_cardiac = 1 + len(cfg.cardiac_harmonics)
        self._harmonic[i] = 0.0
        self._harmonic[i, :n_cardiac] = np.arange(1, n_cardiac + 1)
        self._harmonic[i, n_cardiac] = 1.0
        self._breath_part[i] = False
        self._breath_part[i, n_cardiac] = True
        for name, knots in (("_beats", schedule.beats), ("_breaths", schedule.breaths)):
            table = getattr(self, name)
            size = max(table.shape[1], knots.size)
            if size > table.shape[1]:
                table = np.stack([_padded(row, size) for row in table])
            table[i] = _padded(knots, size)
            setattr(self, name, table)
        size = self._breaths.shape[1] - 1
        if size > self._depth.shape[1]:
            self._depth = np.pad(
                self._depth, ((0, 0), (0, size - self._depth.shape[1])), constant_values=1.0
            )
        self._depth[i] = 1.0
        self._depth[i, : schedule.depth.size] = schedule.depth[:size]

    def set_config(self, i: int, cfg: MotionConfig, rng: np.random.Generator | None = None) -> None:
        """Draw environment ``i``'s motion anew (at its reset)."""
        comp = motion_components(cfg, rng)
        self._write(i, comp)
        self._write_schedule(i, cfg, motion_schedule(cfg, comp[1], rng, self.horizon_s))
        self._write_shape(i, cfg)

    def schedule(self, i: int) -> tuple[np.ndarray, np.ndarray] | None:
        """Environment ``i``'s R-peak and breath-start times (s, padded past the horizon by
        their last intervals), or None for a motion without beat-to-beat variability."""
        if not self._warped[i]:
            return None
        return self._beats[i].copy(), self._breaths[i].copy()

    def evaluate_env(
        self, i: int, t_s: np.ndarray, x_m: np.ndarray | None = None, y_m: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`evaluate` of environment ``i`` alone: times ``t_s`` and positions (m) of any
        one shape; surface position (m) and velocity (m/s) of that shape."""
        one = SurfaceMotion.__new__(SurfaceMotion)
        one.n_envs = 1
        one.horizon_s = self.horizon_s
        for name in self._ROWS:
            setattr(one, name, getattr(self, name)[i : i + 1])
        one._shaped = bool(one._shape_code.any())
        one._travelling = bool(one._wave_speed.any())
        one._any_warped = bool(one._warped.any())
        t = np.asarray(t_s, dtype=float)[None]
        if x_m is None or y_m is None:
            z, v = one.evaluate(t)
        else:
            x, y = (
                np.broadcast_to(np.asarray(c, dtype=float), t.shape[1:])[None] for c in (x_m, y_m)
            )
            z, v = one.evaluate(t, x, y)
        return z[0], v[0]

    def evaluate(
        self, t_s: np.ndarray, x_m: np.ndarray | None = None, y_m: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Surface position (m) and velocity (m/s) at times ``t_s`` of shape (N, ...), at the
        lateral positions ``x_m``, ``y_m`` (m, same shape; None: at the membrane centre, where
        ``phi = 1``)."""
        if not self.amplitude_m.any():  # static everywhere
            z = np.zeros(np.shape(t_s))
            return z, z.copy()
        t = np.asarray(t_s, dtype=float)[..., None]
        idx = (slice(None),) + (None,) * (t.ndim - 2) + (slice(None),)
        w = TWO_PI * self.frequency_hz[idx]
        arg = w * t + self.phase_rad[idx]
        located = x_m is not None and y_m is not None
        if located and self._travelling:
            # travelling along +x: w (t - (x - x_c) / c)
            c = self._wave_speed[idx[:-1]]
            lag = np.where(
                c > 0,
                (np.asarray(x_m) - self._center[:, 0][idx[:-1]]) / np.where(c > 0, c, 1.0),
                0.0,
            )
            arg = arg - w * lag[..., None]
        else:
            lag = None
        a = self.amplitude_m[idx]
        # z = sum A sin(w t + phi);  z' = sum A w cos(w t + phi)
        z, v = (a * np.sin(arg)).sum(-1), (a * w * np.cos(arg)).sum(-1)
        if self._any_warped:
            self._evaluate_warped(np.asarray(t_s, dtype=float), lag, z, v)
        if located and self._shaped:
            # z(x, y, t) = phi(x, y) z(t)
            phi = _shape(
                self._shape_code,
                self._center,
                self._size,
                np.asarray(x_m, dtype=float),
                np.asarray(y_m, dtype=float),
            )
            z, v = z * phi, v * phi
        return z, v

    def _evaluate_warped(
        self, t_s: np.ndarray, lag_s: np.ndarray | None, z: np.ndarray, v: np.ndarray
    ) -> None:
        """Overwrite the beat-to-beat rows of ``z`` (m) and ``v`` (m/s), before the spatial
        shape, at times ``t_s`` (N, ...) less the travelling wave's lag (N, ..., s)."""
        rows = np.flatnonzero(self._warped)
        t = t_s[rows] if lag_s is None else t_s[rows] - lag_s[rows]
        shape = t.shape
        t = t.reshape(rows.size, -1)
        psi_c, rate_c, _ = _phases(self._beats[rows], t)
        psi_r, rate_r, breath = _phases(self._breaths[rows], t)
        # each breath's depth; past the drawn ones, 1
        depth = np.take_along_axis(
            np.pad(self._depth[rows], ((0, 0), (0, 1)), constant_values=1.0),
            np.minimum(breath, self._depth.shape[1]),
            1,
        )
        k = self._harmonic[rows][:, None, :]
        breath_part = self._breath_part[rows][:, None, :]
        # cardiac sinusoid k: A_k sin(k psi_c + phi_k); the breath: d_b A_r sin(psi_r)
        psi = np.where(breath_part, psi_r[..., None], psi_c[..., None])
        rate = np.where(breath_part, rate_r[..., None], rate_c[..., None])
        a = self.amplitude_m[rows][:, None, :] * np.where(breath_part, depth[..., None], 1.0)
        arg = k * psi + self.phase_rad[rows][:, None, :]
        # z = sum a sin(k psi + phi);  z' = sum a k psi' cos(k psi + phi)
        z[rows] = (a * np.sin(arg)).sum(-1).reshape(shape)
        v[rows] = (a * k * rate * np.cos(arg)).sum(-1).reshape(shape)
