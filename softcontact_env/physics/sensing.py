"""Sensing channels beside the force sensor: imaging of the surface's motion and ECG R peaks.

Both are optional (``sensor.imaging``, ``sensor.ecg``; ``docs/physics.md``, "Imaging and
ECG channels") and read off the simulation's own state at the end of each decision step, so
they extend the observation without touching the 1 kHz loop:

- :class:`ImagingChannel`: frame ``k`` is taken at ``t_k = k / f_img`` and arrives at
  ``t_k + L``; at time ``t`` the latest arrived frame ``k* = floor((t - L) f_img)`` is held,
  its value ``z_s(t_k*, x(t_k*), y(t_k*)) + n_k*`` (m): the surface motion at the tool's
  lateral position at the frame's time, plus the frame's noise ``n_k ~ N(0, sigma^2)``. The
  observation carries the height and its age ``t - t_k*`` (s).
- :class:`EcgChannel`: the R peaks ``t_b`` (the heartbeat's phase at a multiple of ``2 pi``)
  are known from ``t_b + delay`` on, each timed ``t_b + e_b`` with ``e_b ~ N(0, sigma_t^2)``;
  the observation carries the time since the last known peak and the last known RR interval
  (s; both 0 before two peaks are known, or on a surface without a heartbeat).

Each reset draws its environment's noises from a generator derived from the state of the
environment's own generator at that point (:func:`side_generator`), without drawing from it:
a channel changes nothing else of the episode (the force noise stream above all).
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable

import numpy as np

from softcontact_env.config import EcgConfig, ImagingConfig, MotionConfig
from softcontact_env.physics.motion import SurfaceMotion

__all__ = ["ImagingChannel", "EcgChannel", "r_peaks", "side_generator"]

TWO_PI = 2.0 * np.pi
#: a frame or peak arrives when ``t >= t_k + L`` within this slack (s): the step's end times
#: are sums of ticks and carry their rounding
ARRIVAL_SLACK_S = 1e-9
#: the longest time since an R peak the ECG channel reports, s (the observation's bound)
ECG_SINCE_MAX_S = 10.0


def side_generator(rng: np.random.Generator, tag: str) -> np.random.Generator:
    """A generator seeded from ``rng``'s current state and ``tag``, leaving ``rng``'s stream
    as it is (the same state gives the same generator, after a checkpoint's restore too)."""
    digest = hashlib.sha256(f"{tag}:{rng.bit_generator.state!r}".encode()).digest()
    return np.random.default_rng(int.from_bytes(digest[:16], "little"))


class ImagingChannel:
    """The held, delayed, noisy frames of the surface height under the tool (N envs)."""

    #: observation components and their units
    NAMES = ("imaging_height", "imaging_age")

    def __init__(self, cfg: ImagingConfig, n_envs: int, horizon_s: float):
        self.cfg = cfg
        self.n_envs = n_envs
        # frames from before t = 0 (the first one held at t = 0) to past the horizon
        self._k0 = int(np.floor(-cfg.latency_s * cfg.rate_hz)) - 1
        self._frames = int(np.ceil(horizon_s * cfg.rate_hz)) - self._k0 + 2
        self.noise_m = np.zeros((n_envs, self._frames))

    def reset(self, i: int, rng: np.random.Generator) -> None:
        """Draw environment ``i``'s frame noises (from :func:`side_generator`)."""
        side = side_generator(rng, "imaging")
        self.noise_m[i] = self.cfg.noise_std_m * side.standard_normal(self._frames)

    def frame(self, time_s: np.ndarray) -> np.ndarray:
        """The index of the latest frame arrived at ``time_s`` (N,)."""
        f, lat = self.cfg.rate_hz, self.cfg.latency_s
        # k* = floor((t - L) f_img)
        return np.floor((time_s - lat) * f + ARRIVAL_SLACK_S * f).astype(np.int64)

    def read(
        self,
        time_s: np.ndarray,
        motion: SurfaceMotion,
        lateral_xy: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]],
    ) -> np.ndarray:
        """The readings (N, 2) at ``time_s`` (N,): the held frame's height (m) and its age (s).
        ``lateral_xy(t)`` gives the tool's lateral position (m) at times ``t`` (N, 1)."""
        k = self.frame(time_s)
        t_k = (k / self.cfg.rate_hz)[:, None]
        x, y = lateral_xy(t_k)
        z, _ = motion.evaluate(t_k, x, y)
        # past the drawn frames the noises repeat (an episode run past its duration)
        n = self.noise_m[np.arange(self.n_envs), np.mod(k - self._k0, self._frames)]
        return np.stack([z[:, 0] + n, time_s - t_k[:, 0]], axis=1)

    def bounds(self, motion: MotionConfig) -> np.ndarray:
        """The readings' bounds (2,): the largest height (the motion's excursion plus 6
        noise deviations) and the oldest age, m and s."""
        c = self.cfg
        return np.array(
            [
                motion.max_amplitude_m() + 6.0 * c.noise_std_m + 1e-6,
                c.latency_s + 1.0 / c.rate_hz + 1e-6,
            ]
        )


def r_peaks(motion: SurfaceMotion, i: int, cfg: MotionConfig, horizon_s: float) -> np.ndarray:
    """Environment ``i``'s R peaks (s) over ``[-2 RR, horizon_s + 2 RR]``: the beat schedule's
    knots, or the times at which the fundamental's phase ``2 pi f t + phi`` is a multiple of
    ``2 pi``; empty for a static surface."""
    sched = motion.schedule(i)
    if sched is not None:
        return sched[0]
    f = float(motion.frequency_hz[i, 0])
    if cfg.kind == "static" or f <= 0:
        return np.zeros(0)
    phi = float(motion.phase_rad[i, 0])
    # 2 pi f t_b + phi = 2 pi b
    b = np.arange(np.floor(phi / TWO_PI) - 2, np.ceil(horizon_s * f + phi / TWO_PI) + 3)
    return (b - phi / TWO_PI) / f


class EcgChannel:
    """The R peaks of each environment's heartbeat as a delayed detector reports them."""

    NAMES = ("ecg_since_r", "ecg_rr")

    def __init__(self, cfg: EcgConfig, n_envs: int, horizon_s: float):
        self.cfg = cfg
        self.n_envs = n_envs
        self.horizon_s = horizon_s
        self._peaks = [np.zeros(0)] * n_envs
        self._timed = [np.zeros(0)] * n_envs

    def reset(self, i: int, rng: np.random.Generator, motion: SurfaceMotion, cfg: MotionConfig):
        """Take environment ``i``'s R peaks from its motion (drawn by the physics' reset) and
        draw their timing errors (from :func:`side_generator`)."""
        peaks = r_peaks(motion, i, cfg, self.horizon_s)
        self._peaks[i] = peaks
        side = side_generator(rng, "ecg")
        self._timed[i] = peaks + self.cfg.timing_noise_s * side.standard_normal(peaks.size)

    def read(self, time_s: np.ndarray) -> np.ndarray:
        """The readings (N, 2) at ``time_s`` (N,): time since the last known peak and the last
        known RR interval, s."""
        out = np.zeros((self.n_envs, 2))
        delay = self.cfg.detection_delay_s
        for i in range(self.n_envs):
            # a peak is known from t_b + delay on
            known = np.searchsorted(self._peaks[i] + delay, time_s[i] + ARRIVAL_SLACK_S, "right")
            if known >= 2:
                last, before = self._timed[i][known - 1], self._timed[i][known - 2]
                out[i] = min(time_s[i] - last, ECG_SINCE_MAX_S), last - before
        return out

    def bounds(self, motion: MotionConfig) -> np.ndarray:
        """The readings' bounds (2,), s."""
        return np.array([ECG_SINCE_MAX_S, ECG_SINCE_MAX_S])
