"""The imaging and ECG channels: what they read, when, with what noise; the layout they extend."""

import gymnasium as gym
import numpy as np
import pytest

import softcontact_env  # noqa: F401  (registers the IDs)
from softcontact_env.config import load_scenario

IMAGING = {"rate_hz": 25.0, "latency_s": 0.12, "noise_std_m": 0.2e-3}


def _run(overrides, steps=400, seed=0, scenario="SoftContact/Cardiac-v0", backend="reduced"):
    env = gym.make(scenario, backend=backend, duration_s=10.0, overrides=overrides)
    obs, _ = env.reset(seed=seed)
    sim = env.unwrapped.sim
    layout = env.unwrapped.obs_layout
    rows, times = [obs], [0.0]
    for _ in range(steps):
        obs, *_ = env.step(np.zeros(env.action_space.shape))
        rows.append(obs)
        times.append(float(sim.time_s[0]))
    return env, np.array(rows), np.array(times), layout


def test_imaging_reads_the_delayed_surface_under_the_tool_plus_noise_held_between_frames():
    env, obs, times, layout = _run({"sensor.imaging": IMAGING, "motion.mode_shape": "membrane"})
    sim = env.unwrapped.sim
    height = obs[:, layout["imaging_height"]][:, 0].astype(float)
    age = obs[:, layout["imaging_age"]][:, 0].astype(float)
    f, lat = IMAGING["rate_hz"], IMAGING["latency_s"]
    # the frame held at t: the latest taken at k / f with k / f + L <= t
    k = np.floor((times - lat) * f + 1e-9)
    t_frame = k / f
    np.testing.assert_allclose(age, times - t_frame, atol=1e-6)
    assert np.all(age >= lat - 1e-6) and np.all(age < lat + 1 / f + 1e-6)
    # the true surface under the tool at the frame's time (the membrane's shape included)
    x, y = sim._lateral_xy(t_frame[None])
    truth, _ = sim.physics.motion.evaluate(t_frame[None], x, y)
    err = height - truth[0]
    # held between frames: one error per frame, equal over the steps that show it
    frames, first = np.unique(k, return_index=True)
    for j in range(frames.size):
        assert np.ptp(err[k == frames[j]]) < 1e-7
    # the frames' errors are the configured white noise (float32 rounding aside)
    e = err[first]
    assert e.std() == pytest.approx(IMAGING["noise_std_m"], rel=0.15)
    assert abs(e.mean()) < 4 * IMAGING["noise_std_m"] / np.sqrt(e.size)
    assert abs(np.corrcoef(e[1:], e[:-1])[0, 1]) < 0.2
    env.close()


def test_noiseless_zero_latency_imaging_is_the_surface_now():
    env, obs, times, layout = _run(
        {"sensor.imaging": {"rate_hz": 1000.0, "latency_s": 0.0, "noise_std_m": 0.0}}, steps=50
    )
    sim = env.unwrapped.sim
    height = obs[1:, layout["imaging_height"]][:, 0]
    truth, _ = sim.physics.motion.evaluate(times[None, 1:])
    np.testing.assert_allclose(height, truth[0], atol=1e-7)
    assert np.all(obs[1:, layout["imaging_age"]] < 1.5e-3)
    env.close()


def test_ecg_reports_time_since_the_last_detected_r_peak():
    ecg = {"detection_delay_s": 0.05, "timing_noise_s": 0.0}
    env, obs, times, layout = _run(
        {"sensor.ecg": ecg}, scenario="SoftContact/ArrhythmicHeart-v0", steps=450
    )
    sim = env.unwrapped.sim
    peaks = sim.physics.motion.schedule(0)[0]
    since = obs[:, layout["ecg_since_r"]][:, 0]
    rr = obs[:, layout["ecg_rr"]][:, 0]
    for t, s, r in zip(times, since, rr, strict=True):
        known = peaks[peaks + 0.05 <= t + 1e-9]
        if known.size < 2:
            assert s == 0 and r == 0
        else:
            assert s == pytest.approx(t - known[-1], abs=1e-6)
            assert r == pytest.approx(known[-1] - known[-2], abs=1e-6)
    # every beat-to-beat interval of the episode is reported
    shown = np.unique(rr[rr > 0])
    assert shown.size >= 8 and np.ptp(shown) > 0.02
    env.close()


def test_ecg_of_a_regular_heartbeat_and_of_a_static_surface():
    env, obs, times, layout = _run({"sensor.ecg": {"timing_noise_s": 0.0}}, steps=200)
    rr = obs[:, layout["ecg_rr"]][:, 0]
    # cardiac: 1.2 Hz, phase 0: peaks at b / 1.2 s
    assert np.allclose(rr[rr > 0], 1 / 1.2, atol=1e-6)
    env.close()
    env, obs, _, layout = _run({"sensor.ecg": {}}, steps=50, scenario="SoftContact/StaticCubes-v0")
    assert np.all(obs[:, layout["ecg_since_r"]] == 0) and np.all(obs[:, layout["ecg_rr"]] == 0)
    env.close()


def test_channels_extend_the_layout_and_leave_the_core_observation_as_it_was():
    plain_env, plain, _, plain_layout = _run({}, steps=60)
    env, ext, _, layout = _run({"sensor.imaging": IMAGING, "sensor.ecg": {}}, steps=60)
    core = plain.shape[1]
    assert list(layout)[: len(plain_layout)] == list(plain_layout)
    assert [layout[k] for k in plain_layout] == list(plain_layout.values())
    assert list(layout)[len(plain_layout) :] == [
        "imaging_height",
        "imaging_age",
        "ecg_since_r",
        "ecg_rr",
    ]
    assert ext.shape[1] == core + 4
    # the core components are those of the scenario without channels (their noises are
    # drawn after the physics'; the force noise stream is the same)
    np.testing.assert_array_equal(ext[:, :core], plain)
    assert env.observation_space.shape == (core + 4,)
    assert all(env.observation_space.contains(o) for o in ext)
    plain_env.close()
    env.close()


@pytest.mark.parametrize("backend", ["reduced", "pybullet"])
def test_both_backends_read_the_same_channels(backend):
    overrides = {"sensor.imaging": IMAGING, "sensor.ecg": {}}
    env, obs, _, layout = _run(
        overrides, steps=30, backend=backend, scenario="SoftContact/ArrhythmicHeart-v0"
    )
    ref_env, ref, _, _ = _run(overrides, steps=30, scenario="SoftContact/ArrhythmicHeart-v0")
    # the channels depend on time, the motion and the path, not the robot (contact starts
    # the slide: compare before any contact)
    cols = slice(layout["imaging_height"].start, None)
    np.testing.assert_array_equal(obs[:10, cols], ref[:10, cols])
    env.close()
    ref_env.close()


def test_vector_env_steps_with_channels():
    from softcontact_env.envs import SoftContactVectorEnv

    venv = SoftContactVectorEnv(
        num_envs=3,
        scenario="arrhythmic_heart",
        overrides={"sensor.imaging": IMAGING, "sensor.ecg": {}},
        duration_s=0.5,
    )
    obs, _ = venv.reset(seed=0)
    assert obs.shape == (3, venv.single_observation_space.shape[0])
    for _ in range(30):  # past the episode's end: autoreset
        obs, *_ = venv.step(np.zeros((3, 3)))
    assert all(venv.single_observation_space.contains(o) for o in obs)
    venv.close()


@pytest.mark.parametrize(
    "key, value",
    [
        ("sensor.imaging.rate_hz", 0.0),
        ("sensor.imaging.latency_s", -0.1),
        ("sensor.imaging.noise_std_m", -1e-3),
        ("sensor.ecg.detection_delay_s", -0.01),
        ("sensor.ecg.timing_noise_s", 0.5),
    ],
)
def test_bad_channel_values_name_the_field(key, value):
    with pytest.raises(ValueError, match=key.replace(".", r"\.")):
        load_scenario("cardiac", **{key: value})
