"""The stiffness probe's excitation: a sinusoidal tip displacement (paper: 20 Hz, 0.05 mm)."""

from __future__ import annotations

import numpy as np

from softcontact_env.config import ProbeConfig

__all__ = ["ProbeExcitation"]


class ProbeExcitation:
    """Commanded and measured protrusion of the probe tip beyond the tool face.

    ``p(t) = p_0 + a sin(2 pi f t)`` (m), with ``p_0`` the mean protrusion, ``a`` the amplitude
    and ``f`` the frequency; ``a = 0`` switches the excitation off (the tip stays at ``p_0``).
    """

    def __init__(self, cfg: ProbeConfig):
        self.cfg = cfg
        self._w = 2.0 * np.pi * cfg.frequency_hz

    def command(self, t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Commanded protrusion (m) and its rate (m/s) at times ``t_s``."""
        t = np.asarray(t_s, dtype=float)
        a = self.cfg.amplitude_m
        # p = p0 + a sin(w t);  p' = a w cos(w t)
        return self.cfg.protrusion_m + a * np.sin(self._w * t), a * self._w * np.cos(self._w * t)

    def command_block(
        self, start_s: np.ndarray, offsets_s: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`command` at ``start_s[:, None] + offsets_s[None, :]`` (N, T), by angle
        addition: ``sin(w (t0 + tau)) = sin(w t0) cos(w tau) + cos(w t0) sin(w tau)``."""
        a, w = self.cfg.amplitude_m, self._w
        s0, c0 = np.sin(w * start_s)[:, None], np.cos(w * start_s)[:, None]
        st, ct = np.sin(w * offsets_s)[None, :], np.cos(w * offsets_s)[None, :]
        return self.cfg.protrusion_m + a * (s0 * ct + c0 * st), (a * w) * (c0 * ct - s0 * st)

    def measure(self, protrusion_m: np.ndarray) -> np.ndarray:
        """The shaft encoder's reading of a protrusion (quantised by ``encoder_resolution_m``)."""
        res = self.cfg.encoder_resolution_m
        if res > 0:
            return np.round(protrusion_m / res) * res
        return np.asarray(protrusion_m, dtype=float)
