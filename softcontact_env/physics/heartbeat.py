"""Beat-to-beat variability: the knot times of a heartbeat's and a breath's phase.

A motion with beat-to-beat variability (``MotionConfig.beat_to_beat``) is no longer a fixed sum
of sinusoids. Its heartbeat and its respiration each follow a phase ``psi(t)`` that rises by
``2 pi`` over every beat (breath), linearly in between, so each beat keeps the harmonic shape
of :mod:`softcontact_env.physics.motion`, time-warped to its own interval (m, s, rad):

    z_c(t) = sum_k A_k sin(k psi_c(t) + phi_k),      z_r(t) = d_b A_r sin(psi_r(t)),

with ``d_b`` the depth of the breath ``b`` that holds ``t``. The knots ``tau_b`` (the times at
which ``psi = 2 pi b``) are the R peaks of the heartbeat and the starts of the breaths; the
ECG channel reports the former.

The RR intervals (s), after the tachogram model of ECGSYN (McSharry, Clifford, Tarassenko
& Smith, "A dynamical model for generating synthetic electrocardiogram signals", IEEE TBME
50(3):289-294, 2003):

    RR_n = RR_0 (1 + x_LF(tau_n) + x_HF(tau_n)),

- ``x_LF``: a Gaussian process with the power spectrum ``sigma_LF^2 N(f; f_LF, c_LF)``, the
  Mayer-wave peak (ECGSYN: ``f_LF = 0.1 Hz``, ``c_LF = 0.01 Hz``), drawn by spectral
  synthesis with random phases, normalised so that its variance is exactly ``sigma_LF^2``
  over the synthesis window.
- ``x_HF``: respiratory sinus arrhythmia, ``-sqrt(2) sigma_HF cos(psi_r(tau_n))``. ECGSYN puts
  a Gaussian HF peak at the respiration rate; here the HF part is locked to the simulated
  breathing, so the heart beats fastest at peak inspiration (``psi_r = 0``, the breath's
  rising half) as in vivo. Its variance is ``sigma_HF^2``.
- ``sigma_LF^2 + sigma_HF^2 = rr_sd_fraction^2`` and ``sigma_LF^2 / sigma_HF^2 =
  rr_lf_hf_ratio`` (ECGSYN's default 0.5).
- ``1 + x`` is clipped to ``[1 - 4 s, 1 + 4 s]`` with ``s = rr_sd_fraction`` (never reached by
  a Gaussian in practice; it bounds the fastest rate for the schema's Nyquist check).
- Ectopic beats: a beat is premature with probability ``ectopic_rate_per_min RR_0 / 60``
  (never two in a row). Its interval shrinks by ``q = ectopic_prematurity`` and the next one
  grows by the same time (a full compensatory pause: the pair spans the two sinus intervals,
  so the sinus rhythm resumes on schedule).

Breaths: each lasts ``T_0 (1 + s_T eps)`` and has depth ``d = 1 + s_d eta`` (``eps``, ``eta``
standard normal, clipped to +-3), ``s_T = respiration_interval_sd_fraction``, ``s_d =
respiration_depth_sd_fraction``. A depth changes where ``sin(psi_r) = 0``, so the surface
position stays continuous; its velocity jumps at the knots, as a real beat's onset does.

The first knot lies up to one interval before ``t = 0`` (a uniformly drawn phase), and the
schedule covers ``[0, horizon_s]``; past its last knot each phase goes on at its last rate.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

import numpy as np

__all__ = ["BeatSchedule", "beat_schedule", "lf_process", "rr_intervals", "phase_at"]

TWO_PI = 2.0 * np.pi
#: synthesis grid of the LF process (s) and its shortest window (s): 1 / 512 s ~ 0.002 Hz
#: resolves ECGSYN's 0.01 Hz peak width
LF_GRID_S = 0.5
LF_WINDOW_MIN_S = 512.0
#: how far the normal draws of breaths and the RR factor may go (standard deviations)
CLIP_SIGMA = 3.0
RR_CLIP_SIGMA = 4.0


@dataclass(frozen=True)
class BeatSchedule:
    """The knots of one motion (s) and each breath's depth factor (dimensionless).

    ``beats[b]`` is the time of the b-th R peak (``psi_c = 2 pi b``), ``breaths[b]`` the start
    of breath ``b``, ``depth[b]`` the depth of the breath that starts there (one per breath
    interval, ``len(breaths) - 1`` of them), and ``ectopic[b]`` whether beat interval ``b``
    (from ``beats[b]`` to ``beats[b + 1]``) is premature."""

    beats: np.ndarray
    breaths: np.ndarray
    depth: np.ndarray
    ectopic: np.ndarray

    @property
    def rr_s(self) -> np.ndarray:
        """The RR intervals, s."""
        return np.diff(self.beats)


def lf_process(
    rng: np.random.Generator, duration_s: float, sd: float, center_hz: float, width_hz: float
) -> tuple[np.ndarray, np.ndarray]:
    """A zero-mean Gaussian process with the spectrum ``sd^2 N(f; center_hz, width_hz)``:
    the grid times (s) and the values (dimensionless), by spectral synthesis (random phases,
    amplitudes ``sqrt(2 S(f_j) df)``, scaled so that the variance over the window is ``sd^2``)."""
    window = max(LF_WINDOW_MIN_S, duration_s + LF_GRID_S)
    n = int(2 ** np.ceil(np.log2(window / LF_GRID_S)))
    f = np.fft.rfftfreq(n, LF_GRID_S)
    # S(f) = N(f; f_LF, c_LF), one-sided (DC and Nyquist left out: a zero-mean process)
    s = np.exp(-0.5 * ((f - center_hz) / width_hz) ** 2)
    s[0] = 0.0
    s[-1] = 0.0
    # two draws whatever the spectrum, so the generator's stream does not depend on sd
    psi = rng.uniform(0.0, TWO_PI, size=f.size)
    t = LF_GRID_S * np.arange(n)
    if sd == 0.0 or not s.any():
        return t, np.zeros(n)
    # x(t) = sum_j a_j cos(2 pi f_j t + psi_j); a_j^2 / 2 summed over j is the variance
    a = np.sqrt(2.0 * s / s.sum()) * sd
    spectrum = 0.5 * n * a * np.exp(1j * psi)
    x = np.fft.irfft(spectrum, n)
    return t, x


def phase_at(knots_s: np.ndarray, t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``psi`` (rad) and ``dpsi/dt`` (rad/s) at times ``t_s`` of one phase with knots
    ``knots_s`` (sorted, >= 2): ``psi = 2 pi (b + (t - tau_b) / (tau_{b+1} - tau_b))``, linear
    beyond the first and last knots."""
    b = np.clip(np.searchsorted(knots_s, t_s, side="right") - 1, 0, knots_s.size - 2)
    start = knots_s[b]
    span = knots_s[b + 1] - start
    return TWO_PI * (b + (t_s - start) / span), TWO_PI / span


def _breaths(
    rng: np.random.Generator, period_s: float, horizon_s: float, interval_sd: float, depth_sd: float
) -> tuple[np.ndarray, np.ndarray]:
    """Breath knots (s) covering ``[0, horizon_s]`` and each breath's depth factor."""
    n = int(np.ceil(horizon_s / (period_s * (1.0 - CLIP_SIGMA * min(interval_sd, 0.3))))) + 2
    eps = np.clip(rng.standard_normal(n), -CLIP_SIGMA, CLIP_SIGMA)
    eta = np.clip(rng.standard_normal(n), -CLIP_SIGMA, CLIP_SIGMA)
    periods = period_s * np.maximum(1.0 + interval_sd * eps, 0.1)
    depth = np.maximum(1.0 + depth_sd * eta, 0.0)
    start = -rng.uniform() * periods[0]
    knots = np.concatenate([[start], start + np.cumsum(periods)])
    return knots, depth


def rr_intervals(
    rng: np.random.Generator,
    rr0_s: float,
    horizon_s: float,
    breaths_s: np.ndarray,
    sd: float,
    lf_hf_ratio: float,
    lf_hz: float,
    lf_width_hz: float,
    ectopic_rate_per_min: float,
    prematurity: float,
) -> tuple[np.ndarray, np.ndarray]:
    """The R-peak knots (s) covering ``[0, horizon_s]`` and which intervals are premature."""
    # sigma_LF^2 + sigma_HF^2 = sd^2,  sigma_LF^2 / sigma_HF^2 = LF/HF
    var_hf = sd**2 / (1.0 + lf_hf_ratio)
    sd_lf = float(np.sqrt(sd**2 - var_hf))
    _, grid_x = lf_process(rng, horizon_s + 2 * rr0_s, sd_lf, lf_hz, lf_width_hz)
    p_ectopic = ectopic_rate_per_min * rr0_s / 60.0
    lo, hi = 1.0 - RR_CLIP_SIGMA * sd, 1.0 + RR_CLIP_SIGMA * sd
    a_hf = math.sqrt(2.0 * var_hf)
    first = -float(rng.uniform()) * rr0_s
    # enough uniforms for the ectopic draws, drawn at once (one per beat, used or not)
    n_max = int(math.ceil((horizon_s - first) / (rr0_s * lo * (1.0 - prematurity)))) + 2
    chance = rng.uniform(size=n_max).tolist() if p_ectopic > 0 else [1.0] * n_max
    grid = grid_x.tolist()
    breaths = breaths_s.tolist()
    knots, ectopic = [first], []
    t, pause, n = first, 0.0, 0
    while t <= horizon_s:
        # x_LF(t) by linear interpolation on the grid, which starts at the first knot
        u = (t - first) / LF_GRID_S
        k = min(int(u), len(grid) - 2)
        x_lf = grid[k] + (u - k) * (grid[k + 1] - grid[k])
        # the breath's phase at t (phase_at, in floats)
        b = min(max(bisect.bisect_right(breaths, t) - 1, 0), len(breaths) - 2)
        psi_r = TWO_PI * (b + (t - breaths[b]) / (breaths[b + 1] - breaths[b]))
        # RSA: shortest RR at peak inspiration, psi_r = 0
        x_hf = -a_hf * math.cos(psi_r)
        rr = rr0_s * min(max(1.0 + x_lf + x_hf, lo), hi)
        premature = pause == 0.0 and chance[n] < p_ectopic
        if premature:
            # premature beat: RR (1 - q), then the compensatory pause RR_next + q RR
            pause = prematurity * rr
            rr -= pause
        elif pause:
            rr, pause = rr + pause, 0.0
        t += rr
        n += 1
        knots.append(t)
        ectopic.append(premature)
    return np.asarray(knots), np.asarray(ectopic, dtype=bool)


def beat_schedule(
    rng: np.random.Generator,
    cardiac_rate_hz: float,
    respiration_rate_hz: float,
    horizon_s: float,
    *,
    rr_sd_fraction: float = 0.0,
    rr_lf_hf_ratio: float = 0.5,
    rr_lf_hz: float = 0.1,
    rr_lf_width_hz: float = 0.01,
    ectopic_rate_per_min: float = 0.0,
    ectopic_prematurity: float = 0.35,
    respiration_interval_sd_fraction: float = 0.0,
    respiration_depth_sd_fraction: float = 0.0,
) -> BeatSchedule:
    """Draw one motion's knots over ``[0, horizon_s]`` (see the module docstring)."""
    breaths, depth = _breaths(
        rng,
        1.0 / respiration_rate_hz if respiration_rate_hz > 0 else horizon_s + 1.0,
        horizon_s,
        respiration_interval_sd_fraction,
        respiration_depth_sd_fraction,
    )
    if cardiac_rate_hz > 0:
        beats, ectopic = rr_intervals(
            rng,
            1.0 / cardiac_rate_hz,
            horizon_s,
            breaths,
            rr_sd_fraction,
            rr_lf_hf_ratio,
            rr_lf_hz,
            rr_lf_width_hz,
            ectopic_rate_per_min,
            ectopic_prematurity,
        )
    else:
        beats, ectopic = np.array([0.0, horizon_s + 1.0]), np.zeros(1, dtype=bool)
    return BeatSchedule(beats=beats, breaths=breaths, depth=depth, ectopic=ectopic)
