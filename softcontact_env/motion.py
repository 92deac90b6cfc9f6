"""Surface motion along the average normal, ``z_s(t)``, and its exact derivative.

Each environment's motion is a sum of M sinusoids ``z_s(t) = sum_m A_m sin(2 pi f_m t + phi_m)``
(m, Hz, rad), so both the paper's 0.5 Hz pulsation and a physiological signal (heartbeat with
harmonics plus respiration) are exact and cheap to evaluate for a whole step at once.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from softcontact_env.config import MotionConfig

__all__ = ["SurfaceMotion", "motion_components"]

TWO_PI = 2.0 * np.pi


def motion_components(
    cfg: MotionConfig, rng: np.random.Generator | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Amplitudes (m), frequencies (Hz) and phases (rad) of the sinusoids of one motion.

    With ``rate_jitter`` or ``amplitude_jitter`` set, rates and amplitudes are scaled by
    ``1 + U(-j, j)`` and phases drawn uniformly from ``rng`` (required then).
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
    if (cfg.rate_jitter or cfg.amplitude_jitter) and amp.size:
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
    return amp, freq, phase


class SurfaceMotion:
    """A batch of surface motions, one per environment.

    Parameters
    ----------
    configs : sequence of MotionConfig
        One per environment.
    rngs : sequence of numpy Generator, optional
        One per environment; needed when a config has jitter.
    """

    def __init__(
        self, configs: Sequence[MotionConfig], rngs: Sequence[np.random.Generator] | None = None
    ):
        self.n_envs = len(configs)
        comps = [
            motion_components(c, None if rngs is None else rngs[i]) for i, c in enumerate(configs)
        ]
        m = max([1] + [a.size for a, _, _ in comps])
        self.amplitude_m = np.zeros((self.n_envs, m))
        self.frequency_hz = np.zeros((self.n_envs, m))
        self.phase_rad = np.zeros((self.n_envs, m))
        for i, comp in enumerate(comps):
            self._write(i, comp)

    def _write(self, i: int, comp: tuple[np.ndarray, np.ndarray, np.ndarray]) -> None:
        amp, freq, phase = comp
        if amp.size > self.amplitude_m.shape[1]:
            pad = amp.size - self.amplitude_m.shape[1]
            self.amplitude_m = np.pad(self.amplitude_m, ((0, 0), (0, pad)))
            self.frequency_hz = np.pad(self.frequency_hz, ((0, 0), (0, pad)))
            self.phase_rad = np.pad(self.phase_rad, ((0, 0), (0, pad)))
        self.amplitude_m[i] = 0.0
        self.frequency_hz[i] = 0.0
        self.phase_rad[i] = 0.0
        self.amplitude_m[i, : amp.size] = amp
        self.frequency_hz[i, : amp.size] = freq
        self.phase_rad[i, : amp.size] = phase

    def set_config(self, i: int, cfg: MotionConfig, rng: np.random.Generator | None = None) -> None:
        """Draw environment ``i``'s motion anew (at its reset)."""
        self._write(i, motion_components(cfg, rng))

    def evaluate(self, t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Surface position (m) and velocity (m/s) at times ``t_s`` of shape (N, ...)."""
        if not self.amplitude_m.any():  # static everywhere
            z = np.zeros(np.shape(t_s))
            return z, z.copy()
        t = np.asarray(t_s, dtype=float)[..., None]
        idx = (slice(None),) + (None,) * (t.ndim - 2) + (slice(None),)
        w = TWO_PI * self.frequency_hz[idx]
        arg = w * t + self.phase_rad[idx]
        a = self.amplitude_m[idx]
        # z = sum A sin(w t + phi);  z' = sum A w cos(w t + phi)
        return (a * np.sin(arg)).sum(-1), (a * w * np.cos(arg)).sum(-1)
