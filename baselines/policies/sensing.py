"""Motion-compensating policies that read the optional sensing channels (``sensor.imaging``,
``sensor.ecg``; ``docs/physics.md``, "Imaging and ECG channels"): :class:`ImagingFeedForward`
(``imaging_ff``) and :class:`EcgGatedFeedForward` (``predictive_ff_ecg``). Both are
non-privileged: they read only the observation and the instruments' own settings (the imager's
frame rate, known to its user as the probe's command is)."""

from __future__ import annotations

import math

import numpy as np

from baselines.motion import FourierMotionEKF
from baselines.policies.feedforward import PredictiveFeedForward

__all__ = ["ImagingFeedForward", "EcgGatedFeedForward"]


def _needs(policy, names: tuple[str, ...], option: str) -> None:
    missing = [n for n in names if n not in policy.layout]
    if missing:
        raise ValueError(
            f"{policy.name} reads {', '.join(missing)}: make the env with the {option} "
            f"channel, e.g. overrides={{'{option}': {{}}}}"
        )


class ImagingFeedForward(PredictiveFeedForward):
    """``predictive_ff`` with the heartbeat modelled from the imaging channel: Yuen et al.'s
    setup (IEEE T-RO 26(5):888, 2010: 3-D ultrasound tracking of the tissue, a Fourier-series
    EKF of its motion, predicted across the imaging and loop delays and fed forward to a
    force loop).

    Every imaging frame (the surface height under the tool, ``imaging_height``, taken
    ``imaging_age`` ago) updates a :class:`~baselines.motion.FourierMotionEKF` of the surface
    motion ``z_s`` at the frame's own time, from the episode's start on (the imager sees the
    tissue before the tool touches it). The force loop is ``predictive_ff``'s: its target
    samples ``z*_n = z(t_n) + (F_n - F_d) / K_w`` set the level, and the command is

        r(t_end) = z*_n + p_img(t_n + a) - p_img(t_n) + trend over a,   a = h + T_lat + tau

    with ``p_img`` the imaging model's Fourier part brought to now across the frame's age, and
    the trend (breathing, the depth's change along the path) from the force samples' own
    model once it has separated a heartbeat, from the frames' model before.

    Measured (``docs/physics.md``, "Imaging and ECG channels"): it does not beat
    ``predictive_ff``. With noiseless 50 Hz frames and no latency on cardiac's motion over
    uniform tissue both reach 0.24 N (clairvoyant: 0.02 N), so what limits them there is the
    loop, not the motion model; with the default channel (28 Hz, 0.1 s, 0.2 mm) it is worse
    on cardiac, 0.48 against 0.38 N (3 episodes). Needs ``action_mode="gains_ff"`` and
    ``sensor.imaging``.
    """

    name = "imaging_ff"
    #: the scenario overrides that give the env what this policy reads (default channels)
    channel_overrides: dict[str, dict] = {"sensor.imaging": {}}

    def __init__(
        self,
        env,
        imaging_jerk_std_m_s3: float = 0.002,
        imaging_detection_snr: float = 0.25,
        **kwargs,
    ):
        super().__init__(env, **kwargs)
        _needs(self, ("imaging_height", "imaging_age"), "sensor.imaging")
        cfg = self.scenario.sensor.imaging
        # one sample a frame (frames faster than the steps: the ones the steps show)
        self._frame_dt = max(1.0 / cfg.rate_hz, self.step_dt)
        self._imaging_kwargs = dict(
            harmonics=self._motion_kwargs["harmonics"],
            # a floor of 10 um: below it the acquisition's residual test (baselines.motion)
            # drops a heartbeat whose breathing its quadratic trend cannot follow
            measurement_std_m=max(cfg.noise_std_m, 1e-5),
            jerk_std_m_s3=float(imaging_jerk_std_m_s3),
            detection_snr=float(imaging_detection_snr),
        )
        self.reset()

    def reset(self, info=None):
        super().reset(info)
        if hasattr(self, "_imaging_kwargs"):
            self.imaging = FourierMotionEKF(self._frame_dt, **self._imaging_kwargs)
        #: the time of the last frame fed to the imaging model, s
        self._frame_s = -math.inf
        self._age_s = 0.0

    def act(self, obs, info=None):
        # the frame shown now was taken imaging_age ago; a new one updates the model
        age = float(obs[self.layout["imaging_age"]][0])
        height = float(obs[self.layout["imaging_height"]][0])
        # the observation's time: the tracker's clock after this step (it advances in act)
        t_now = self.tracker.time_s + (self.step_dt if self._sent is not None else 0.0)
        t_frame = t_now - age
        if t_frame > self._frame_s + 0.5 * self._frame_dt:
            self.imaging.update(t_frame, height)
            self._frame_s = t_frame
        self._age_s = t_now - self._frame_s
        return super().act(obs, info)

    def _periodic_change(self, from_s: float, to_s: float) -> float:
        """The imaging model's periodic motion between ``from_s`` and ``to_s`` after now (m;
        0 until it has a heartbeat)."""
        img = self.imaging
        return img.periodic_part(self._age_s + to_s) - img.periodic_part(self._age_s + from_s)

    def _deadbeat_target(self, sample: float, ahead_s: float, trend_slope: float) -> float:
        # r = z*_n + p_img(t_n + a) - p_img(t_n) + (the trend over a): the heartbeat from the
        # frames; the trend (breathing, the depth along the path) from the force samples once
        # their model separates it from the heartbeat, from the frames before
        if self.motion.periodic:
            trend = self.slope_weight * trend_slope * ahead_s
        else:
            img = self.imaging
            trend = img.trend(self._age_s + ahead_s) - img.trend(self._age_s)
        return sample + self._periodic_change(0.0, ahead_s) + trend

    def _step_motion(self, ahead_s: float, lead_s: float) -> float:
        return self._periodic_change(lead_s, ahead_s)


class EcgGatedFeedForward(PredictiveFeedForward):
    """``predictive_ff`` with an ECG-gated motion model: a beat-indexed Fourier model whose
    phase restarts at each R peak.

    After Bebek & Cavusoglu (IEEE T-RO 23(3):468, 2007), who added the ECG to the motion
    prediction of beating-heart surgery because the heartbeat's timing, not its shape, is what
    varies from beat to beat. At every newly reported R peak the motion filter's phase is set
    to where the model had it at the first gated peak, advanced by the time since the peak
    (``ecg_since_r``) at the model's rate: the waveform restarts with each beat, a premature
    beat included, instead of drifting off a periodic schedule. Between peaks it is the
    ``predictive_ff`` model. Needs ``action_mode="gains_ff"`` and ``sensor.ecg``.

    Measured (3 episodes each, reduced backend): it does not beat ``predictive_ff``, 0.56
    against 0.50 N on ``arrhythmic_heart`` and 0.45 against 0.38 N on ``cardiac``. Each beat
    is the same shape time-warped to its own interval, which a restarted phase at the model's
    mean rate does not follow, and the detector's timing noise moves the phase every beat.
    """

    name = "predictive_ff_ecg"
    channel_overrides: dict[str, dict] = {"sensor.ecg": {}}

    def __init__(self, env, **kwargs):
        super().__init__(env, **kwargs)
        _needs(self, ("ecg_since_r", "ecg_rr"), "sensor.ecg")

    def reset(self, info=None):
        super().reset(info)
        self._last_peak_s = -math.inf
        #: the model's phase at the first gated R peak (rad; None until one is gated)
        self._peak_phase: float | None = None

    def act(self, obs, info=None):
        a = super().act(obs, info)
        since = float(obs[self.layout["ecg_since_r"]][0])
        rr = float(obs[self.layout["ecg_rr"]][0])
        motion = self.motion
        if rr > 0 and self.predicting and motion.periodic:
            peak_s = self.tracker.time_s - since
            x = motion.ekf.x
            omega = float(x[4, 0])
            if self._peak_phase is None:
                # the phase origin of this acquisition: the model's phase at the peak
                self._peak_phase = (float(x[3, 0]) - omega * since) % (2 * np.pi)
            elif peak_s > self._last_peak_s + 0.5 * rr:
                # a new beat: theta(now) = theta_peak + omega (t - t_R)
                x[3, 0] = (self._peak_phase + omega * since) % (2 * np.pi)
                motion._memo.clear()
            self._last_peak_s = peak_s
        else:
            self._peak_phase = None
        return a
