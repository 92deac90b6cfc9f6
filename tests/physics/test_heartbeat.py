"""Beat-to-beat motion: the RR process, ectopic beats, breaths, and the warped surface motion."""

import dataclasses

import gymnasium as gym
import numpy as np
import pytest
from scipy import signal

from softcontact_env.config import MotionConfig, load_scenario
from softcontact_env.physics.heartbeat import beat_schedule, lf_process
from softcontact_env.physics.motion import SurfaceMotion

RATE_HZ, BREATH_HZ = 1.2, 0.25
#: a long draw: an hour of beats (about 4 300 intervals)
HOUR_S = 3600.0


@pytest.mark.slow
def test_rr_process_has_the_configured_mean_spread_and_spectrum():
    sd, ratio = 0.04, 0.5
    s = beat_schedule(
        np.random.default_rng(3),
        RATE_HZ,
        BREATH_HZ,
        HOUR_S,
        rr_sd_fraction=sd,
        rr_lf_hf_ratio=ratio,
    )
    rr = s.rr_s
    rr0 = 1.0 / RATE_HZ
    # mean within 0.5 % (sampling at the beats favours short intervals by O(sd^2)), spread 5 %
    assert rr.mean() == pytest.approx(rr0, rel=5e-3)
    assert rr.std() / rr.mean() == pytest.approx(sd, rel=0.05)
    # the Lomb-Scargle periodogram of the unevenly sampled tachogram (Clifford & Tarassenko's
    # practice for RR series) in the Task Force's bands: LF 0.04-0.15 Hz, HF 0.15-0.4 Hz.
    # Over seeds 0-5 the ratio came out 0.48-0.50 for 0.5
    f = np.linspace(0.01, 0.5, 2000)
    p = signal.lombscargle(s.beats[:-1], rr - rr.mean(), 2 * np.pi * f, normalize=False)
    lf_band, hf_band = (f >= 0.04) & (f < 0.15), (f >= 0.15) & (f < 0.4)
    assert p[lf_band].sum() / p[hf_band].sum() == pytest.approx(ratio, rel=0.1)
    # the peaks where the model puts them: the Mayer wave at 0.1 Hz, RSA at the breathing rate
    assert f[lf_band][np.argmax(p[lf_band])] == pytest.approx(0.1, abs=0.015)
    assert f[hf_band][np.argmax(p[hf_band])] == pytest.approx(BREATH_HZ, abs=0.005)


def test_rsa_shortens_the_beats_at_peak_inspiration():
    # RSA alone (LF/HF = 0): RR is shortest where the breath's phase is 0
    s = beat_schedule(
        np.random.default_rng(0), RATE_HZ, BREATH_HZ, 600.0, rr_sd_fraction=0.05, rr_lf_hf_ratio=0
    )
    from softcontact_env.physics.heartbeat import phase_at

    psi, _ = phase_at(s.breaths, s.beats[:-1])
    expected = (1.0 - np.sqrt(2) * 0.05 * np.cos(psi)) / RATE_HZ
    np.testing.assert_allclose(s.rr_s, expected, rtol=1e-12)


def test_lf_process_variance_is_exact_over_its_window():
    t, x = lf_process(np.random.default_rng(1), 100.0, 0.03, 0.1, 0.01)
    assert x.std() == pytest.approx(0.03, rel=1e-9)
    assert abs(x.mean()) < 1e-12
    assert t[1] - t[0] == 0.5


def test_an_ectopic_beat_shortens_one_interval_and_lengthens_the_next():
    q = 0.35
    s = beat_schedule(
        np.random.default_rng(5),
        RATE_HZ,
        BREATH_HZ,
        600.0,
        ectopic_rate_per_min=6.0,
        ectopic_prematurity=q,
    )
    rr0 = 1.0 / RATE_HZ
    e = np.flatnonzero(s.ectopic)
    e = e[e + 1 < s.rr_s.size]
    # about 6 a minute, never two in a row
    assert 40 <= e.size <= 80
    assert not np.any(s.ectopic[e + 1])
    np.testing.assert_allclose(s.rr_s[e], (1 - q) * rr0, rtol=1e-12)
    np.testing.assert_allclose(s.rr_s[e + 1], (1 + q) * rr0, rtol=1e-12)
    # the sinus rhythm resumes on schedule: every other interval is RR_0
    sinus = np.setdiff1d(np.arange(s.rr_s.size), np.concatenate([e, e + 1]))
    np.testing.assert_allclose(s.rr_s[sinus], rr0, rtol=1e-12)


def test_breaths_vary_in_depth_and_duration_as_configured():
    s = beat_schedule(
        np.random.default_rng(2),
        RATE_HZ,
        BREATH_HZ,
        HOUR_S,
        respiration_interval_sd_fraction=0.1,
        respiration_depth_sd_fraction=0.2,
    )
    periods = np.diff(s.breaths)
    assert periods.mean() == pytest.approx(1 / BREATH_HZ, rel=0.02)
    assert periods.std() / periods.mean() == pytest.approx(0.1, rel=0.1)
    assert s.depth.std() == pytest.approx(0.2, rel=0.1)
    # clipped at 3 standard deviations: the bound max_amplitude_m uses
    assert s.depth.max() <= 1 + 3 * 0.2 + 1e-12
    # the schedule covers the horizon from a first knot within one interval before t = 0
    assert s.breaths[0] <= 0 < s.breaths[1] and s.breaths[-1] >= HOUR_S
    assert s.beats[0] <= 0 < s.beats[1] and s.beats[-1] >= HOUR_S


ARRHYTHMIC = MotionConfig(
    kind="physiological",
    rr_sd_fraction=0.05,
    ectopic_rate_per_min=6.0,
    respiration_interval_sd_fraction=0.1,
    respiration_depth_sd_fraction=0.2,
    rate_jitter=0.1,
    amplitude_jitter=0.1,
)


def test_warped_motion_is_continuous_with_an_exact_derivative():
    m = SurfaceMotion(
        [ARRHYTHMIC, MotionConfig(kind="physiological"), ARRHYTHMIC],
        [np.random.default_rng(i) for i in range(3)],
        horizon_s=20.0,
    )
    t = np.linspace(0.0, 25.0, 50001)[None].repeat(3, 0)  # past the horizon too
    z, v = m.evaluate(t)
    h = 1e-7
    zp, _ = m.evaluate(t + h)
    zm, _ = m.evaluate(t - h)
    # away from the knots (where the velocity jumps) the derivative is exact
    beats, breaths = m.schedule(0)
    knots = np.concatenate([beats, breaths])
    far = np.min(np.abs(t[0][:, None] - knots[None]), axis=1) > 1e-6
    np.testing.assert_allclose(v[0, far], ((zp - zm) / (2 * h))[0, far], atol=1e-8)
    # continuous: no jump larger than the fastest velocity allows over a 0.5 ms sample
    assert np.max(np.abs(np.diff(z, axis=1))) < 0.05 * 5e-4
    assert np.max(np.abs(z)) <= ARRHYTHMIC.max_amplitude_m()
    # the plain row equals a plain motion bit for bit
    plain = SurfaceMotion([MotionConfig(kind="physiological")])
    assert np.array_equal(plain.evaluate(t[:1])[0][0], z[1])
    assert m.schedule(1) is None
    # each beat is the harmonic shape: the same position at every R peak
    zb, _ = m.evaluate_env(0, beats[(beats > 0) & (beats < 20)])
    zr, _ = m.evaluate_env(0, breaths[(breaths > 0) & (breaths < 20)])
    assert np.ptp(zb - _breath_part(m, 0, beats[(beats > 0) & (beats < 20)])) < 1e-12
    assert zr.size > 2


def _breath_part(m: SurfaceMotion, i: int, t: np.ndarray) -> np.ndarray:
    """The breath's share of environment ``i``'s motion at ``t`` (its cardiac parts zeroed)."""
    one = SurfaceMotion.__new__(SurfaceMotion)
    for name in ("n_envs", "horizon_s", "_shaped", "_travelling", "_any_warped"):
        setattr(one, name, getattr(m, name))
    for name in SurfaceMotion._ROWS:
        setattr(one, name, getattr(m, name).copy())
    one.amplitude_m[:, ~m._breath_part[i]] = 0.0
    return one.evaluate_env(i, t)[0]


def test_beat_to_beat_motion_is_drawn_anew_at_each_reset():
    m = SurfaceMotion([ARRHYTHMIC], [np.random.default_rng(0)], horizon_s=10.0)
    first = m.schedule(0)
    m.set_config(0, ARRHYTHMIC, np.random.default_rng(0))
    assert np.array_equal(m.schedule(0)[0], first[0])
    m.set_config(0, ARRHYTHMIC, np.random.default_rng(1))
    assert not np.array_equal(m.schedule(0)[0][:5], first[0][:5])
    with pytest.raises(ValueError, match="rng"):
        SurfaceMotion([dataclasses.replace(ARRHYTHMIC, rate_jitter=0, amplitude_jitter=0)])
    # a simulator's placeholder before its first reset
    nominal = SurfaceMotion([ARRHYTHMIC], nominal=True)
    assert nominal.schedule(0) is None


@pytest.mark.parametrize(
    "name, value",
    [
        ("rr_sd_fraction", 0.2),
        ("rr_sd_fraction", -0.01),
        ("ectopic_rate_per_min", 30.0),
        ("ectopic_prematurity", 0.8),
        ("respiration_depth_sd_fraction", 0.3),
        ("respiration_interval_sd_fraction", 0.5),
        ("rr_lf_width_hz", 0.0),
    ],
)
def test_bad_beat_to_beat_values_name_the_field(name, value):
    sc = load_scenario("cardiac")
    with pytest.raises(ValueError, match=f"motion.{name}"):
        dataclasses.replace(sc, motion=dataclasses.replace(sc.motion, **{name: value}))


#: every motion option, one at a time and all together, on the cardiac scenario
MOTION_OPTIONS = [
    {"motion.kind": "static"},
    {"motion.kind": "sinusoid"},
    {"motion.kind": "sinusoid", "motion.rate_jitter": 0.2},
    {"motion.rate_jitter": 0.2},
    {"motion.amplitude_jitter": 0.2},
    {"motion.mode_shape": "membrane"},
    {"motion.mode_shape": "membrane", "motion.membrane_shape": "circle"},
    {"motion.mode_shape": "membrane", "motion.wave_speed_m_s": 0.5},
    {"motion.rr_sd_fraction": 0.05},
    {"motion.rr_sd_fraction": 0.05, "motion.rr_lf_hf_ratio": 2.0},
    {"motion.ectopic_rate_per_min": 10.0},
    {"motion.respiration_interval_sd_fraction": 0.1},
    {"motion.respiration_depth_sd_fraction": 0.2},
    {
        "motion.rate_jitter": 0.1,
        "motion.amplitude_jitter": 0.1,
        "motion.rr_sd_fraction": 0.05,
        "motion.ectopic_rate_per_min": 10.0,
        "motion.respiration_interval_sd_fraction": 0.1,
        "motion.respiration_depth_sd_fraction": 0.2,
        "motion.mode_shape": "membrane",
        "motion.wave_speed_m_s": 0.5,
    },
]


@pytest.mark.parametrize("overrides", MOTION_OPTIONS, ids=lambda o: ",".join(o))
def test_every_motion_option_builds_and_steps_through_gym_make(overrides):
    env = gym.make("SoftContact/Cardiac-v0", backend="reduced", duration_s=2.0, overrides=overrides)
    surfaces = []
    for seed in (0, 1):
        env.reset(seed=seed)
        trace = []
        for _ in range(12):
            _, _, term, trunc, info = env.step(np.zeros(env.action_space.shape))
            trace.append(info["surface_position_ticks"])
            assert np.all(np.isfinite(info["force_ticks"]))
            if term or trunc:
                break
        surfaces.append(np.concatenate(trace))
    env.close()
    random = any(
        k.split(".")[1] not in ("kind", "mode_shape", "membrane_shape", "wave_speed_m_s")
        for k in overrides
    )
    # a motion drawn at reset differs between seeds; a deterministic one does not
    n = min(s.size for s in surfaces)
    assert np.array_equal(surfaces[0][:n], surfaces[1][:n]) != random


def test_arrhythmic_motion_steps_on_the_arm():
    env = gym.make("SoftContact/ArrhythmicHeart-v0", backend="pybullet", duration_s=0.5)
    env.reset(seed=0)
    for _ in range(5):
        _, _, _, _, info = env.step(np.zeros(env.action_space.shape))
    assert np.all(np.isfinite(info["surface_position_ticks"]))
    env.close()
