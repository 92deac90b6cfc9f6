"""The wrist force/torque sensor (ATI Mini45-like) along the surface normal, and its noise.

Noise is drawn per environment from that environment's own generator in blocks
(:class:`NoiseStream`), so a batch of N environments sees exactly the noise that N single
environments with the same seeds see, while the draw costs one generator call per
environment every ``block`` ticks.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from softcontact_env.config import SensorConfig

__all__ = ["ForceSensor", "NoiseStream"]


class NoiseStream:
    """Standard-normal samples, one independent stream per environment.

    Parameters
    ----------
    rngs : sequence of numpy Generator
        One per environment.
    block : int
        Samples drawn per refill (ticks).
    """

    def __init__(self, rngs: Sequence[np.random.Generator], block: int = 1000):
        if block < 1:
            raise ValueError(f"block={block!r}: must be >= 1")
        self.rngs = list(rngs)
        self.block = block
        self._buf = np.empty((len(self.rngs), block))
        self._cursor = np.zeros(len(self.rngs), dtype=np.int64)
        for i in range(len(self.rngs)):
            self._refill(i)

    def _refill(self, i: int) -> None:
        self._buf[i] = self.rngs[i].standard_normal(self.block)
        self._cursor[i] = 0

    def reset(self, i: int, rng: np.random.Generator | None = None) -> None:
        """Restart environment ``i``'s stream (optionally with a new generator)."""
        if rng is not None:
            self.rngs[i] = rng
        self._refill(i)

    def _refill_keeping(self, i: int) -> None:
        """Move stream ``i``'s unread samples to the front and draw the rest anew."""
        rest = self._buf[i, self._cursor[i] :].copy()
        self._buf[i, : rest.size] = rest
        self._buf[i, rest.size :] = self.rngs[i].standard_normal(self.block - rest.size)
        self._cursor[i] = 0

    def take(self, ticks: int, active: np.ndarray | None = None) -> np.ndarray:
        """The next ``ticks`` samples of every stream, shape (N, ticks).

        Streams not marked ``active`` (bool, (N,)) do not advance: they get their current
        samples again.
        """
        if ticks > self.block:
            raise ValueError(f"ticks={ticks}: must be <= block={self.block}")
        if len(self.rngs) == 1:  # the same in plain ints, without ~10 numpy calls
            on = active is None or bool(active[0])
            if on and self._cursor[0] + ticks > self.block:
                self._refill_keeping(0)
            c = min(int(self._cursor[0]), self.block - ticks)
            if on:
                self._cursor[0] += ticks
            return self._buf[:, c : c + ticks].copy()
        refill = self._cursor + ticks > self.block
        if active is not None:
            refill &= active
        for i in np.flatnonzero(refill):
            self._refill_keeping(i)
        c = np.minimum(self._cursor, self.block - ticks)
        if np.all(c == c[0]):
            out = self._buf[:, c[0] : c[0] + ticks].copy()
        else:
            out = np.take_along_axis(self._buf, c[:, None] + np.arange(ticks)[None, :], axis=1)
        self._cursor += ticks if active is None else np.where(active, ticks, 0)
        return out


class ForceSensor:
    """Normal-axis reading of the wrist sensor.

    ``F_meas = sat(q(F_tool + F_probe + b + sigma n))`` where ``b`` is the bias left after
    taring (N), ``sigma`` the noise standard deviation (N), ``n`` a standard normal sample,
    ``q`` rounding to the resolution (N) and ``sat`` clipping to +/- the range (N). Each stage
    is skipped when its parameter is 0.
    """

    def __init__(self, cfg: SensorConfig):
        self.cfg = cfg

    def offset(self, noise: np.ndarray) -> np.ndarray:
        """Additive part ``b + sigma n`` (N) for standard-normal ``noise`` (any shape)."""
        c = self.cfg
        return c.bias_n + c.noise_std_n * noise

    def measure(
        self,
        force_n: np.ndarray,
        noise: np.ndarray | None = None,
        offset_n: np.ndarray | None = None,
    ) -> np.ndarray:
        """Reading (N) for true force ``force_n`` (N) and standard-normal ``noise`` (or the
        precomputed :meth:`offset` ``offset_n``)."""
        c = self.cfg
        f = force_n + (self.offset(noise) if offset_n is None else offset_n)
        if c.resolution_n:
            f = np.rint(f / c.resolution_n) * c.resolution_n
        if c.saturation_n:
            f = np.minimum(np.maximum(f, -c.saturation_n), c.saturation_n)
        return f

    @property
    def bound_n(self) -> float:
        """Largest possible |reading| (N); infinite without saturation."""
        return self.cfg.saturation_n if self.cfg.saturation_n else np.inf
