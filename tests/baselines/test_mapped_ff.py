"""``mapped_ff``, the two-pass protocol's reference: with one pass it is
``predictive_ff_lockin``; given the true map it plans the depth along pass 2 as ``clairvoyant``
plans its target; its own map (from pass 1) meets the map's bars on ``static_cubes``."""

import numpy as np
import pytest

from baselines.policies import make_policy
from baselines.policies.privileged import centred_rate_limit
from softcontact_env.envs import SoftContactEnv
from softcontact_env.groundtruth import operating_stiffness, target_trajectory
from softcontact_env.rollout import rollout

TWO = {"task.passes": 2, "task.first_pass_speed_m_s": 0.005}


def test_one_pass_mapped_ff_is_predictive_ff_lockin_bit_for_bit():
    actions = {}
    for name in ("predictive_ff_lockin", "mapped_ff"):
        env = SoftContactEnv("pulsating_membrane", backend="reduced", action_mode="gains_ff")
        steps: list = []
        rollout(
            env, make_policy(name, env), seed=0, before_step=lambda o, i, a, k=steps: k.append(a)
        )
        actions[name] = np.array(steps)
    assert np.array_equal(actions["predictive_ff_lockin"], actions["mapped_ff"])


def _to_pass_two(policy):
    env = policy.env
    obs, info = env.reset(seed=0)
    policy.reset(info)
    while policy.pass_index == 1:
        obs, _, te, tr, info = env.step(policy.act(obs, info))
        assert not (te or tr)
    return env


@pytest.mark.slow  # two-pass episodes, 10-20 s each
def test_with_the_true_map_its_depth_plan_is_the_clairvoyants():
    # on a static scenario the clairvoyant's target is -d*(s(t)) (the operating depth along
    # the path, rate limited with centred jumps); mapped_ff's plan from the true probe
    # stiffness is d = n F_d / ((c + 1) K): for the linear law the two change alike along
    # the path (d* = (F_d - K_p p_0) / ((c + 1) K_p), p_0 / (c + 1) constant)
    env = SoftContactEnv("static_cubes", backend="reduced", action_mode="gains_ff", overrides=TWO)
    sim = env.unwrapped.sim
    env.reset(seed=0)
    # (on target_trajectory's grid of 2 000 points: the cubes' sharp edges fall between
    # grid points, where each interpolates)
    op = operating_stiffness(env.unwrapped.scenario, sim.tissue_configs[0], points=2000)
    truth = lambda s: np.interp(s, op["distance_m"], op["stiffness_probe_n_per_m"])  # noqa: E731
    policy = make_policy("mapped_ff", env, true_map=truth)
    _to_pass_two(policy)
    times = policy._plan_t
    depth = target_trajectory(sim, 0, times)["depth_m"]
    max_step = env.unwrapped.scenario.robot.max_speed_m_s * env.unwrapped.scenario.task.dt_s
    clairvoyant = centred_rate_limit(depth - depth[0], max_step)
    mine = np.array([policy.depth_plan(t) for t in times])
    span = np.ptp(clairvoyant)
    assert span > 1e-4  # the cubes' edges change the depth by tenths of a mm
    # within 1 % of the depth's range at every tick
    np.testing.assert_allclose(mine, clairvoyant, atol=0.01 * span)


@pytest.mark.slow  # two-pass episodes, 10-20 s each
def test_with_the_true_map_it_tracks_near_the_clairvoyant_on_static_cubes():
    # what is left is the loop (the force sample's delay, the PI floor), not the plan:
    # measured 0.337 N against the clairvoyant's 0.269 N and the predictive loop's 1.04 N
    env = SoftContactEnv("static_cubes", backend="reduced", action_mode="gains_ff", overrides=TWO)
    env.reset(seed=0)
    op = operating_stiffness(env.unwrapped.scenario, env.unwrapped.sim.tissue_configs[0])
    truth = lambda s: np.interp(s, op["distance_m"], op["stiffness_probe_n_per_m"])  # noqa: E731
    rmse = {
        name: rollout(env, make_policy(name, env, **kw), seed=0).metrics["rmse_n"]
        for name, kw in (
            ("mapped_ff", {"true_map": truth}),
            ("clairvoyant", {}),
            ("predictive_ff_lockin", {}),
        )
    }
    assert rmse["mapped_ff"] < 1.3 * rmse["clairvoyant"]
    assert rmse["mapped_ff"] < 0.5 * rmse["predictive_ff_lockin"]


@pytest.mark.slow  # two-pass episodes, 10-20 s each
def test_its_own_map_meets_the_bars_on_static_cubes_and_pass_two_gains():
    env = SoftContactEnv("static_cubes", backend="reduced", action_mode="gains_ff", overrides=TWO)
    result = rollout(env, make_policy("mapped_ff", env), seed=0)
    m = result.metrics
    assert not m["unsafe"]
    assert m["map_median_error"] <= 0.05
    assert m["map_edge_error_mm"] <= 1.0
    # (the band is conservative here: 99-100 % on seeds 0-2, the map's median error 0.2-1.6 %)
    assert 0.90 <= m["map_calibration"] <= 1.0
    plain = rollout(env, make_policy("predictive_ff_lockin", env), seed=0).metrics
    assert m["rmse_n"] < 0.6 * plain["rmse_n"]


def test_bad_settings_name_the_argument():
    env = SoftContactEnv("static_cubes", backend="reduced", action_mode="gains_ff", overrides=TWO)
    with pytest.raises(ValueError, match="band_limit"):
        make_policy("mapped_ff", env, band_limit=0.0)
    with pytest.raises(ValueError, match="depth_exponent"):
        make_policy("mapped_ff", env, depth_exponent=-1.0)
    with pytest.raises(ValueError, match="min_window_s"):
        make_policy("mapped_ff", env, min_window_s=5.0)
    with pytest.raises(ValueError, match="history_s"):
        make_policy("mapped_ff", env, history_s=float("nan"))


@pytest.mark.slow  # a two-pass episode's pass 1 on cardiac, ~15 s
def test_the_filter_that_ran_through_pass_one_takes_over_when_priming_finds_no_heartbeat():
    """Priming on too little of pass 1 (0.5 s, against the filter's 2 s acquisition) finds
    no heartbeat; the filter fed pass 1's samples as they came has it, and pass 2 starts with
    it. (The first map, patches alone, made a staircase of cardiac's smooth field whose depth
    errors along pass 1's slide back hid the heartbeat from the primed filter on seed 0;
    with its smooth part the primed filter holds the heartbeat by itself.)"""
    held = {}
    for fallback in (False, True):
        env = SoftContactEnv("cardiac", backend="reduced", action_mode="gains_ff", overrides=TWO)
        policy = make_policy("mapped_ff", env, fallback_motion=fallback, history_s=0.5)
        _to_pass_two(policy)
        held[fallback] = policy.motion.periodic
        if fallback:
            assert policy.motion is policy._pass_one_motion
            # it holds the heartbeat's rate (cardiac: 1.2 Hz)
            assert policy.motion.frequency_hz == pytest.approx(1.2, rel=0.05)
    assert held == {False: False, True: True}
    # with pass 1's last 6 s (the default) the primed filter holds it itself
    env = SoftContactEnv("cardiac", backend="reduced", action_mode="gains_ff", overrides=TWO)
    policy = make_policy("mapped_ff", env)
    _to_pass_two(policy)
    assert policy.motion.periodic and policy.motion is not policy._pass_one_motion
    assert policy.motion.frequency_hz == pytest.approx(1.2, rel=0.05)


@pytest.mark.slow  # two two-pass episodes, ~10 s each
def test_the_gate_restarts_place_the_cubes_edges():
    """Pass 1's gate restarts, paired forward and back, put static_cubes' sharp edges within
    0.1 mm where the samples alone leave each in its 3 mm restart gap (seed 3: the first edge
    0.5 mm early and 0.58 N on pass 2, measured)."""
    env = SoftContactEnv("static_cubes", backend="reduced", action_mode="gains_ff", overrides=TWO)
    m = {
        hints: rollout(env, make_policy("mapped_ff", env, restart_hints=hints), seed=3).metrics
        for hints in (False, True)
    }
    assert m[True]["map_edges"] == m[False]["map_edges"] == 3
    assert m[True]["map_edge_error_mm"] < 0.1 < m[False]["map_edge_error_mm"]
    assert m[True]["rmse_n"] < 0.8 * m[False]["rmse_n"]
    assert not m[True]["unsafe"]
