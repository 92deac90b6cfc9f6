"""The paper's reference method: estimators, stability analysis, policies, the wrapper."""

import gymnasium as gym
import numpy as np
import pytest

import softcontact_env  # noqa: F401  (registers the IDs)
from baselines.estimators import (
    PRESETS,
    BatchLeastSquares,
    KalmanRandomWalk,
    RLSAdaptiveForgetting,
    RLSExponentialForgetting,
)
from baselines.policies import POLICIES, make_policy
from baselines.stability import (
    LoopModel,
    closed_loop_stable,
    critical_ratio,
    critically_damped_gains,
    margins,
)
from baselines.wrappers import StiffnessEstimate
from softcontact_env.envs import SoftContactEnv
from softcontact_env.groundtruth import operating_stiffness

DT = 1e-3
T = np.arange(0, 2.0, DT)


def spring_damper(k, d, amplitude=1.75e-5, freq=20.0, noise=0.0, seed=0):
    """Noise-free (or noisy) probe data from F = K d + D d' (K, D may vary with time)."""
    w = 2 * np.pi * freq
    disp = amplitude * np.sin(w * T)
    force = k * disp + d * amplitude * w * np.cos(w * T)
    if noise:
        force = force + noise * np.random.default_rng(seed).standard_normal(T.size)
    return disp, force


def run(est, disp, force):
    ks, ds = [], []
    for a, b in zip(disp, force, strict=True):
        est.update(a, b)
        ks.append(float(est.stiffness))
        ds.append(float(est.damping))
    return np.array(ks), np.array(ds)


def test_rls_without_forgetting_equals_batch_least_squares():
    rng = np.random.default_rng(0)
    disp = 1.75e-5 * np.sin(2 * np.pi * 20 * T[:1000]) + 2e-6 * rng.standard_normal(1000)
    force = 500 * disp + 1.0 * np.gradient(disp, DT) + 0.002 * rng.standard_normal(1000)
    est = RLSAdaptiveForgetting(DT, p0=1e10, g=0.0, mu_bounds=(1.0, 1.0))
    run(est, disp, force)
    # the RLS starts from d_{-1} = F_{-1} = 0: the same rows as a record with a leading zero
    batch = BatchLeastSquares.fit(np.r_[0.0, disp], np.r_[0.0, force], DT)
    assert np.allclose(est.theta, batch["theta"], rtol=1e-9, atol=0)
    assert float(est.stiffness) == pytest.approx(batch["stiffness"], rel=1e-9)


ESTIMATORS = {
    "rls_adaptive": lambda: RLSAdaptiveForgetting(DT),
    "rls_exp": lambda: RLSExponentialForgetting(DT),
    "kf": lambda: KalmanRandomWalk(DT),
    "batch": lambda: BatchLeastSquares(DT, window=200, refit_every=10),
}


@pytest.mark.parametrize("name", ESTIMATORS)
def test_converges_within_1_percent_in_half_a_second(name):
    k, d = 500.0, 1.0
    disp, force = spring_damper(k, d)
    ks, ds = run(ESTIMATORS[name](), disp, force)
    i = int(0.5 / DT)
    assert np.all(np.abs(ks[i:] / k - 1) < 0.01), name
    assert np.all(np.abs(ds[i:] / d - 1) < 0.01), name


def _std_and_convergence(make, noise=0.002, seeds=range(4)):
    """Steady-state relative std of K_hat before a step 500 -> 1000 N/m at 1.5 s, and the
    time after the step until a one-period moving average stays within 5 %."""
    k = np.where(T < 1.0, 500.0, 1000.0)
    stds, conv = [], []
    for seed in seeds:
        disp, force = spring_damper(k, 0.002 * k, noise=noise, seed=seed)
        ks, _ = run(make(), disp, force)
        stds.append(np.std(ks[600:1000]) / 500)
        avg = np.convolve(ks, np.ones(50) / 50)[: T.size]
        bad = np.flatnonzero(np.abs(avg[1000:] / 1000 - 1) > 0.05)
        conv.append(T[1000 + bad[-1]] - 1.0 if bad.size else 0.0)
    return float(np.mean(stds)), float(np.mean(conv))


@pytest.mark.slow  # ~7 s (make test-all)
def test_adaptive_forgetting_beats_fixed_lambda_at_equal_noise():
    std_a, conv_a = _std_and_convergence(lambda: RLSAdaptiveForgetting(DT))
    # tune lambda so the fixed-forgetting RLS has the same steady-state noise
    lo, hi = 0.9, 0.9999
    for _ in range(14):
        lam = 0.5 * (lo + hi)
        std_e, _ = _std_and_convergence(lambda lam=lam: RLSExponentialForgetting(DT, lam=lam))
        lo, hi = (lam, hi) if std_e > std_a else (lo, lam)
    std_e, conv_e = _std_and_convergence(lambda: RLSExponentialForgetting(DT, lam=lo))
    assert std_e == pytest.approx(std_a, rel=0.1)
    assert conv_a < conv_e, (conv_a, conv_e, lo)


def test_paper_literal_preset_is_available_and_freezes_on_raw_units():
    est = RLSAdaptiveForgetting(DT, preset="paper")
    assert est.e0 == 1.0 and est.g == 1e3 and est.p0 == 1e6 and np.array_equal(est.J, np.eye(2))
    disp, force = spring_damper(2000.0, 4.0, amplitude=5e-5)
    ks, _ = run(est, disp, force)
    assert ks[500] < 100.0  # measured: stalls near 3 N/m (documented in PRESETS)
    assert set(PRESETS) == {"paper", "default"}


@pytest.mark.parametrize("name", ["rls_adaptive", "rls_exp", "kf", "batch"])
def test_no_excitation_no_nan_and_bounded_covariance(name):
    est = ESTIMATORS[name]()
    rng = np.random.default_rng(1)
    for _ in range(20000):  # 20 s with the probe off: zero displacement, sensor noise only
        est.update(0.0, 0.002 * rng.standard_normal())
    assert np.all(np.isfinite(est.stiffness)) and np.all(np.isfinite(est.damping))
    cov = np.asarray(est.covariance)
    if name != "batch":
        assert np.all(np.isfinite(cov)) and np.trace(cov) < 1e6


def test_bad_estimator_parameters_raise():
    with pytest.raises(ValueError, match="mu_bounds"):
        RLSAdaptiveForgetting(DT, mu_bounds=(0.5, 1.2))
    with pytest.raises(ValueError, match="g="):
        RLSAdaptiveForgetting(DT, g=-1.0)
    with pytest.raises(ValueError, match="J="):
        RLSAdaptiveForgetting(DT, J=np.array([[1.0, 0.0], [0.0, -1.0]]))
    with pytest.raises(ValueError, match="dt"):
        RLSAdaptiveForgetting(0.0)
    with pytest.raises(ValueError, match="lam"):
        RLSExponentialForgetting(DT, lam=1.5)
    with pytest.raises(ValueError, match="preset"):
        RLSAdaptiveForgetting(DT, preset="fast")


def test_batched_rls_equals_single_estimators():
    disp, force = spring_damper(700.0, 1.4, noise=0.002)
    disp2, force2 = spring_damper(300.0, 0.6, noise=0.002, seed=3)
    batch = RLSAdaptiveForgetting(DT, batch_shape=(2,))
    for a, b, c, d in zip(disp, force, disp2, force2, strict=True):
        batch.update(np.array([a, c]), np.array([b, d]))
    one = RLSAdaptiveForgetting(DT)
    run(one, disp2, force2)
    assert float(one.stiffness) == pytest.approx(batch.stiffness[1], rel=1e-12)


# -- stability ---------------------------------------------------------------------------
@pytest.mark.slow
def test_ideal_estimate_stable_strong_underestimate_unstable():
    kp, ki = critically_damped_gains()
    assert closed_loop_stable(kp, ki, 1.0)
    assert margins(kp, ki, 1.0)["phase_margin_deg"] > 45
    # the README's stability paragraph (softcontact-repro): K_P = 0.1, K_I = 4.84 1/s, unstable
    # for K_hat / K < 0.280, each to its printed precision
    assert f"{ki:.3g}" == "4.84"
    r_star = critical_ratio(kp, ki)
    assert f"{r_star:.3f}" == "0.280"
    # and it is the stability boundary
    assert not closed_loop_stable(kp, ki, 0.98 * r_star)
    assert closed_loop_stable(kp, ki, 1.02 * r_star)
    # over-estimation never destabilises, it only slows
    assert closed_loop_stable(kp, ki, 20.0)


@pytest.mark.slow
def test_pure_integral_delay_tuning_matches_the_closed_form():
    # s + K_I exp(-s T) has its double real root at K_I T = 1/e; a fast robot and a Pade-4
    # delay approximate that (the no-overshoot criterion sits a few per cent above the
    # double root: just past it the complex pair's overshoot is below the tolerance)
    kp, ki = critically_damped_gains(
        LoopModel(omega_rad_s=5000.0, zeta=1.0, delay_s=0.1, pade_order=4), kp=0.0, tolerance=1e-4
    )
    assert ki == pytest.approx(1 / (np.e * 0.1), rel=0.08)


def _uniform_env(overrides=None):
    ov = {
        "sensor.noise_std_n": 0.0,
        "sensor.resolution_n": 0.0,
        "tissue.patches": (),
        "tissue.background_youngs_modulus_pa": 100e3,
        "task.duration_s": 8.0,
    }
    ov.update(overrides or {})
    return SoftContactEnv("static_cubes", backend="reduced", overrides=ov)


def _bounded(ratio: float) -> bool:
    """Time domain: a constant K_hat = ratio x the true loop stiffness, critically damped
    gains; bounded = safe and quiet over the last 2 s."""
    env = _uniform_env()
    op = operating_stiffness(env.scenario)
    loop = op["stiffness_tool_n_per_m"][0] + op["stiffness_probe_n_per_m"][0]
    kp, ki = critically_damped_gains(LoopModel.from_scenario(env.scenario))
    t = env.scenario.task
    action = env.mapper.from_params(
        ratio * loop / env.scenario.stiffness_scale, kp / t.kp_nominal, ki / t.ki_nominal
    )
    env.reset(seed=0)
    forces = []
    while True:
        _, _, term, trunc, info = env.step(action)
        forces.append(info["force_true_ticks"])
        if term or trunc:
            break
    f = np.concatenate(forces)
    return (not info["unsafe"]) and np.std(f[-2000:]) < 0.2


@pytest.mark.slow
def test_margins_agree_with_the_reduced_backend_in_time():
    model = LoopModel()
    kp, ki = critically_damped_gains(model)
    r_star = critical_ratio(kp, ki, model)
    assert _bounded(1.0) and _bounded(2.0 * r_star)
    assert not _bounded(0.6 * r_star)
    # bisection for the simulated critical ratio: within 20 % of python-control's
    lo, hi = 0.5 * r_star, 2.0 * r_star
    for _ in range(6):
        mid = np.sqrt(lo * hi)
        lo, hi = (lo, mid) if _bounded(mid) else (mid, hi)
    assert np.sqrt(lo * hi) == pytest.approx(r_star, rel=0.2)


def test_bode_figure_written(tmp_path):
    from baselines.stability import bode_figure

    kp, ki = critically_damped_gains()
    bode_figure(kp, ki, (0.15, 1.0, 4.0), path=tmp_path / "bode.png")
    assert (tmp_path / "bode.png").stat().st_size > 10_000


# -- policies ------------------------------------------------------------------------------
def _episode(policy_name, scenario="static_cubes", seed=0, **env_kw):
    mode = POLICIES[policy_name].action_mode
    # the channels a sensing reference reads (baselines.policies.sensing)
    overrides = dict(getattr(POLICIES[policy_name], "channel_overrides", {}))
    env = SoftContactEnv(
        scenario, backend="reduced", action_mode=mode, overrides=overrides, **env_kw
    )
    pol = make_policy(policy_name, env)
    obs, info = env.reset(seed=seed)
    pol.reset(info)
    rows = []
    while True:
        obs, r, term, trunc, info = env.step(pol.act(obs, info))
        rows.append(
            (
                info["time"],
                getattr(pol, "k_hat", np.nan),
                info["stiffness_probe_true"],
                info["force_true"],
                info["unsafe"],
            )
        )
        if term or trunc:
            return np.array(rows, dtype=float), pol


@pytest.mark.parametrize("name", sorted(POLICIES))
def test_every_policy_runs_safely_on_static_cubes(name):
    rows, pol = _episode(name)
    assert not rows[:, 4].any()
    assert rows.shape[0] == 450
    assert pol.privileged == (name in {"oracle", "clairvoyant"})  # the two reading the truth


@pytest.mark.parametrize("scenario", ["static_cubes", "pulsating_membrane"])
def test_adaptive_rls_tracks_the_force_better_than_fixed_gains(scenario):
    # the paper's headline (README tables 2-3, Figs. 8-9): adapting K_hat to the estimated
    # stiffness lowers the force RMSE and MAE against the gains tuned for the stiffest patch,
    # on the static slider and on the pulsating membrane; here on the reduced backend, every
    # seed (measured, seeds 0-2: static 1.18 -> 1.09-1.11 N, pulsating 1.89 -> 1.60-1.67 N)
    from baselines.studies.repro import run_episode

    for seed in range(3):
        fixed = run_episode(scenario, "fixed", seed, "reduced")["metrics"]
        adaptive = run_episode(scenario, "adaptive_rls", seed, "reduced")["metrics"]
        assert not fixed["unsafe"] and not adaptive["unsafe"]
        assert adaptive["rmse_n"] < fixed["rmse_n"], (seed, adaptive, fixed)
        assert adaptive["mae_n"] < fixed["mae_n"], (seed, adaptive, fixed)


def test_adaptive_rls_tracks_the_cube_stiffness():
    rows, _ = _episode("adaptive_rls")
    # over the 0.3 s before each cube edge (and before the end) the estimate averages within
    # 10 % of the truth (the probe's 1 g inertia alone reads 16 N/m low)
    for t_check in (2.3, 4.3, 6.3, 8.8):
        i = np.flatnonzero(rows[:, 0] >= t_check)[0]
        window = rows[i - 15 : i + 1]
        assert np.mean(window[:, 1]) == pytest.approx(rows[i, 2], rel=0.1), window


def test_feed_forward_policy_needs_the_ff_action():
    env = SoftContactEnv("pulsating_membrane", backend="reduced")
    with pytest.raises(ValueError, match="gains_ff"):
        make_policy("adaptive_rls_ff", env)
    with pytest.raises(ValueError, match="policy"):
        make_policy("pid", env)


def test_stiffness_estimate_wrapper():
    env = StiffnessEstimate(gym.make("SoftContact/StaticCubes-v0", backend="reduced"))
    from gymnasium.utils.env_checker import check_env

    check_env(env.unwrapped, skip_render_check=True)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (50,)
    assert obs[-2] == -1.0  # no estimate yet: the softest stiffness
    for _ in range(100):
        obs, *_ = env.step(np.zeros(3, np.float32))
    assert env.observation_space.contains(obs)
    # feature 0 is the action coordinate that selects the estimate: the first cube's probe
    # stiffness
    k = float(env.unwrapped.mapper.stiffness(obs[-2]))
    assert k == pytest.approx(266.7, rel=0.1)
    assert -12.0 < obs[-1] < -1.0  # ln(sigma_K / K): a settled estimate, under 37 %


@pytest.mark.parametrize("estimator", ["rls", "rls_exp", "kf"])
def test_estimate_record_on_raw_data_with_a_static_force_and_slow_motion(estimator):
    from baselines.estimators import estimate_record

    t = np.arange(0, 3.0, DT)
    k, d = 600.0, 1.2
    p = 3e-4 + 5e-5 * np.sin(2 * np.pi * 20 * t)  # probe shaft, raw (with its mean protrusion)
    rate = 5e-5 * 2 * np.pi * 20 * np.cos(2 * np.pi * 20 * t)
    # raw wrist force: 5 N static contact + 2 N of 0.5 Hz motion + the probe's response + noise
    force = 5.0 + 2.0 * np.sin(2 * np.pi * 0.5 * t) + k * (p - 3e-4) + d * rate
    force += 0.002 * np.random.default_rng(0).standard_normal(t.size)
    out = estimate_record(p, force, DT, estimator=estimator)
    assert np.median(out["stiffness"][-1000:]) == pytest.approx(k, rel=0.03)
    assert np.median(out["damping"][-1000:]) == pytest.approx(d, rel=0.1)
    # the estimator named is the one that ran: its forgetting factor (1 for the random-walk
    # Kalman filter, a fixed lambda < 1, an adaptive one that moves)
    mu = out["forgetting"][-1000:]
    if estimator == "kf":
        assert np.all(mu == 1.0)
    elif estimator == "rls_exp":
        assert np.all(mu == mu[0]) and mu[0] < 1.0
    else:
        assert np.ptp(mu) > 0
    with pytest.raises(ValueError, match="shape"):
        estimate_record(p[:10], force[:11], DT)


def test_scale_to_tool_is_the_papers_c():
    from baselines.estimators import scale_to_tool

    assert scale_to_tool(400.0, 6e-3, 2e-3) == pytest.approx(1200.0)
    with pytest.raises(ValueError, match="probe_radius_m"):
        scale_to_tool(400.0, 6e-3, 0.0)


def test_balanced_j_adapts_faster_than_identity_after_a_stiffness_step():
    k = np.where(T < 1.0, 500.0, 1000.0)
    disp, force = spring_damper(k, 0.002 * k)

    def time_to_1_percent(est):
        ks, _ = run(est, disp, force)
        bad = np.flatnonzero(np.abs(ks[1000:] / 1000.0 - 1) > 0.01)
        return (bad[-1] + 1) * DT if bad.size else 0.0

    balanced = time_to_1_percent(RLSAdaptiveForgetting(DT))
    identity = time_to_1_percent(RLSAdaptiveForgetting(DT, J=np.eye(2)))
    assert balanced < 0.5  # 0.35 s measured
    assert identity > 2 * balanced  # J = I: still off by more than 1 % a second later


# whole episodes of both (3-6 s and ~47 s): `make test-slow` runs them, so that `make test`
# stays under 3 minutes on 2 cores
@pytest.mark.slow
@pytest.mark.parametrize("scenario", ["pulsating_membrane", "cardiac"])
def test_adaptive_rls_ff_feed_forward_beats_no_feed_forward(scenario, capsys):
    """The feed-forward adaptive_rls_ff commands is closer to the velocity of the target it
    must follow (at the command's arrival) than no feed-forward at all, correlates with it,
    and tracks the force better than adaptive_rls."""
    import json

    from baselines.studies.ff_diagnostics import main

    assert main(["--scenario", scenario]) == 0
    rows = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert [r["policy"] for r in rows] == ["adaptive_rls", "adaptive_rls_ff"]
    ref, ff = rows
    # without feed-forward the error is the target velocity itself: the bar to clear
    assert ref["vff_error_vs_target_rms_m_s"] == pytest.approx(ref["target_velocity_rms_m_s"])
    # 0.96 on pulsating_membrane since its clamped membrane's amplitude varies along the path
    assert ff["vff_error_vs_target_rms_m_s"] < 0.97 * ff["target_velocity_rms_m_s"]
    assert ff["vff_target_corr"] > 0.5
    assert ff["rmse_n"] < ref["rmse_n"] and not ff["unsafe"]


def test_ff_diagnostics_refuses_a_policy_without_feed_forward(capsys):
    from baselines.studies.ff_diagnostics import main

    assert main(["--policy", "adaptive_rls"]) == 2
    assert "not a feed-forward policy" in capsys.readouterr().err


def test_k_safe_is_the_episode_tissues_stiffest_probe_stiffness_cached_or_not():
    # Policy.k_safe comes from a cache keyed by (scenario, tissue): it must still follow the
    # episode's tissue and equal the uncached ground truth
    from baselines.policies import FixedGains
    from baselines.policies.base import _stiffest_probe

    env = SoftContactEnv("random_tissue", backend="reduced")
    pol = FixedGains(env)
    seen = []
    for seed in (1, 2, 1):
        _, info = env.reset(seed=seed)
        pol.reset(info)
        tissue = env.unwrapped.tissue_config
        truth = float(
            np.max(operating_stiffness(env.unwrapped.scenario, tissue)["stiffness_probe_n_per_m"])
        )
        assert pol.k_safe == truth
        seen.append(pol.k_safe)
    assert seen[0] != seen[1] and seen[0] == seen[2]
    assert _stiffest_probe.cache_info().hits >= 1


@pytest.mark.parametrize("make", [RLSAdaptiveForgetting, RLSExponentialForgetting])
@pytest.mark.parametrize("noise", [0.002, 0.004])
def test_stiffness_variance_is_the_spread_of_the_estimate(make, noise):
    # sigma_K^2 (N/m)^2 after 2 s of a 500 N/m spring with white force noise (N) against the
    # variance of K_hat over the last second: the uncertainty the schedulers observe
    disp, force = spring_damper(500.0, 1.0, noise=noise, seed=3)
    est = make(DT)
    ks, _ = run(est, disp, force)
    spread = np.var(ks[1000:])
    assert 0.5 < spread / float(est.stiffness_variance) < 2.0


def test_stiffness_variance_scales_with_the_noise_variance_at_a_fixed_forgetting():
    # with a fixed lambda, P depends on the displacements only: twice the force noise is
    # four times the running squared residual, so four times sigma_K^2
    out = []
    for noise in (0.002, 0.004):
        disp, force = spring_damper(500.0, 1.0, noise=noise, seed=3)
        est = RLSExponentialForgetting(DT)
        run(est, disp, force)
        out.append(float(est.stiffness_variance))
    assert out[1] / out[0] == pytest.approx(4.0, rel=1e-6)


@pytest.mark.parametrize("make", [RLSAdaptiveForgetting, RLSExponentialForgetting])
def test_rls_error_is_the_a_priori_force_residual_in_newtons(make):
    # on a converged 500 N/m spring with white force noise of 4 mN, the a-priori residual
    # (N) is of the noise's size (sqrt(2) of it measured: the regression sees the noise of
    # two samples)
    disp, force = spring_damper(500.0, 1.0, noise=0.004, seed=3)
    est = make(DT)
    errors = []
    for a, b in zip(disp, force, strict=True):
        est.update(a, b)
        errors.append(float(est.error))
    assert 1.0 < np.std(errors[1000:]) / 0.004 < 2.0
