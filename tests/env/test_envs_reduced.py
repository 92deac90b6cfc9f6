"""The registered environments on the reduced backend: API, determinism, rewards, vector env."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import softcontact_env
from softcontact_env.config import load_scenario
from softcontact_env.envs import SoftContactEnv, SoftContactVectorEnv

IDS = softcontact_env.ENV_IDS


def test_ids_registered():
    assert set(IDS) == {
        "SoftContact/StaticCubes-v0",
        "SoftContact/PulsatingMembrane-v0",
        "SoftContact/Cardiac-v0",
        "SoftContact/RandomTissue-v0",
        "SoftContact/ArrhythmicHeart-v0",
    }
    for env_id in IDS:
        spec = gym.spec(env_id)
        assert spec.max_episode_steps is None  # the env truncates itself (duration_s)
        assert isinstance(spec.entry_point, str)


@pytest.mark.parametrize("env_id", IDS)
def test_gymnasium_check_env(env_id):
    env = gym.make(env_id, backend="reduced", duration_s=1.0)
    check_env(env.unwrapped, skip_render_check=True)
    env.close()


@pytest.mark.parametrize("env_id", IDS)
def test_sb3_check_env(env_id):
    from stable_baselines3.common.env_checker import check_env as sb3_check

    env = SoftContactEnv(softcontact_env.SCENARIO_IDS[env_id], backend="reduced", duration_s=1.0)
    sb3_check(env, warn=True)


def _rollout(env, seed, n_steps, action_fn):
    obs, _ = env.reset(seed=seed)
    out = [obs]
    for k in range(n_steps):
        obs, r, term, trunc, info = env.step(action_fn(k))
        out.append(np.concatenate([obs, [r, info["force_true"], info["stiffness_probe_true"]]]))
        if term or trunc:
            break
    return out


@pytest.mark.parametrize("env_id", IDS)
def test_same_seed_same_rollout(env_id):
    space = gym.spaces.Box(-1, 1, (3,), np.float32)
    space.seed(3)
    actions = [space.sample() for _ in range(60)]
    a = _rollout(gym.make(env_id, backend="reduced"), 7, 60, lambda k: actions[k])
    b = _rollout(gym.make(env_id, backend="reduced"), 7, 60, lambda k: actions[k])
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        assert np.array_equal(x, y)
    c = _rollout(gym.make(env_id, backend="reduced"), 8, 60, lambda k: actions[k])
    assert not all(np.array_equal(x, y) for x, y in zip(a, c, strict=False))


@pytest.mark.parametrize("env_id", IDS)
def test_reward_terms_follow_the_documented_formula(env_id, check_reward):
    # each term recomputed from the per-tick true force and the (clipped) actions
    env = gym.make(env_id, backend="reduced", duration_s=2.0)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    prev = np.zeros(3)
    rates = []
    for _ in range(100):
        action = rng.uniform(-1.5, 1.5, 3).astype(np.float32)  # some out of range: clipped
        obs, reward, term, trunc, info = env.step(action)
        terms = check_reward(env, action, prev, reward, info)
        rates.append(terms["action_rate"])
        prev = action
        assert env.observation_space.contains(obs)
        if term or trunc:
            break
    assert min(rates) < 0  # the action term was exercised


def test_overshoot_and_unsafe_terms_follow_the_formula_with_other_weights(check_reward):
    overrides = {
        "task.force_max_n": 6.0,
        "task.overshoot_tolerance_n": 0.2,
        "task.weight_overshoot": 2.5,
        "task.weight_action_rate": 0.3,
        "task.weight_unsafe": 7.0,
    }
    env = gym.make("SoftContact/StaticCubes-v0", backend="reduced", overrides=overrides)
    env.reset(seed=0)
    # a badly under-estimated stiffness with aggressive gains overshoots, then rams the tissue
    ram = env.unwrapped.mapper.from_params(50.0, 4.0, 4.0)
    prev, overshoots = np.zeros(3), []
    for k in range(450):
        action = ram if k % 2 else 0.9 * ram
        _, reward, term, _, info = env.step(action)
        overshoots.append(check_reward(env, action, prev, reward, info)["overshoot"])
        prev = action
        if term:
            break
    # w_u plus one per step not played
    steps_left = env.unwrapped.scenario.task.max_episode_steps - (k + 1)
    assert term and info["unsafe"] and info["reward_unsafe"] == -(7.0 + steps_left)
    assert min(overshoots) < 0


@pytest.mark.parametrize("path", ["auto", "reference"])
@pytest.mark.parametrize("env_id", ["SoftContact/StaticCubes-v0", "SoftContact/RandomTissue-v0"])
def test_vector_env_equals_single_envs(env_id, path):
    # the compiled rows (the default at N = 5) or the batched numpy loop
    n, steps = 5, 40
    venv = gym.make_vec(
        env_id,
        num_envs=n,
        vectorization_mode="vector_entry_point",
        backend="reduced",
        duration_s=0.5,
        step_path=path,
    )
    assert isinstance(venv.unwrapped, gym.vector.VectorEnv)
    assert venv.unwrapped.sim.step_path == ("compiled" if path == "auto" else path)
    rng = np.random.default_rng(1)
    actions = rng.uniform(-1, 1, (steps, n, 3)).astype(np.float32)
    obs_v, _ = venv.reset(seed=100)
    trace_v = [obs_v]
    rewards_v, dones_v = [], []
    for k in range(steps):
        o, r, te, tr, _ = venv.step(actions[k])
        trace_v.append(o)
        rewards_v.append(r)
        dones_v.append(te | tr)
    for i in range(n):
        env = gym.make(env_id, backend="reduced", duration_s=0.5)
        o, _ = env.reset(seed=100 + i)
        assert np.array_equal(o, trace_v[0][i])
        need_reset = False
        for k in range(steps):
            if need_reset:  # NEXT_STEP autoreset: this step's action is ignored
                o, _ = env.reset()
                r = 0.0
                need_reset = False
            else:
                o, r, te, tr, _ = env.step(actions[k, i])
                need_reset = te or tr
                assert dones_v[k][i] == need_reset
            assert np.array_equal(o, trace_v[k + 1][i]), (i, k)
            assert r == rewards_v[k][i]


@pytest.mark.parametrize("rows", [True, False])
def test_an_env_is_the_same_alone_and_beside_tissues_with_depth_structure(rows):
    """random_tissue seeds 0-3 in one vector env, whole episodes with their fixed gains: seed
    2's tissue has neither
    layer nor nodule while its neighbours have them, and it must step exactly as it does
    alone (``E_eff = E_s`` where no depth term acts, not ``1 / (1 / E_s)``: they differ in the
    last bit, and the true contact force of seeds 2 and 3 differed from steps 6 and 65)."""
    from baselines.policies import make_policy

    n = 4
    # each env's fixed-gain action (tuned for the stiffest tissue on its path)
    action = []
    for i in range(n):
        env = SoftContactEnv("random_tissue", backend="reduced")
        obs, info = env.reset(seed=i)
        policy = make_policy("fixed", env)
        policy.reset(info)
        action.append(policy.act(obs, info))
    action = np.array(action, dtype=np.float32)
    # the compiled rows (the default) or the batched numpy loop
    venv = SoftContactVectorEnv(
        n, "random_tissue", backend="reduced", step_path="compiled" if rows else "reference"
    )
    obs_v, _ = venv.reset(seed=0)
    trace, forces = [obs_v], [None]
    done = np.zeros(n, dtype=bool)
    while not done.all():
        o, _, te, tr, info = venv.step(action)
        trace.append(o)
        forces.append(info["force_true_ticks"])
        done |= te | tr
    structured = []
    for i in range(n):
        env = SoftContactEnv("random_tissue", backend="reduced")
        o, _ = env.reset(seed=i)
        tissue = env.tissue_config
        structured.append(bool(tissue.layers or tissue.nodules))
        assert np.array_equal(o, trace[0][i])
        for k in range(1, len(trace)):
            o, _, te, tr, info = env.step(action[i])
            assert np.array_equal(o, trace[k][i]), (i, k)
            # the true contact force (the leaderboard's metrics), tick by tick
            assert np.array_equal(info["force_true_ticks"], forces[k][i]), (i, k)
            if te or tr:
                break
    # the case in question: plain and structured tissues in one batch
    assert not all(structured) and any(structured), structured


def _oracle_episode(env_id, **kw):
    env = gym.make(env_id, backend="reduced", **kw)
    base = env.unwrapped
    obs, info = env.reset(seed=0)
    k_true = 500.0
    rows = []
    while True:
        obs, r, term, trunc, info = env.step(base.mapper.from_params(k_true))
        if info["stiffness_probe_true"] > 0:
            k_true = info["stiffness_probe_true"]
        rows.append(
            (
                info["time"],
                info["lateral_position"],
                info["force_true"],
                info["unsafe"],
                info["stiffness_probe_true"],
                info["stiffness_tool_true"],
            )
        )
        if term or trunc:
            return np.array(rows, dtype=float)


def test_oracle_gains_hold_the_force_within_5_percent_before_each_cube_edge():
    rows = _oracle_episode("SoftContact/StaticCubes-v0")
    assert not rows[:, 3].any()
    fd = 5.0
    # just before each cube edge (x = 20, 40, 60 mm from the start at 5 mm) and at the end
    for edge in (0.015, 0.035, 0.055, 0.070):
        k = np.flatnonzero(rows[:, 1] <= edge - 0.002)[-1]
        assert abs(rows[k, 2] - fd) < 0.05 * fd, (edge, rows[k])


def test_true_stiffness_on_each_cube_is_sneddons_closed_form():
    # the linear law's local stiffness is Sneddon's flat punch K = 2 a E / (1 - nu^2) of the
    # cube under the tool centre: a = r for the probe, a = R for the tool, whatever the depth
    rows = _oracle_episode("SoftContact/StaticCubes-v0")
    sc = load_scenario("static_cubes")
    nu, r, big_r = sc.tissue.poisson_ratio, sc.probe.radius_m, sc.tool.radius_m
    x0 = sc.task.path_start_m[0]
    moduli = {p.name: p.youngs_modulus_pa for p in sc.tissue.patches}
    # the middle of each cube's flat along the path (cubes 20 mm wide, centres 10..70 mm)
    for name, x in (("C1", 0.008), ("C2", 0.030), ("C3", 0.050), ("C4", 0.068)):
        k = np.flatnonzero(np.abs(rows[:, 1] - (x - x0)) < 2e-3)
        assert k.size >= 5, name
        e = moduli[name]
        assert np.allclose(rows[k, 4], 2 * r * e / (1 - nu**2), rtol=1e-9, atol=0), name
        assert np.allclose(rows[k, 5], 2 * big_r * e / (1 - nu**2), rtol=1e-9, atol=0), name
    # the README's "model exact" column of the stiffness validation: 267, 533, 1067, 400 N/m
    assert np.round(2 * r * np.array([50e3, 100e3, 200e3, 75e3]) / (1 - nu**2)).tolist() == [
        267,
        533,
        1067,
        400,
    ]


def test_contact_loss_terminates_after_the_timeout_and_not_before_first_contact(check_reward):
    env = gym.make(
        "SoftContact/StaticCubes-v0",
        backend="reduced",
        action_mode="gains_ff",
        overrides={"task.start_height_m": 0.006},  # an approach longer than the timeout
    )
    env.reset(seed=0)
    m, t = env.unwrapped.mapper, env.unwrapped.scenario.task
    press = m.from_params(533.0)
    forces = []
    prev = np.zeros(4)
    for _ in range(60):  # 1.2 s: the approach, then contact
        _, r, term, _, info = env.step(press)
        assert not term
        forces.append(info["force_true_ticks"])
        check_reward(env, press, prev, r, info)
        prev = press
    f = np.concatenate(forces)
    first = np.flatnonzero(f > 0)[0] * t.dt_s
    assert first > t.contact_loss_timeout_s and f[-1] > 0
    # then pull away: stiff estimate, weak gains, full feed-forward away from the tissue
    away = m.from_params(1e9, 1e-9, 1e-9, 1e3)
    step_end = [info["time"]]
    while True:
        _, r, term, trunc, info = env.step(away)
        forces.append(info["force_true_ticks"])
        step_end.append(info["time"])
        check_reward(env, away, prev, r, info)
        prev = away
        if term or trunc:
            break
    assert term and info["unsafe"] and info["unsafe_contact_loss"]
    assert not info["unsafe_overforce"] and not info["unsafe_nonfinite"]
    f = np.concatenate(forces)
    last_contact = (np.flatnonzero(f > 0)[-1] + 1) * t.dt_s
    # ended on the step in which the contact had been lost for longer than the timeout
    assert step_end[-1] - last_contact > t.contact_loss_timeout_s
    assert step_end[-2] - last_contact <= t.contact_loss_timeout_s + 1e-9


@pytest.mark.parametrize("state,value", [("z", np.nan), ("v", -np.inf)])
def test_a_non_finite_state_terminates_as_unsafe_with_a_finite_observation(
    state, value, check_reward
):
    env = gym.make("SoftContact/StaticCubes-v0", backend="reduced")
    env.reset(seed=0)
    action = env.unwrapped.mapper.from_params(533.0)
    prev = np.zeros(3)
    for _ in range(60):
        _, r, term, _, info = env.step(action)
        check_reward(env, action, prev, r, info)  # it follows the episode's first contact
        prev = action
        assert not term
    # a diverged robot: position NaN (the tissue then reads no contact, no over-force), or
    # velocity -inf (it plunges: an infinite force)
    getattr(env.unwrapped.sim, state)[0] = value
    with np.errstate(invalid="ignore"):
        obs, r, term, trunc, info = env.step(action)
    assert term and not trunc and info["unsafe"] and info["unsafe_nonfinite"]
    assert not np.isfinite(info["tool_position"])
    assert np.all(np.isfinite(obs)) and env.observation_space.contains(obs)
    if state == "z":
        assert not info["unsafe_overforce"] and not info["unsafe_contact_loss"]
    else:  # the infinite force counts as 10 F_max in the reward, which stays finite
        assert not np.all(np.isfinite(info["force_true_ticks"]))
    terms = check_reward(env, action, action, r, info)
    assert np.isfinite(r) and terms["unsafe"] < 0


def test_observation_is_the_documented_layout_of_measured_signals():
    # every entry rebuilt from what a real robot measures (the raw sensor force, the probe
    # shaft encoder, the tool velocity, the actions sent), with the env's filters run as
    # lfilter from rest: nothing else (no ground truth) can be in the observation
    from scipy import signal

    from softcontact_env.physics.filters import bandpass_taps, lowpass_taps

    env = gym.make("SoftContact/StaticCubes-v0", backend="reduced")
    sc = env.unwrapped.scenario
    t, fl, T = sc.task, sc.filters, sc.task.decision_ticks
    fs = 1.0 / t.dt_s
    lp_taps = lowpass_taps(fl.control_numtaps, fl.control_cutoff_hz, fs)
    bp_taps = bandpass_taps(fl.probe_numtaps, fl.probe_band_hz, fs)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (5 + 3 + 2 * T,)
    rng = np.random.default_rng(4)
    raw, shaft = [], []
    for k in range(40):
        action = (env.unwrapped.mapper.from_params(533.0) + rng.normal(0, 0.2, 3)).astype(
            np.float32
        )
        obs, _, term, _, info = env.step(action)
        assert not term
        raw.append(info["force_ticks"])
        shaft.append(info["probe_shaft_ticks"])
        x, p = np.concatenate(raw), np.concatenate(shaft)
        lp = signal.lfilter(lp_taps, [1.0], x)
        want = np.concatenate(
            [
                [lp[-1], t.force_desired_n - lp[-1], np.sum(t.force_desired_n - lp) * t.dt_s],
                [x[-1], env.unwrapped.sim.v[0]],
                np.clip(action, -1, 1),
                signal.lfilter(bp_taps, [1.0], p)[-T:],
                signal.lfilter(bp_taps, [1.0], x)[-T:],
            ]
        )
        assert want.size == obs.size
        # the probe channel's history before reset is the probe at rest: compare once the
        # band-pass window lies inside the episode
        check = slice(0, 8 + T) if (k + 1) * T >= bp_taps.size else slice(0, 8)
        check_f = slice(8 + T, None)
        for part in (check, check_f):
            w = want[part].astype(np.float32)
            np.testing.assert_allclose(obs[part], w, rtol=2e-6, atol=1e-6 * np.abs(w).max())
    assert obs[1] == pytest.approx(t.force_desired_n - obs[0], abs=1e-5)
    assert info["force"] != info["force_true"]  # sensor noise: the raw reading is not the truth


@pytest.mark.parametrize("bad", [[np.nan, 0, 0], [0, np.inf, 0]])
def test_non_finite_action_raises_and_changes_nothing(bad):
    env = gym.make("SoftContact/StaticCubes-v0", backend="reduced")
    env.reset(seed=0)
    env.step(np.zeros(3, np.float32))
    before = env.unwrapped.sim.time_s.copy(), env.unwrapped.sim.controller.reference_m.copy()
    with pytest.raises(ValueError, match="action"):
        env.step(np.array(bad, dtype=np.float32))
    assert np.array_equal(env.unwrapped.sim.time_s, before[0])
    assert np.array_equal(env.unwrapped.sim.controller.reference_m, before[1])


def test_out_of_range_action_is_clipped():
    a = _rollout(
        gym.make("SoftContact/StaticCubes-v0", backend="reduced"),
        0,
        30,
        lambda k: np.array([5.0, -9.0, 1.0], np.float32),
    )
    b = _rollout(
        gym.make("SoftContact/StaticCubes-v0", backend="reduced"),
        0,
        30,
        lambda k: np.array([1.0, -1.0, 1.0], np.float32),
    )
    for x, y in zip(a, b, strict=True):
        assert np.array_equal(x, y)


def test_wrong_action_shape_raises():
    env = gym.make("SoftContact/StaticCubes-v0", backend="reduced")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action.shape"):
        env.step(np.zeros(4, np.float32))


@pytest.mark.parametrize(
    "kwargs,match",
    [
        ({"backend": "mujoco"}, "backend"),
        ({"action_mode": "torque"}, "action_mode"),
        ({"force_desired_n": -1.0}, "task.force_desired_n"),
        ({"scenario": "no_such"}, "scenario"),
        ({"overrides": {"tissue.poisson_ratio": 0.7}}, "tissue.poisson_ratio"),
        ({"overrides": {"tissue.colour": 1}}, "colour"),
        ({"render_mode": "ascii"}, "render_mode"),
    ],
)
def test_bad_kwargs_raise_value_error(kwargs, match):
    kw = {"backend": "reduced", **kwargs}
    with pytest.raises(ValueError, match=match):
        SoftContactEnv(**kw)


def test_gains_ff_mode_has_a_fourth_action():
    env = gym.make("SoftContact/PulsatingMembrane-v0", backend="reduced", action_mode="gains_ff")
    assert env.action_space.shape == (4,)
    obs, _ = env.reset(seed=0)
    assert obs.shape == env.observation_space.shape
    obs, *_ = env.step(np.zeros(4, np.float32))
    assert env.observation_space.contains(obs)


def test_random_tissue_draws_from_the_seed():
    env = gym.make("SoftContact/RandomTissue-v0", backend="reduced")
    tissue = []
    for seed in (1, 2, 1):
        env.reset(seed=seed)
        tissue.append(env.unwrapped.tissue_config)
    assert tissue[0] == tissue[2] and tissue[0] != tissue[1]
    rt = env.unwrapped.scenario.random_tissue
    assert rt.train_seeds[1] <= rt.test_seeds[0]


def test_excess_force_terminates_as_unsafe():
    env = gym.make(
        "SoftContact/StaticCubes-v0", backend="reduced", overrides={"task.force_max_n": 6.0}
    )
    env.reset(seed=0)
    # a badly under-estimated stiffness with aggressive gains rams the tissue
    a = env.unwrapped.mapper.from_params(50.0, 4.0, 4.0)
    for _ in range(450):
        obs, r, term, trunc, info = env.step(a)
        if term:
            break
    assert term and info["unsafe"] and info["unsafe_overforce"]
    assert info["reward_unsafe"] < 0
    assert np.all(np.isfinite(obs))


def test_vector_env_partial_reset_with_mask():
    venv = gym.make_vec(
        "SoftContact/StaticCubes-v0",
        num_envs=3,
        vectorization_mode="vector_entry_point",
        backend="reduced",
    )
    obs0, _ = venv.reset(seed=0)
    for _ in range(10):
        obs, *_ = venv.step(np.zeros((3, 3), np.float32))
    mask = np.array([False, True, False])
    obs2, _ = venv.reset(options={"reset_mask": mask})
    sim = venv.unwrapped.sim
    assert sim.step_count.tolist() == [10, 0, 10]
    assert np.array_equal(obs2[1], obs0[1])  # a fresh start from rest
    assert np.array_equal(obs2[0], obs[0]) and np.array_equal(obs2[2], obs[2])
    with pytest.raises(ValueError, match="seed"):
        venv.reset(seed=[1, 2])


def test_random_tissue_draws_are_feasible_for_the_oracle_gains():
    # every procedural draw must be trackable safely with the true stiffness: K_hat = the
    # true probe stiffness, the env's nominal gains
    env = gym.make("SoftContact/RandomTissue-v0", backend="reduced")
    base = env.unwrapped
    for seed in range(10):
        env.reset(seed=seed)
        k = 500.0
        while True:
            _, _, term, trunc, info = env.step(base.mapper.from_params(k))
            if info["stiffness_probe_true"] > 0:
                k = info["stiffness_probe_true"]
            if term or trunc:
                break
        assert not info["unsafe"], seed


def test_admittance_law_run_on_a_block_equals_tick_by_tick():
    from softcontact_env.config import load_scenario
    from softcontact_env.task import AdmittanceController

    sc = load_scenario("static_cubes")
    one, blk = AdmittanceController(3, sc), AdmittanceController(3, sc)
    rng = np.random.default_rng(2)
    for c in (one, blk):
        for i in range(3):
            c.reset(i, 0.01 * i)
    for _ in range(5):
        gains = (
            rng.uniform(200, 5000, 3),
            rng.uniform(0, 1, 3),
            rng.uniform(0, 10, 3),
            rng.normal(0, 1e-3, 3),
        )
        one.set_gains(*gains)
        blk.set_gains(*gains)
        # forces far from F_d too, so the speed limit clips some increments
        f = rng.normal(5.0, 20.0, (3, 20))
        ticks = np.stack([one.tick(f[:, k]).copy() for k in range(20)], axis=1)
        assert np.array_equal(blk.run(f), ticks)


def _vector_rollout(scenario, n, path, action_mode, steps, seed=3):
    venv = SoftContactVectorEnv(
        n, scenario, backend="reduced", action_mode=action_mode, duration_s=1.0, step_path=path
    )
    # the compiled rows are the default below ReducedBackend.ROWS_MAX
    assert venv.sim.step_path == ("compiled" if path == "auto" else path)
    rng = np.random.default_rng(seed)
    out = [venv.reset(seed=10)]
    for _ in range(steps):
        a = rng.uniform(-1, 1, (n, venv.single_action_space.shape[0])).astype(np.float32)
        o, r, te, tr, info = venv.step(a)
        out.append(
            (o.copy(), r.copy(), te.copy(), tr.copy(), {k: np.array(v) for k, v in info.items()})
        )
    return out


@pytest.mark.parametrize("action_mode", ["gains", "gains_ff"])
@pytest.mark.parametrize(
    "scenario", ["static_cubes", "pulsating_membrane", "cardiac", "random_tissue"]
)
def test_compiled_rows_equal_the_batched_loop(scenario, action_mode):
    """The vector env's compiled rows (CompiledStep._step_compiled, N > 1) against the batched
    loop, over episodes that end (random actions: over-force, contact loss, truncation) and
    autoreset: observations, rewards, flags and every info entry equal bit for bit, with the
    same dtypes and shapes."""
    n, steps = 3, 60
    fast = _vector_rollout(scenario, n, "auto", action_mode, steps)
    loop = _vector_rollout(scenario, n, "reference", action_mode, steps)
    ended = 0
    for k, (a, b) in enumerate(zip(fast, loop, strict=True)):
        for x, y in zip(a[:-1], b[:-1], strict=True):
            assert x.dtype == y.dtype and np.array_equal(x, y, equal_nan=True), k
        assert a[-1].keys() == b[-1].keys()
        for key in a[-1]:
            x, y = a[-1][key], b[-1][key]
            assert x.dtype == y.dtype and x.shape == y.shape, (k, key)
            assert np.array_equal(x, y, equal_nan=True), (k, key)
        if k:
            ended += int((a[2] | a[3]).sum())
    assert ended > 0  # the comparison crossed an autoreset
