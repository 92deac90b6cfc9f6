"""The limit and motion compensation: clairvoyant, the motion predictor, the normalised score,
the error budget."""

import numpy as np
import pytest
from scipy import stats

from baselines.motion import FourierMotionEKF
from baselines.policies import centred_rate_limit, make_policy
from baselines.studies.error_budget import ABLATIONS, error_budget
from leaderboard.score import aggregate_scores, episode_scores
from softcontact_env.envs import SoftContactEnv
from softcontact_env.metrics import EpisodeMetrics
from softcontact_env.rollout import rollout


def _rmse(policy: str, scenario: str, seed: int, backend: str = "reduced", **overrides) -> float:
    from baselines.policies import POLICIES

    env = SoftContactEnv(
        scenario,
        backend=backend,
        action_mode=POLICIES[policy].action_mode,
        overrides=overrides or None,
    )
    try:
        pol = make_policy(policy, env)
        obs, info = env.reset(seed=seed)
        pol.reset(info)
        m = EpisodeMetrics(env.scenario.task.dt_s, 1.0)
        while True:
            obs, r, term, trunc, info = env.step(pol.act(obs, info))
            m.add(r, info)
            if term or trunc:
                break
    finally:
        env.close()
    s = m.summary()
    assert not s["unsafe"]
    return s["rmse_n"]


@pytest.mark.parametrize("scenario", ["pulsating_membrane", "cardiac", "random_tissue"])
def test_clairvoyant_beats_oracle_on_every_moving_scenario(scenario):
    seeds = [0, 1] if scenario != "random_tissue" else [1_000_000, 1_000_001]
    for seed in seeds:
        clair = _rmse("clairvoyant", scenario, seed)
        oracle = _rmse("oracle", scenario, seed)
        assert clair < 0.5 * oracle, (scenario, seed, clair, oracle)
    if scenario != "random_tissue":
        # the limit the leaderboard normalises by: within 0.1 N on the moving scenarios
        assert clair < 0.1


def test_centred_rate_limit_centres_a_jump_at_the_rate_limit():
    z = np.r_[np.zeros(50), np.ones(50)]
    out = centred_rate_limit(z, 0.1)
    # the ramp of slope 0.1 per sample is centred on the jump, 5 samples either side
    assert np.allclose(out[:45], 0.0) and np.allclose(out[55:], 1.0)
    steps = np.diff(out[45:55])
    # 0.1 per sample, except the sample of the jump itself, where both limiters move (0.2)
    assert np.allclose(np.delete(steps, 4), 0.1) and steps[4] == pytest.approx(0.2)
    # slow signals pass unchanged
    slow = np.sin(np.linspace(0, 3, 200))
    assert np.array_equal(centred_rate_limit(slow, 0.1), slow)


def _two_fundamentals(t):
    # heartbeat 1.3 Hz with two harmonics + respiration 0.22 Hz (m)
    return (
        0.4e-3 * np.sin(2 * np.pi * 1.3 * t + 0.3)
        + 0.16e-3 * np.sin(2 * np.pi * 2.6 * t + 1.0)
        + 0.06e-3 * np.sin(2 * np.pi * 3.9 * t + 2.0)
        + 0.8e-3 * np.sin(2 * np.pi * 0.22 * t + 0.5)
    )


@pytest.mark.parametrize("noise_m", [0.0, 3.3e-6])
def test_motion_prediction_converges_on_two_fundamentals_with_harmonics(noise_m):
    """Predicting 76 ms ahead (latency + a step + the robot's lag), the error is below 5 % of
    the heartbeat's amplitude (0.4 mm) from 6 s on -- noiseless, and with the sensor noise
    (0.01 N) seen through a 3 000 N/m contact (3.3 um)."""
    rng = np.random.default_rng(0)
    h, ahead = 0.02, 0.076
    ekf = FourierMotionEKF(h)
    err = []
    for n in range(500):
        t = n * h
        ekf.update(t, _two_fundamentals(t) + noise_m * rng.standard_normal())
        err.append(ekf.predict(ahead) - _two_fundamentals(t + ahead))
    err = np.abs(np.array(err))
    assert ekf.periodic and abs(ekf.frequency_hz - 1.3) < 0.05
    assert np.sqrt(np.mean(err[300:] ** 2)) < 0.05 * 0.4e-3
    # and the Fourier model is what does it: the trend alone is several times worse
    trend = FourierMotionEKF(h, acquire_s=100.0)
    terr = []
    for n in range(500):
        t = n * h
        trend.update(t, _two_fundamentals(t) + noise_m * rng.standard_normal())
        terr.append(trend.predict(ahead) - _two_fundamentals(t + ahead))
    assert np.sqrt(np.mean(np.array(terr[300:]) ** 2)) > 3 * np.sqrt(np.mean(err[300:] ** 2))


@pytest.mark.parametrize("bumpless", [True, False])
def test_motion_filter_hands_over_to_a_new_fundamental_without_a_jump(bumpless):
    """A heartbeat plus a 1 mm step of the level 0.1 s before the acquisition (a stiffness edge
    moving the target depth): the hand-over keeps the estimate's value (bumpless), the
    least-squares restart does not (its level read at the end of the window, across the
    step)."""

    def y(t):
        return 0.4e-3 * np.sin(2 * np.pi * 1.3 * t + 0.3) + 1e-3 * (t > 1.9)

    ekf = FourierMotionEKF(0.02, bumpless=bumpless)
    n = 0
    while True:
        ekf.update(n * 0.02, y(n * 0.02))
        n += 1
        if len(ekf.buffer) == int(round(ekf.acquire_s / ekf.dt)) - 1:
            break
    assert not ekf.periodic
    before = ekf.predict(0.0)
    ekf._acquire()
    # (the step drags the grid search off the heartbeat: the spurious kind of acquisition
    # the hand-over must survive)
    assert ekf.periodic
    jump = abs(ekf.predict(0.0) - before)
    if bumpless:
        assert jump < 1e-12
    else:
        assert jump > 0.1 * 0.4e-3


def test_motion_filter_stays_trend_only_without_periodic_content():
    rng = np.random.default_rng(1)
    ekf = FourierMotionEKF(0.02)
    for n in range(400):
        ekf.update(n * 0.02, 1e-3 * (n * 0.02) + 3e-6 * rng.standard_normal())
    assert not ekf.periodic
    # a ramp is predicted by its slope
    assert abs(ekf.predict(0.1) - 1e-3 * (399 * 0.02 + 0.1)) < 2e-5


def _rows(table):
    out = []
    for policy, per_scenario in table.items():
        for scenario, values in per_scenario.items():
            for seed, v in enumerate(values):
                out.append(
                    {
                        "policy": policy,
                        "scenario": scenario,
                        "backend": "reduced",
                        "seed": seed,
                        "rmse_n": v,
                    }
                )
    return out


def test_score_is_0_for_fixed_and_100_for_clairvoyant_and_matches_rliable():
    table = {
        "fixed": {"a": [2.0, 2.2, 1.8, 2.1], "b": [1.0, 1.1, 0.9, 1.2]},
        "clairvoyant": {"a": [0.1, 0.2, 0.1, 0.1], "b": [0.05, 0.05, 0.1, 0.05]},
        "adaptive_rls": {"a": [1.5, 1.4, 1.6, 1.3], "b": [0.8, 0.9, 0.7, 1.0]},
        "mine": {"a": [0.5, 0.9, 0.4, 0.8], "b": [0.3, 1.0, 0.2, 0.5]},
    }
    rows = _rows(table)
    for r, s in zip(rows, episode_scores(rows), strict=True):
        r["score"] = s
        r["entry"] = r["policy"]
    by = {(r["policy"], r["scenario"], r["seed"]): r["score"] for r in rows}
    assert all(by[("fixed", s, k)] == 0.0 for s in "ab" for k in range(4))
    assert all(by[("clairvoyant", s, k)] == pytest.approx(100.0) for s in "ab" for k in range(4))
    # by hand: 100 (RMSE_fixed - RMSE) / (RMSE_fixed - RMSE_clairvoyant), per seed
    mine_a = [
        100 * (f - m) / (f - c)
        for f, m, c in zip(
            table["fixed"]["a"], table["mine"]["a"], table["clairvoyant"]["a"], strict=True
        )
    ]
    assert [by[("mine", "a", k)] for k in range(4)] == pytest.approx(mine_a)
    before = np.random.get_state()[1].copy()  # noqa: NPY002 - what rliable touches
    agg = aggregate_scores(rows, "reduced", ["a", "b"], list(table), reps=500)
    # the caller's global numpy generator is left as it was
    assert np.array_equal(np.random.get_state()[1], before)  # noqa: NPY002
    mat = np.array([[by[("mine", s, k)] for s in "ab"] for k in range(4)])
    # the IQM is the 25 % trimmed mean of all runs x tasks (rliable's definition)
    assert agg["mine"]["iqm"] == pytest.approx(stats.trim_mean(mat.ravel(), 0.25))
    assert agg["mine"]["iqm_low"] <= agg["mine"]["iqm"] <= agg["mine"]["iqm_high"]
    # P(mine > adaptive_rls): Mann-Whitney per task, averaged
    ref = np.array([[by[("adaptive_rls", s, k)] for s in "ab"] for k in range(4)])
    p = np.mean(
        [stats.mannwhitneyu(mat[:, j], ref[:, j], alternative="greater")[0] / 16 for j in range(2)]
    )
    assert agg["mine"]["p_improve"] == pytest.approx(p)
    # reproducible bootstrap
    again = aggregate_scores(rows, "reduced", ["a", "b"], list(table), reps=500)
    assert again["mine"] == agg["mine"]


def test_probability_of_improvement_is_rliables_bit_for_bit():
    """The leaderboard's own P(X > Y) (the bootstrap's hot loop) equals rliable's with ==, on
    random tables with ties, equal columns and single runs."""
    from rliable import metrics

    from leaderboard.score import probability_of_improvement

    rng = np.random.default_rng(0)
    for _ in range(300):
        n, m, tasks = (int(v) for v in rng.integers(1, 12, size=3) % [12, 12, 6] + [0, 0, 1])
        scale = float(rng.choice([1.0, 0.37, 33.3]))
        x = rng.integers(0, 5, size=(n, tasks)) * scale
        y = x.copy() if rng.uniform() < 0.1 else rng.integers(0, 5, size=(m, tasks)) * scale
        expected = metrics.probability_of_improvement(x, y)
        got = probability_of_improvement(x, y)
        assert got == expected and type(got) is type(expected), (x, y, got, expected)


@pytest.mark.slow
def test_error_budget_switches_each_cause_off_with_the_overrides_it_names():
    rows = error_budget(
        "adaptive_rls",
        ("pulsating_membrane",),
        "reduced",
        seeds=1,
        overrides={"task.duration_s": 3.0},
    )
    names = [r["ablation"] for r in rows]
    assert names == ["full", *ABLATIONS]
    by = {r["ablation"]: r for r in rows}
    for name, ov in ABLATIONS.items():
        assert by[name]["overrides"] == {
            k: list(v) if isinstance(v, tuple) else v for k, v in ov.items()
        }
    # the overrides do what the budget says: a static surface, a uniform tissue
    env = SoftContactEnv(
        "pulsating_membrane", backend="reduced", overrides=ABLATIONS["surface motion"]
    )
    env.reset(seed=0)
    _, _, _, _, info = env.step(env.action_space.sample() * 0)
    assert np.all(info["surface_position_ticks"] == 0.0)
    env = SoftContactEnv(
        "pulsating_membrane", backend="reduced", overrides=ABLATIONS["stiffness change"]
    )
    assert env.scenario.tissue.patches == ()
    # removing a cause never makes this policy worse here, and the shares are consistent
    full = by["full"]["rmse_n"]
    for name in ABLATIONS:
        r = by[name]
        assert r["share_n"] == pytest.approx(np.sqrt(max(full**2 - r["rmse_n"] ** 2, 0.0)))
    assert by["stiffness change"]["rmse_n"] < full


def _feed(pol, env, steps: int, k_probe: float | None, rng, t0: int = 0) -> list[float]:
    """Feed ``pol`` synthetic in-contact observations: the probe channel explained by
    ``F = k_probe d`` (clean), or by nothing (``k_probe=None``: noise the model rejects)."""
    lay, t = env.unwrapped.obs_layout, env.unwrapped.scenario.task
    probe = env.unwrapped.scenario.probe
    ticks = lay["probe_force"].stop - lay["probe_force"].start
    out = []
    for n in range(t0, t0 + steps):
        obs = np.zeros(env.observation_space.shape)
        obs[lay["force_filtered"]] = obs[lay["force_raw"]] = t.force_desired_n
        tt = (n * ticks + np.arange(ticks)) * t.dt_s
        d = probe.amplitude_m * np.sin(2 * np.pi * probe.frequency_hz * tt)
        obs[lay["probe_displacement"]] = d
        obs[lay["probe_force"]] = k_probe * d if k_probe else rng.normal(0, 0.2, ticks)
        pol.act(obs.astype(np.float32), {})
        out.append(pol.k_hat)
    return out


def test_predictive_ff_ripple_on_the_arm_stays_near_the_papers_controller():
    """PyBullet, pulsating_membrane, seed 1: the force ripple (> 5 Hz) of predictive_ff within
    1.5x adaptive_rls's. With the motion filter's restart (``bumpless=False``) a spurious
    acquisition near the path's end jumped the command and the force rang (2.9x)."""
    from baselines.policies import POLICIES

    ripple = {}
    for policy in ("predictive_ff", "adaptive_rls"):
        env = SoftContactEnv(
            "pulsating_membrane", backend="pybullet", action_mode=POLICIES[policy].action_mode
        )
        try:
            result = rollout(env, make_policy(policy, env), seed=1)
        finally:
            env.close()
        assert not result.metrics["unsafe"]
        ripple[policy] = result.metrics["ripple_n"]
    assert ripple["predictive_ff"] < 1.5 * ripple["adaptive_rls"], ripple


def test_predictive_ff_assumes_the_stiffest_tissue_within_a_few_loop_delays_of_distrust():
    """Its deadbeat level rings when K_hat < K / 2, so untrusted estimates are held for
    ``fallback_delays`` loop delays only (the paper's controller holds them 0.5 s)."""
    rng = np.random.default_rng(0)
    env = SoftContactEnv("pulsating_membrane", action_mode="gains_ff")
    pol, paper = make_policy("predictive_ff", env), make_policy("adaptive_rls", env)
    step = env.unwrapped.scenario.task.step_dt_s
    loop_delay = pol.latency_s + pol.lag_s + step
    assert pol.fallback_s == pytest.approx(3.0 * loop_delay)
    assert pol.fallback_s < paper.fallback_s
    # the PI-level variant keeps the paper's hold: its loop is the paper's
    assert make_policy("adaptive_rls_ff", env).fallback_s == paper.fallback_s
    for p in (pol, paper):
        p.reset({})
        soft = _feed(p, env, 60, 0.3 * p.k_safe, rng)[-1]
        assert soft < 0.5 * p.k_safe  # it learned the soft tissue
        held = _feed(p, env, int(np.ceil(pol.fallback_s / step)) + 2, None, rng, t0=60)
        assert held[0] == soft  # a rejected step holds the estimate ...
        if p is pol:
            assert held[-1] == pol.k_safe  # ... and after fallback_s assumes the stiffest
        else:
            assert held[-1] == soft  # ... the paper's for 0.5 s
    with pytest.raises(ValueError, match="fallback_delays"):
        make_policy("predictive_ff", env, fallback_delays=0.0)
    env.close()


def _ff_actions(seed=1, **kwargs):
    env = SoftContactEnv(
        "pulsating_membrane",
        backend="reduced",
        action_mode="gains_ff",
        overrides={"task.duration_s": 2.0},
    )
    policy = make_policy("predictive_ff", env, **kwargs)
    return policy, rollout(env, policy, seed, trace=True).trace["action"]


def test_predictive_ff_takes_an_estimator_and_its_default_is_the_papers_rls():
    from baselines.estimators import LockInEstimator, RLSAdaptiveForgetting

    default, a0 = _ff_actions()
    named, a1 = _ff_actions(estimator="rls")
    lockin, a2 = _ff_actions(estimator="lockin")
    assert type(default.estimator) is RLSAdaptiveForgetting
    assert np.array_equal(a0, a1)
    assert isinstance(lockin.estimator, LockInEstimator)
    # on the reduced backend the force channel has no delay to undo
    assert lockin.estimator.force_delay_s == 0.0
    assert not np.array_equal(a0, a2) and np.all(np.isfinite(a2))
    env = SoftContactEnv("pulsating_membrane", backend="reduced", action_mode="gains_ff")
    with pytest.raises(ValueError, match="estimator='nope'"):
        make_policy("predictive_ff", env, estimator="nope")


def test_the_force_channel_delay_each_backend_declares():
    """The lock-in policies are told the backend's sensor delay: none on the reduced
    backend, one tick on the PyBullet arm (its wrist reads the previous tick's contact;
    measured: ``python -m baselines.studies.estimator_bench --diagnose``, -7.1 degrees at 20 Hz)."""
    from baselines.estimators import force_delay_s
    from softcontact_env.backends.pybullet import PyBulletBackend
    from softcontact_env.backends.reduced import ReducedBackend

    assert ReducedBackend.sensor_delay_ticks == 0 and PyBulletBackend.sensor_delay_ticks == 1
    for backend, delay in (("reduced", 0.0), ("pybullet", 1e-3)):
        env = SoftContactEnv("static_cubes", backend=backend)
        try:
            assert force_delay_s(env) == pytest.approx(delay)
            assert make_policy("adaptive_lockin", env).estimator.force_delay_s == pytest.approx(
                delay
            )
            # the paper's RLS takes no delay and is built as before
            assert make_policy("adaptive_rls", env).estimator.n_updates == 0
        finally:
            env.close()


def test_predictive_ff_lockin_is_predictive_ff_with_the_lockin_estimator():
    from baselines.estimators import LockInEstimator

    acts = {}
    for name, kw in (("predictive_ff_lockin", {}), ("predictive_ff", {"estimator": "lockin"})):
        env = SoftContactEnv(
            "pulsating_membrane", action_mode="gains_ff", overrides={"task.duration_s": 1.5}
        )
        pol = make_policy(name, env, **kw)
        assert isinstance(pol.estimator, LockInEstimator)
        acts[name] = rollout(env, pol, 3, trace=True).trace["action"]
        env.close()
    np.testing.assert_array_equal(acts["predictive_ff_lockin"], acts["predictive_ff"])


def test_acquisition_fits_every_frequency_as_lstsq_does():
    """The acquisition's stacked normal-equation fits (``_stacked_lstsq``) equal
    ``np.linalg.lstsq``'s, design by design, on its own frequency grid (to 1e-9 relative),
    and a singular design falls back to lstsq's minimum-norm solution."""
    from baselines.motion import _stacked_lstsq

    ekf = FourierMotionEKF(0.02)
    rng = np.random.default_rng(3)
    t = -np.arange(200)[::-1] * 0.02
    grid = np.arange(0.7, 3.0, 0.2 / (t[-1] - t[0]) / 4)
    designs = ekf._designs(t, grid)
    # the harmonics by angle addition equal sin(k w t), cos(k w t)
    for k in range(1, ekf.harmonics + 1):
        wt = (2 * np.pi * k * grid)[:, None] * t
        assert np.allclose(designs[:, :, 2 * k + 1], np.sin(wt), rtol=0, atol=1e-12)
        assert np.allclose(designs[:, :, 2 * k + 2], np.cos(wt), rtol=0, atol=1e-12)
    y = 1e-3 * np.sin(2 * np.pi * 1.3 * t + 0.4) + 2e-4 * t + rng.normal(0, 2e-5, t.size)
    designs = np.concatenate([designs, designs[:1].copy()])
    designs[-1, :, 4] = designs[-1, :, 0]  # a column repeated: singular
    sols, res = _stacked_lstsq(designs, y)
    for g, design in enumerate(designs):
        sol, r, *_ = np.linalg.lstsq(design, y, rcond=None)
        r = float(r[0]) if r.size else float(np.sum((design @ sol - y) ** 2))
        assert np.allclose(sols[g], sol, rtol=1e-9, atol=1e-12 * np.abs(sol).max()), g
        assert abs(res[g] - r) <= 1e-9 * r, g
    # the best frequency is the heartbeat's grid point
    assert abs(grid[int(np.argmin(res[:-1]))] - 1.3) < 0.2 / 3.8 / 4


@pytest.mark.parametrize("periodic", [False, True])
def test_motion_filter_noise_is_the_discretised_continuous_model(periodic):
    # The trend is a white-jerk model (level, slope, curvature driven by jerk of spectral
    # density jerk_std^2), the phase a white-acceleration one (phase, rate; rate_std^2) and the
    # Fourier coefficients random walks (coef_std^2): F = expm(A h) and Q the noise integrated
    # over one sample, int_0^h expm(A s) L Qc L^T expm(A s)^T ds (Van Loan 1978)
    from scipy.linalg import expm

    f = FourierMotionEKF(1e-2, harmonics=2, jerk_std_m_s3=0.3, rate_std_rad_s2=0.7)
    n, h = f.dim, f.dt
    a = np.zeros((n, n))
    a[0, 1] = a[1, 2] = a[3, 4] = 1.0
    qc = np.zeros((n, n))
    qc[2, 2] = f.jerk_std**2
    if periodic:
        qc[4, 4] = f.rate_std**2
        qc[5:, 5:] = np.eye(n - 5) * f.coef_std**2
    m = expm(np.block([[-a, qc], [np.zeros((n, n)), a.T]]) * h)
    want_q = m[n:, n:].T @ m[:n, n:]
    np.testing.assert_allclose(f._process_noise(periodic), want_q, rtol=1e-9, atol=1e-30)
    np.testing.assert_allclose(f.ekf.F, expm(a * h), rtol=1e-12, atol=1e-15)
