"""The one metrics implementation, against hand-computed values."""

import numpy as np
import pytest

from softcontact_env.metrics import force_metrics

DT = 1e-3


def test_force_metrics_on_a_known_trace():
    # 0.5 s without contact, then 1 s settling (ignored by rmse), then 2 s of F_d + 0.2 N
    f = np.concatenate([np.zeros(500), np.full(1000, 8.0), np.full(2000, 5.2)])
    m = force_metrics(f, 5.0, DT, settle_s=1.0)
    assert m["first_contact_s"] == pytest.approx(0.501)
    assert m["rmse_n"] == pytest.approx(0.2)
    assert m["mae_n"] == pytest.approx(0.2)
    assert m["mean_error_n"] == pytest.approx(0.2)
    assert m["max_overshoot_n"] == pytest.approx(3.0)
    assert m["time_in_band"] == 1.0
    # a constant force has no ripple
    assert m["ripple_n"] < 1e-9


def test_ripple_is_the_rms_of_the_fast_part():
    t = np.arange(3000) * DT
    a = 0.3
    f = 5.0 + 0.5 * np.sin(2 * np.pi * 0.5 * t) + a * np.sin(2 * np.pi * 20.0 * t)
    m = force_metrics(f, 5.0, DT, settle_s=0.0)
    # the 20 Hz part counts (RMS a / sqrt 2), the 0.5 Hz one does not
    assert m["ripple_n"] == pytest.approx(a / np.sqrt(2), rel=0.03)


def test_no_contact_scores_the_error_of_a_zero_force_not_nan_nor_an_error():
    m = force_metrics(np.zeros(100), 5.0, DT)
    # the force stayed 0 against F_d = 5 N at every tick
    assert m["rmse_n"] == m["rmse_all_n"] == m["mae_n"] == 5.0 and m["mean_error_n"] == -5.0
    assert np.isnan(m["ripple_n"]) and np.isnan(m["first_contact_s"])
    assert m["time_in_band"] == 0.0 and m["max_overshoot_n"] == 0.0
    # worse than any trace that touches and tracks within F_d
    assert force_metrics(np.full(100, 1.0), 5.0, DT, settle_s=0.0)["rmse_n"] < m["rmse_n"]


def test_mean_error_is_signed_where_mae_is_not():
    # 2 s at F_d - 0.3 N then 2 s at F_d + 0.1 N: a bias of -0.1 N, a mean |error| of 0.2 N
    f = np.concatenate([np.full(2000, 4.7), np.full(2000, 5.1)])
    m = force_metrics(f, 5.0, DT, settle_s=0.0)
    assert m["mean_error_n"] == pytest.approx(-0.1)
    assert m["mae_n"] == pytest.approx(0.2)
