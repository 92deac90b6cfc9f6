"""Stiffness identification through edges: the lock-in estimator and the estimator bench."""

import numpy as np
import pytest
from scipy import signal

from baselines.estimators import (
    BatchLeastSquares,
    LockInEstimator,
    estimate_record,
    make_estimator,
)
from baselines.studies.estimator_bench import diagnose, evaluate, least_squares_bound
from softcontact_env.physics.filters import bandpass_taps

DT = 1e-3
A = 5e-5  # probe amplitude, m
W = 2 * np.pi * 20.0


def _probe_record(k, c, seconds=3.0, noise=0.0, step_n=0.0, t_step=None, seed=0):
    """Raw displacement and force of F = K d + C d' (+ a force step, + white noise)."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(seconds / DT)) * DT
    d = A * np.sin(W * t + 0.4)
    dd = A * W * np.cos(W * t + 0.4)
    kk = np.broadcast_to(k(t) if callable(k) else k, t.shape)
    f = kk * d + c * dd + 5.0 + noise * rng.standard_normal(t.size)
    if t_step is not None:
        f = f + step_n * (t >= t_step)
    return t, d, f, kk


def _bandpassed(d, f):
    taps = bandpass_taps(201, (8.0, 18.0), 1.0 / DT)
    zi = signal.lfilter_zi(taps, [1.0])
    return (
        signal.lfilter(taps, [1.0], d, zi=zi * d[0])[0],
        signal.lfilter(taps, [1.0], f, zi=zi * f[0])[0],
    )


def test_lockin_equals_the_analytic_complex_stiffness_on_a_pure_sinusoid():
    k, c = 800.0, 0.6
    _, d, f, _ = _probe_record(k, c, seconds=1.0)
    est = LockInEstimator(DT, detrend=None, gate=None)
    for x, y in zip(d, f - 5.0, strict=True):
        est.update(x, y)
    # H = K + j w C, exactly (a whole number of periods of a pure sinusoid)
    assert est.complex_stiffness == pytest.approx(k + 1j * W * c, rel=1e-9)
    assert est.stiffness == pytest.approx(k, rel=1e-9)
    assert est.damping == pytest.approx(c, rel=1e-9)


@pytest.mark.parametrize("name", ["rls", "rls_exp", "kf", "lockin"])
def test_every_estimator_recovers_k_and_d_on_noisy_spring_damper_data(name):
    k, c = 1000.0, 0.5
    _, d, f, _ = _probe_record(k, c, seconds=4.0, noise=0.01)
    out = estimate_record(d, f, DT, estimator=name)
    tail = slice(-1500, None)
    assert np.median(out["stiffness"][tail]) == pytest.approx(k, rel=0.03)
    assert np.median(out["damping"][tail]) == pytest.approx(c, rel=0.3)


def test_batch_least_squares_recovers_k_and_d():
    k, c = 1000.0, 0.5
    _, d, f, _ = _probe_record(k, c, seconds=2.0, noise=0.01)
    db, fb = _bandpassed(d, f)
    fit = BatchLeastSquares.fit(db[300:], fb[300:], DT)
    assert fit["stiffness"] == pytest.approx(k, rel=0.02)
    assert fit["damping"] == pytest.approx(c, rel=0.3)


def _time_to_5pct(k_hat, k_true, start):
    rel = np.abs(k_hat / k_true - 1.0)
    hold = 200
    for j in range(start, rel.size - hold):
        if (rel[j : j + hold] <= 0.05).all():
            return (j - start) * DT
    return np.inf


def test_after_a_stiffness_step_with_a_force_step_the_lockin_reconverges_faster_than_rls():
    """K doubles at 1.5 s together with a 2 N force step (a sharp edge); sensor noise 0.01 N."""
    t, d, f, kk = _probe_record(
        lambda t: np.where(t < 1.5, 500.0, 1000.0),
        0.3,
        seconds=3.5,
        noise=0.01,
        step_n=2.0,
        t_step=1.5,
    )
    db, fb = _bandpassed(d, f)
    times = {}
    for name in ("rls", "lockin"):
        est = make_estimator(name, DT)
        k = np.empty(t.size)
        for i in range(t.size):
            est.update(db[i], fb[i])
            k[i] = float(est.stiffness)
        times[name] = _time_to_5pct(k, kk, int(1.5 / DT))
        # the paper's estimator swings far off scale meanwhile; the gated lock-in holds
        if name == "lockin":
            assert np.all(k[int(1.5 / DT) : int(1.7 / DT)] < 1.2 * 1000.0)
    assert times["lockin"] < times["rls"]
    assert times["lockin"] < 0.8


def test_the_bound_matches_a_monte_carlo_spread_of_batch_least_squares():
    k, n, sigma = 400.0, 200, 0.01
    ks = []
    rng = np.random.default_rng(3)
    t = np.arange(n) * DT
    d = A * np.sin(W * t)
    for _ in range(3000):
        f = k * d + sigma * rng.standard_normal(n)
        # least squares of F on d alone: the bound's model
        ks.append(float(d @ f / (d @ d)))
    spread = np.std(ks) / k
    assert spread == pytest.approx(least_squares_bound(sigma, k, A, n), rel=0.05)


def test_bench_metrics_on_a_synthetic_record():
    """evaluate() on a hand-made record: a perfect estimate re-converges at once and has no
    error; one that lags 0.25 s re-converges after 0.25 s."""
    t = np.arange(4000) * DT
    k = np.where(t < 2.0, 300.0, 600.0)
    rec = {
        "dt": DT,
        "k_true": k,
        "in_contact": np.ones(t.size, dtype=bool),
        "sigma": 0.01,
        "amplitude": A,
    }
    perfect = evaluate(k.copy(), rec)
    assert perfect["t_5pct_s"] == 0.0 and perfect["edge_err"] == 0.0 and perfect["flat_err"] == 0.0
    lag = np.r_[np.full(250, 300.0), k[:-250]]
    late = evaluate(lag, rec)
    assert late["t_5pct_s"] == pytest.approx(0.25, abs=2e-3)
    assert late["edges_converged"] == late["edges"] == 1
    # the bound over the default 0.2 s of memory on the softest flat (300 N/m)
    assert late["bound"] == pytest.approx(least_squares_bound(0.01, 300.0, A, 200))
    assert evaluate(lag, rec, memory_s=0.4)["bound"] == pytest.approx(
        least_squares_bound(0.01, 300.0, A, 400)
    )


def test_lockin_undoes_a_known_force_delay():
    """A force channel one tick late mixes the damping into K (K cos wT + w C sin wT); told
    the delay, the lock-in is exact again."""
    k, c = 800.0, 1.6
    _, d, f, _ = _probe_record(k, c, seconds=1.0)
    late = np.r_[f[:1], f[:-1]] - 5.0  # F_k reported at tick k + 1
    plain = LockInEstimator(DT, detrend=None, gate=None)
    told = LockInEstimator(DT, detrend=None, gate=None, force_delay_s=DT)
    for x, y in zip(d[1:], late[1:], strict=True):
        plain.update(x, y)
        told.update(x, y)
    wt = W * DT
    assert plain.stiffness == pytest.approx(k * np.cos(wt) + W * c * np.sin(wt), rel=1e-6)
    assert told.stiffness == pytest.approx(k, rel=1e-6)
    assert told.damping == pytest.approx(c, rel=1e-6)


@pytest.mark.parametrize("bad", [-1e-3, 0.05, float("nan"), True])
def test_lockin_rejects_a_bad_force_delay(bad):
    with pytest.raises(ValueError, match="force_delay_s"):
        LockInEstimator(DT, force_delay_s=bad)


def test_lockin_gate_reopens_when_the_residual_level_rises_for_good():
    """K quadruples at 1 s and the force's noise grows tenfold with it and stays (as in a
    force loop that grows busier on stiffer tissue; raw channels, white noise): gated for
    ever (max_gate_s=None) the lock-in never sees a clean period again and holds the old K;
    with max_gate_s it takes the new level as clean after 0.3 s and follows the new K."""
    rng = np.random.default_rng(5)
    t = np.arange(int(2.5 / DT)) * DT
    kk = np.where(t < 1.0, 500.0, 2000.0)
    d = A * np.sin(W * t)
    f = kk * d + np.where(t < 1.0, 0.002, 0.02) * rng.standard_normal(t.size)
    out = {}
    for name, max_gate in (("reopens", 0.3), ("never", None)):
        est = LockInEstimator(DT, max_gate_s=max_gate)
        k, clean = np.empty(t.size), np.empty(t.size)
        for i, (x, y) in enumerate(zip(d, f, strict=True)):
            est.update(x, y)
            k[i], clean[i] = float(est.stiffness), float(est._clean)
        out[name] = (k[-1], clean[int(1.1 / DT) :].max())
    assert out["never"][1] < 50  # not one clean period (50 ticks) after the jump
    assert out["never"][0] == pytest.approx(500.0, rel=0.02)
    assert out["reopens"][1] == 400  # the full window again
    assert out["reopens"][0] == pytest.approx(2000.0, rel=0.05)


def test_bench_diagnose_separates_a_sensor_delay_from_tool_motion():
    """diagnose() on a hand-made flat: the wrist reads the contact force one tick late and
    the tool face moves 1 % of the probe in phase; it reports both and their biases."""
    n, k, kt = 3000, 500.0, 1500.0
    t = np.arange(n) * DT
    d = A * np.sin(W * t)
    z = 0.01 * d
    contact = k * (d - z) - kt * z
    wrist = np.r_[contact[:1], contact[:-1]]
    rec = {
        "dt": DT,
        "excitation_hz": 20.0,
        "k_true": np.full(n, k),
        "k_tool": np.full(n, kt),
        "in_contact": np.ones(n, dtype=bool),
        "disp_raw": d,
        "force_raw": wrist,
        "force_true": contact,
        "tool_z": z,
        "inertia": 0.0,
        "amplitude": A,
        "sigma": 0.01,
        "force_delay_s": DT,
    }
    out = diagnose(rec)
    assert out["sensor_lag_deg"] == pytest.approx(-np.degrees(W * DT), abs=0.05)
    assert out["tool_motion"] == pytest.approx(0.01, rel=1e-3)
    assert out["bias_tool"] == pytest.approx(-0.04, rel=1e-3)
    assert out["bias_contact"] == pytest.approx(-0.04, rel=1e-3)
    assert out["bias_wrist_undelayed"] == pytest.approx(-0.04, rel=1e-3)
    assert out["bias_wrist"] == pytest.approx(0.96 * np.cos(W * DT) - 1.0, rel=1e-3)
    assert out["amplitude_ratio"] == pytest.approx(1.0, rel=1e-3)
    assert out["noise_ratio"] < 0.01


def _closed_loop_probe_samples(cases, steps=300):
    """Each step's band-passed probe displacement and force (the lock-in's input) of
    closed-loop adaptive_lockin episodes, (cases, steps, ticks)."""
    from leaderboard.episodes import _make_env, _make_policy
    from leaderboard.suite import EpisodeTask

    ds, fs, est = [], [], None
    for scenario, seed in cases:
        task = EpisodeTask("adaptive_lockin", scenario, "reduced", seed)
        env = _make_env(task)
        policy, _ = _make_policy(task, env)
        obs, info = env.reset(seed=seed)
        policy.reset(info)
        layout, d, f = env.unwrapped.obs_layout, [], []
        for _ in range(steps):
            d.append(obs[layout["probe_displacement"]].astype(float))
            f.append(obs[layout["probe_force"]].astype(float))
            obs, _, term, trunc, info = env.step(policy.act(obs, info))
            assert not (term or trunc)
        ds.append(d)
        fs.append(f)
        est = policy.estimator
    return np.array(ds), np.array(fs), est


@pytest.mark.parametrize("gate", ["policy's", None])
def test_compiled_lockin_ticks_equal_the_numpy_update(gate, monkeypatch):
    """baselines.estimators.lockin_ticks (one kernel call a step) against the numpy update
    tick by tick, on closed-loop samples of three scenarios: one estimator (update_ticks)
    and a batch of three, every running attribute, the step's largest error and the
    stiffness after every step equal bit for bit, and the gate closed on some ticks."""
    import copy

    from baselines import estimators as E
    from baselines.estimators import lockin

    d, f, est = _closed_loop_probe_samples(
        [("cardiac", 0), ("random_tissue", 1001), ("static_cubes", 3)]
    )
    if gate is None:
        est = copy.deepcopy(est)
        est.gate = None
    keys = (*lockin._LOCKIN_ROW_STATE, *lockin._LOCKIN_SHARED_STATE)
    closed = 0
    for rows in ((), (3,)):
        fast, slow = copy.deepcopy(est), copy.deepcopy(est)
        for e in (fast, slow):
            e.batch_shape = rows
            e.reset()
        for k in range(d.shape[1]):
            dk, fk = (d[0, k], f[0, k]) if rows == () else (d[:, k], f[:, k])
            monkeypatch.setattr(E, "COMPILED_TICKS", True)
            if rows == ():
                w_fast = fast.update_ticks(dk, fk)
            else:
                w_fast = E.lockin_ticks(fast, dk, fk)
                assert w_fast is not None
            monkeypatch.setattr(E, "COMPILED_TICKS", False)
            if rows == ():
                w_slow = slow.update_ticks(dk, fk)
            else:
                w_slow = np.zeros(3)
                for a, b in zip(dk.T, fk.T, strict=True):
                    slow.update(a, b)
                    w_slow = np.where(np.abs(slow.error) > w_slow, np.abs(slow.error), w_slow)
            assert np.array_equal(w_fast, w_slow), (rows, k)
            for key in keys:
                x, y = np.asarray(getattr(fast, key)), np.asarray(getattr(slow, key))
                assert x.dtype == y.dtype and x.shape == y.shape, (rows, k, key)
                assert np.array_equal(x, y), (rows, k, key)
            assert np.array_equal(fast.stiffness, slow.stiffness), (rows, k)
            closed += int(np.sum(fast.gated))
    assert (closed > 0) == (gate is not None)


@pytest.mark.parametrize("name", ["lockin", "rls", "kf"])
def test_update_ticks_refuses_samples_of_unequal_length_before_any_update(name):
    # (the compiled kernels must not read past the shorter one; the numpy path's zip used
    # to update on the common samples first)
    est = LockInEstimator(dt=DT) if name == "lockin" else make_estimator(name, dt=DT)
    with pytest.raises(ValueError, match="delta has 20 samples and force 15"):
        est.update_ticks(np.zeros(20), np.zeros(15))
    assert est.n_updates == 0


def test_window_s_is_the_window_the_estimate_rests_on():
    est = LockInEstimator(DT)
    assert est.window_s == 0.0
    t, d, f, _ = _probe_record(1000.0, 2.0, seconds=0.12)
    for dk, fk in zip(*_bandpassed(d, f), strict=True):
        est.update(dk, fk)
    # 120 clean ticks: two whole periods of 50
    assert est.window_s == pytest.approx(0.1)
    for dk, fk in zip(*_bandpassed(*_probe_record(1000.0, 2.0, seconds=1.0)[1:3]), strict=True):
        est.update(dk, fk)
    assert est.window_s == pytest.approx(est.periods / est.f0)
