"""Streaming FIR filters, the force sensor and its noise, the probe and the motion."""

import numpy as np
import pytest
from scipy import signal

from softcontact_env.config import MotionConfig, ProbeConfig, SensorConfig
from softcontact_env.physics.filters import StreamingFIR, bandpass_taps, lowpass_taps
from softcontact_env.physics.motion import SurfaceMotion
from softcontact_env.physics.probe import ProbeExcitation
from softcontact_env.physics.sensor import ForceSensor, NoiseStream

FS = 1000.0


def _gain_db(taps, f_hz):
    _, h = signal.freqz(taps, worN=[f_hz], fs=FS)
    return 20 * np.log10(np.abs(h[0]))


def test_bandpass_passband_and_stopband():
    # 201 Hamming taps at 1 kHz: transition bands are ~ +/-8 Hz wide around each cut-off, so
    # the flat (within 1 dB) pass band is 10.7-15.3 Hz and the nominal 8/18 Hz edges are at
    # -4.5 dB (documented in FilterConfig)
    taps = bandpass_taps(201, (8.0, 18.0), FS)
    for f in (10.7, 13.0, 15.3):
        assert abs(_gain_db(taps, f)) < 1.0
    for f in (8.0, 18.0):
        assert _gain_db(taps, f) == pytest.approx(-4.5, abs=0.5)
    # beyond the transition bands: the Hamming window's > 50 dB; DC is nulled exactly and the
    # 0.5 Hz pulsation, at the foot of the lower transition band, is down > 50 dB
    for f in (30.0, 40.0, 100.0, 300.0):
        assert _gain_db(taps, f) < -50.0
    assert abs(taps.sum()) < 1e-15
    assert _gain_db(taps, 0.5) < -50.0
    # a ramp (a force rising steadily) is rejected exactly, as the taps are symmetric
    ramp = signal.lfilter(taps, [1.0], np.arange(1000.0))
    assert np.max(np.abs(ramp[300:])) < 1e-9
    # the paper's 20 Hz excitation sits in the upper transition band (documented)
    assert _gain_db(taps, 20.0) == pytest.approx(-9.2, abs=0.5)
    centred = bandpass_taps(201, (12.0, 28.0), FS)
    assert abs(_gain_db(centred, 20.0)) < 1.0


def test_lowpass_passband_and_stopband():
    taps = lowpass_taps(101, 8.0, FS)
    for f in (0.0, 0.5, 3.5):
        assert abs(_gain_db(taps, f)) < 1.0
    assert _gain_db(taps, 8.0) == pytest.approx(-6.0, abs=3.0)
    for f in (45.0, 60.0, 100.0, 400.0):
        assert _gain_db(taps, f) < -50.0


@pytest.mark.parametrize("numtaps", [101, 201])
def test_group_delay_as_reported(numtaps):
    taps = lowpass_taps(numtaps, 8.0, FS)
    fir = StreamingFIR(taps, 1, fs_hz=FS)
    w, gd = signal.group_delay((taps, [1.0]), w=[1.0, 3.0, 5.0], fs=FS)
    assert np.allclose(gd / FS, fir.group_delay_s)
    # and in the time domain: a slow sine comes out scaled by |H| and delayed by the delay
    t = np.arange(3000) / FS
    x = np.sin(2 * np.pi * 1.0 * t)
    y = np.array([fir.step(np.array([[v]]))[0, 0] for v in x])
    gain = np.abs(signal.freqz(taps, worN=[1.0], fs=FS)[1][0])
    lag = int(round(fir.group_delay_s * FS))
    assert np.max(np.abs(y[1000:] - gain * x[1000 - lag : 3000 - lag])) < 1e-9


def test_streaming_equals_lfilter(rng):
    taps = bandpass_taps(201, (8.0, 18.0), FS)
    x = rng.standard_normal((2, 3, 700))
    fir = StreamingFIR(taps, n_envs=3, channels=2, fs_hz=FS)
    y = np.stack([fir.step(x[:, :, k]) for k in range(x.shape[2])], axis=-1)
    ref = signal.lfilter(taps, [1.0], x, axis=-1)
    assert np.max(np.abs(y - ref)) < 1e-12


def test_reset_to_steady_state():
    taps = lowpass_taps(101, 8.0, FS)
    fir = StreamingFIR(taps, 2, fs_hz=FS)
    fir.reset(np.array([[3.0, -1.0]]))
    y = fir.step(np.array([[3.0, -1.0]]))
    assert np.allclose(y, [[3.0 * taps.sum(), -taps.sum()]])


def test_batch_equals_single_filters_exactly(rng):
    taps = bandpass_taps(201, (8.0, 18.0), FS)
    n = 13
    x = rng.standard_normal((2, n, 300))
    batch = StreamingFIR(taps, n, channels=2, fs_hz=FS)
    yb = np.stack([batch.step(x[:, :, k]) for k in range(300)], -1)
    for i in (0, 5, 12):
        one = StreamingFIR(taps, 1, channels=2, fs_hz=FS)
        y1 = np.stack([one.step(x[:, i : i + 1, k]) for k in range(300)], -1)
        assert np.array_equal(y1[:, 0], yb[:, i])


def test_sensor_noise_statistics_and_reproducibility():
    cfg = SensorConfig(bias_n=0.2, noise_std_n=0.05, resolution_n=0.0, saturation_n=0.0)
    sensor = ForceSensor(cfg)
    noise = NoiseStream([np.random.default_rng(7)], block=1000)
    f = np.concatenate([sensor.measure(np.full(1000, 3.0), noise.take(1000)[0]) for _ in range(50)])
    # 50 000 samples: the mean is within 5 standard errors, the std within 2 %
    assert abs(f.mean() - 3.2) < 5 * 0.05 / np.sqrt(f.size)
    assert f.std() == pytest.approx(0.05, rel=0.02)
    again = NoiseStream([np.random.default_rng(7)], block=1000)
    g = sensor.measure(np.full(1000, 3.0), again.take(1000)[0])
    assert np.array_equal(g, f[:1000])


def test_sensor_quantisation_and_saturation():
    sensor = ForceSensor(
        SensorConfig(bias_n=0.0, noise_std_n=0.0, resolution_n=0.0625, saturation_n=10.0)
    )
    out = sensor.measure(np.array([0.03, 0.04, 1.0, 50.0, -50.0]), np.zeros(5))
    assert np.array_equal(out, [0.0, 0.0625, 1.0, 10.0, -10.0])
    clean = ForceSensor(
        SensorConfig(bias_n=0.0, noise_std_n=0.0, resolution_n=0.0, saturation_n=0.0)
    )
    x = np.array([1.234567, -300.0])
    assert np.array_equal(clean.measure(x, np.ones(2)), x)


def test_noise_batch_equals_single_streams():
    seeds = [3, 4, 5]
    batch = NoiseStream([np.random.default_rng(s) for s in seeds], block=50)
    draws = np.concatenate([batch.take(20) for _ in range(10)], axis=1)
    for i, s in enumerate(seeds):
        one = NoiseStream([np.random.default_rng(s)], block=50)
        assert np.array_equal(
            np.concatenate([one.take(20) for _ in range(10)], axis=1)[0], draws[i]
        )


def test_inactive_noise_streams_do_not_advance():
    a = NoiseStream([np.random.default_rng(1), np.random.default_rng(2)], block=30)
    b = NoiseStream([np.random.default_rng(1), np.random.default_rng(2)], block=30)
    a.take(20)
    a.take(20, active=np.array([True, False]))
    b.take(20)
    assert np.array_equal(a.take(20)[1], b.take(20)[1])


def test_probe_excitation_amplitude_and_off_switch():
    probe = ProbeExcitation(ProbeConfig())
    t = np.arange(1000) / FS
    p, v = probe.command(t)
    assert p.max() - p.min() == pytest.approx(2 * 5e-5, rel=5e-3)
    assert np.mean(p) == pytest.approx(3e-4, abs=1e-9)
    assert np.max(np.abs(v)) == pytest.approx(5e-5 * 2 * np.pi * 20, rel=1e-3)
    off = ProbeExcitation(ProbeConfig(amplitude_m=0.0))
    assert np.all(off.command(t)[0] == 3e-4)
    enc = ProbeExcitation(ProbeConfig(encoder_resolution_m=1e-5))
    assert np.allclose(enc.measure(p) / 1e-5, np.round(enc.measure(p) / 1e-5))


def test_motion_derivative_is_exact():
    m = SurfaceMotion(
        [
            MotionConfig(kind="physiological"),
            MotionConfig(kind="sinusoid"),
            MotionConfig(kind="static"),
        ]
    )
    t = np.linspace(0, 5, 2001)[None].repeat(3, 0)
    z, v = m.evaluate(t)
    h = 1e-6
    zp, _ = m.evaluate(t + h)
    zm, _ = m.evaluate(t - h)
    assert np.allclose(v, (zp - zm) / (2 * h), atol=1e-8)
    assert np.all(z[2] == 0)
    assert np.max(np.abs(z[1])) == pytest.approx(1e-3, rel=1e-4)


def test_motion_jitter_needs_and_uses_the_generator():
    cfg = MotionConfig(kind="physiological", rate_jitter=0.2, amplitude_jitter=0.2)
    with pytest.raises(ValueError, match="rng"):
        SurfaceMotion([cfg])
    a = SurfaceMotion([cfg], [np.random.default_rng(1)])
    b = SurfaceMotion([cfg], [np.random.default_rng(1)])
    c = SurfaceMotion([cfg], [np.random.default_rng(2)])
    assert np.array_equal(a.frequency_hz, b.frequency_hz)
    assert not np.array_equal(a.frequency_hz, c.frequency_hz)
    # harmonics stay harmonics of the jittered heart rate
    f = a.frequency_hz[0]
    assert f[1] == pytest.approx(2 * f[0]) and f[2] == pytest.approx(3 * f[0])


@pytest.mark.parametrize("chunk", [64, None])
def test_block_fir_equals_lfilter_with_state(rng, chunk):
    from softcontact_env.physics.filters import BlockFIR

    taps = bandpass_taps(201, (8.0, 18.0), FS)
    x = rng.standard_normal((2, 3, 20 * 30))
    fir = BlockFIR(taps, n_envs=3, channels=2, block=20, fs_hz=FS, chunk=chunk)
    fir.reset(np.array([0.7, -0.2]))
    y = np.concatenate([fir.run(x[:, :, s : s + 20]) for s in range(0, x.shape[2], 20)], axis=-1)
    # lfilter started from the steady state of the initial values
    zi = signal.lfilter_zi(taps, [1.0])
    ref = np.stack(
        [
            signal.lfilter(
                taps, [1.0], x[c], axis=-1, zi=np.outer([0.7, -0.2][c] * np.ones(3), zi)
            )[0]
            for c in range(2)
        ]
    )
    assert np.max(np.abs(y - ref)) < 1e-12
    assert fir.group_delay_s == pytest.approx(0.1)


def test_block_fir_batch_equals_single_filters_exactly(rng):
    from softcontact_env.physics.filters import BlockFIR

    taps = bandpass_taps(201, (8.0, 18.0), FS)
    n = 70  # more than one 64-row chunk
    x = rng.standard_normal((2, n, 200))
    batch = BlockFIR(taps, n, channels=2, block=20, fs_hz=FS)
    yb = np.concatenate([batch.run(x[:, :, s : s + 20]) for s in range(0, 200, 20)], -1)
    for i in (0, 33, 64, 69):
        one = BlockFIR(taps, 1, channels=2, block=20, fs_hz=FS)
        y1 = np.concatenate([one.run(x[:, i : i + 1, s : s + 20]) for s in range(0, 200, 20)], -1)
        assert np.array_equal(y1[:, 0], yb[:, i])


def test_plain_firwin_band_pass_leaks_dc_which_the_null_removes():
    # the reason for bandpass_taps' DC null: firwin alone passes DC at about -41 dB, i.e. 0.045 N
    # of a 5 N contact force -- about ten times the probe's 20 Hz response (~5 mN band-passed)
    plain = signal.firwin(201, [8.0, 18.0], pass_zero=False, fs=FS)
    assert _gain_db(plain, 0.0) == pytest.approx(-41.0, abs=1.0)
    assert abs(bandpass_taps(201, (8.0, 18.0), FS).sum()) < 1e-15


@pytest.mark.parametrize(("numtaps", "block"), [(101, 20), (5, 12)])
def test_run_block_equals_tick_by_tick(numtaps, block):
    # a block at a time (the PyBullet loop) gives what the same samples give one at a time,
    # also when the block is longer than the filter
    taps = lowpass_taps(numtaps, 8.0, FS)
    one, blk = StreamingFIR(taps, 3), StreamingFIR(taps, 3)
    for f in (one, blk):
        f.reset(np.array([[1.0, 2.0, 3.0]]))
    x = np.random.default_rng(0).normal(size=(1, 3, 7 * block))
    ticks = np.stack([one.step(x[:, :, k]) for k in range(x.shape[2])], axis=-1)
    blocks = np.concatenate(
        [blk.run_block(x[:, :, s : s + block]) for s in range(0, x.shape[2], block)], axis=-1
    )
    np.testing.assert_allclose(blocks, ticks, rtol=0, atol=1e-12)
    # and the two leave the same state behind
    nxt = np.ones((1, 3))
    np.testing.assert_allclose(blk.step(nxt), one.step(nxt), rtol=0, atol=1e-12)
