"""The references that read the imaging and ECG channels, and the motion filter's detection
threshold they rely on."""

import numpy as np
import pytest

from baselines.motion import FourierMotionEKF
from baselines.policies import make_policy
from softcontact_env.envs import SoftContactEnv
from softcontact_env.rollout import rollout


@pytest.mark.parametrize(
    "policy, option", [("imaging_ff", "sensor.imaging"), ("predictive_ff_ecg", "sensor.ecg")]
)
def test_a_channel_reference_without_its_channel_says_which(policy, option):
    env = SoftContactEnv("cardiac", backend="reduced", action_mode="gains_ff", duration_s=1.0)
    with pytest.raises(ValueError, match=option.replace(".", r"\.")):
        make_policy(policy, env)


@pytest.mark.slow
def test_imaging_ff_models_the_frames_it_is_shown():
    env = SoftContactEnv(
        "cardiac",
        backend="reduced",
        action_mode="gains_ff",
        duration_s=6.0,
        overrides={"sensor.imaging": {"noise_std_m": 0.1e-3}},
    )
    policy = make_policy("imaging_ff", env)
    result = rollout(env, policy, seed=0)
    assert not result.metrics["unsafe"]
    assert np.isfinite(result.metrics["rmse_n"])
    # one update a frame: 28 Hz over 6 s, plus the frames held before t = 0
    assert abs(policy.imaging.n_updates - 28 * 6) <= 4
    # from the frames alone the model found the heartbeat (1.2 Hz)
    assert policy.imaging.periodic
    assert policy.imaging.frequency_hz == pytest.approx(1.2, abs=0.03)


@pytest.mark.slow
def test_ecg_gated_reference_runs_safely_on_the_arrhythmic_heart():
    env = SoftContactEnv(
        "arrhythmic_heart",
        backend="reduced",
        action_mode="gains_ff",
        duration_s=6.0,
        overrides={"sensor.ecg": {}},
    )
    result = rollout(env, make_policy("predictive_ff_ecg", env), seed=1)
    assert not result.metrics["unsafe"]
    assert result.metrics["rmse_n"] < 1.5


@pytest.mark.parametrize("snr, periodic", [(4.0, False), (0.25, True)])
def test_detection_threshold_decides_whether_a_noisy_heartbeat_is_acquired(snr, periodic):
    # a 0.4 mm heartbeat at 1.2 Hz in 0.2 mm noise, 28 samples a second (the imaging channel)
    rng = np.random.default_rng(0)
    dt = 1 / 28
    f = FourierMotionEKF(dt, measurement_std_m=0.2e-3, detection_snr=snr)
    for k in range(28 * 6):
        t = k * dt
        f.update(t, 0.4e-3 * np.sin(2 * np.pi * 1.2 * t) + 0.2e-3 * rng.standard_normal())
    assert f.periodic is periodic
    with pytest.raises(ValueError, match="detection_snr"):
        FourierMotionEKF(dt, detection_snr=0.0)


def test_the_preflight_builds_a_sensing_reference_on_an_env_with_its_channel():
    # the preflight shares one env per backend and scenario among entries: a reference that
    # reads a channel gets an env that has it, the others one without
    from leaderboard.episodes import preflight
    from leaderboard.suite import EpisodeTask

    tasks = [
        EpisodeTask(policy=p, scenario="cardiac", backend="reduced", seed=0)
        for p in ("fixed", "predictive_ff", "imaging_ff", "predictive_ff_ecg")
    ]
    assert preflight(tasks) == []
