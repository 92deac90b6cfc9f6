"""Issue 29 item 8: an absurd finite sample (1e154, 1e200) is skipped by the RLS estimators
as a NaN is (the estimate stays as it was, the sample counted), on the numpy update and the
compiled ticks alike; ``estimate_record`` names ``dt`` when it is too coarse."""

import numpy as np
import pytest

from baselines.estimators import (
    RLSAdaptiveForgetting,
    RLSExponentialForgetting,
    RowBatch,
    estimate_record,
)
from baselines.estimators.rls import MAX_ABS_DELTA_M, MAX_ABS_FORCE_N, rls_ticks

RLS = [RLSAdaptiveForgetting, RLSExponentialForgetting]


def _probe(n=3000, dt=1e-3, k=2000.0):
    t = np.arange(n) * dt
    d = 5e-5 * np.sin(2 * np.pi * 20 * t)
    return d, k * d + 0.004 * np.gradient(d, dt)


@pytest.mark.parametrize("cls", RLS)
@pytest.mark.parametrize(
    ("bad_d", "bad_f"),
    [(1e154, 1e154), (1e200, 0.0), (0.0, 1e200), (2 * MAX_ABS_DELTA_M, 0.0), (0.0, -2e4)],
)
def test_an_absurd_sample_is_skipped_the_estimate_held_and_counted(cls, bad_d, bad_f):
    d, f = _probe()
    est, ref = cls(1e-3), cls(1e-3)
    for i in range(1500):
        est.update(d[i], f[i])
        ref.update(d[i], f[i])
    before = (est.stiffness.copy(), est.P.copy())
    est.update(bad_d, bad_f)
    assert np.array_equal(est.stiffness, before[0]) and np.array_equal(est.P, before[1])
    assert int(est.n_skipped) == 1 and int(est.skipped_samples) == 1
    for i in range(1500, d.size):
        est.update(d[i], f[i])
    assert np.isfinite(est.stiffness) and est.stiffness == pytest.approx(2000.0, rel=1e-3)


@pytest.mark.parametrize("cls", RLS)
def test_the_bounds_never_touch_normal_samples_bit_for_bit(cls):
    # the same stream with and without bounds as wide as floats allow: the same bits
    d, f = _probe()
    est, wide = cls(1e-3), cls(1e-3, max_abs_delta_m=1e300, max_abs_force_n=1e300)
    for i in range(d.size):
        est.update(d[i], f[i])
        wide.update(d[i], f[i])
    assert np.array_equal(est.theta, wide.theta) and np.array_equal(est.P, wide.P)
    assert int(est.n_skipped) == 0
    assert np.abs(d).max() < MAX_ABS_DELTA_M / 1e3 and np.abs(f).max() < MAX_ABS_FORCE_N / 1e3


@pytest.mark.parametrize("cls", RLS)
def test_compiled_ticks_skip_an_absurd_sample_as_the_numpy_update_does(cls):
    d, f = _probe(600)
    d, f = d.reshape(3, 200), f.reshape(3, 200)  # 3 rows, one step of 200 ticks
    d[1, 57] = 1e154
    fast, slow = cls(1e-3, batch_shape=(3,)), cls(1e-3, batch_shape=(3,))
    rls_ticks(fast, d, f, compiled=True)
    rls_ticks(slow, d, f, compiled=False)
    assert np.array_equal(fast.theta, slow.theta) and np.array_equal(fast.P, slow.P)
    assert fast.n_skipped.tolist() == slow.n_skipped.tolist() == [0, 1, 0]
    assert np.all(np.isfinite(fast.stiffness))


def test_a_row_batch_skips_an_absurd_sample_as_single_estimators_do():
    d, f = _probe(400)
    singles = [RLSAdaptiveForgetting(1e-3) for _ in range(3)]
    batch = RowBatch([RLSAdaptiveForgetting(1e-3) for _ in range(3)])
    for step in range(0, 400, 20):
        dd = np.tile(d[step : step + 20], (3, 1))
        ff = np.tile(f[step : step + 20], (3, 1))
        if step == 200:
            ff[2, 3] = 1e200
        batch.step(dd, ff)
        for i, s in enumerate(singles):
            assert s.update_ticks(dd[i], ff[i]) == batch.rows[i].update_ticks(dd[i], ff[i])
    assert [int(s.n_skipped) for s in singles] == [0, 0, 1]
    assert np.array_equal(batch.stiffness, [float(s.stiffness) for s in singles])


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [({"max_abs_delta_m": 0.0}, "max_abs_delta_m"), ({"max_abs_force_n": np.nan}, "max_abs_f")],
)
def test_bad_bounds_name_the_argument(kwargs, match):
    with pytest.raises(ValueError, match=match):
        RLSAdaptiveForgetting(1e-3, **kwargs)


@pytest.mark.parametrize("dt", [1.0, 1.0 / 30.0])
def test_estimate_record_with_a_dt_too_coarse_for_the_band_names_dt(dt):
    d, f = _probe(300)
    with pytest.raises(ValueError, match=r"^dt=.*Nyquist"):
        estimate_record(d, f, dt=dt)


def test_estimate_record_reports_the_samples_it_skipped():
    d, f = _probe(3000)
    f = f.copy()
    f[1500] = 1e9  # a glitch: after the band-pass still beyond max_abs_force_n nearby
    out = estimate_record(d, f, dt=1e-3)
    assert out["skipped"].any() and out["skipped"].sum() < 300
    assert np.all(np.isfinite(out["stiffness"]))
    clean = estimate_record(*_probe(3000), dt=1e-3)
    assert not clean["skipped"].any()
