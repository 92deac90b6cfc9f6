"""The two-pass protocol (``task.passes: 2``): pass 1 palpates unscored, pass 2 is scored as a
single pass; the path law, the observation's pass, the episode's end and the settings'
errors."""

import numpy as np
import pytest

from baselines.policies import make_policy
from softcontact_env.config import load_scenario
from softcontact_env.envs import SoftContactEnv, make_vector_env
from softcontact_env.metrics import EpisodeMetrics, force_metrics

TWO = {"task.passes": 2, "task.first_pass_speed_m_s": 0.005}


def _episode(scenario="static_cubes", policy="adaptive_rls", seed=0, overrides=TWO):
    mode = "gains_ff" if policy.endswith("ff") or policy == "clairvoyant" else "gains"
    env = SoftContactEnv(scenario, backend="reduced", action_mode=mode, overrides=overrides)
    pol = make_policy(policy, env)
    obs, info = env.reset(seed=seed)
    pol.reset(info)
    steps = []
    m = EpisodeMetrics(env.unwrapped.scenario.task.dt_s, settle_s=1.0)
    done = False
    while not done:
        obs, r, te, tr, info = env.step(pol.act(obs, info))
        m.add(r, info)
        steps.append({"obs": obs, "reward": r, "info": info, "terminated": te})
        done = te or tr
    return env, steps, m


@pytest.mark.slow
def test_the_path_runs_forward_back_then_forward_again():
    env, steps, _ = _episode()
    sim = env.unwrapped.sim
    t = env.unwrapped.scenario.task
    time = np.array([s["info"]["time"] for s in steps])
    s = np.array([s["info"]["lateral_position"] for s in steps])
    t1, tp, t2 = sim.slide_start_s[0], sim.pass2_start_s[0], sim.slide2_start_s[0]
    length, v1, vr = t.path_length_m, t.first_pass_speed, t.return_speed_m_s
    # pass 1: forward at v1 to the end, back at v_r to the start
    fwd = (time > t1) & (time < t1 + length / v1)
    np.testing.assert_allclose(s[fwd], v1 * (time[fwd] - t1), atol=1e-12)
    back = (time > t1 + length / v1) & (time < t1 + length / v1 + length / vr)
    np.testing.assert_allclose(s[back], length - vr * (time[back] - t1 - length / v1), atol=1e-12)
    # pass 2 starts on a decision boundary after the way back, holds slide_delay_s, slides
    h = t.step_dt_s
    assert tp >= t1 + t.first_pass_s - 1e-9
    assert tp - (t1 + t.first_pass_s) < h
    assert abs(tp / h - round(tp / h)) < 1e-9
    assert t2 == pytest.approx(tp + t.slide_delay_s)
    second = time > tp
    np.testing.assert_allclose(
        s[second], np.minimum(t.slide_speed_m_s * np.clip(time[second] - t2, 0, None), length)
    )
    # the episode ends duration_s after pass 2's start
    assert time[-1] == pytest.approx(tp + t.duration_s)
    assert len(steps) < t.max_episode_steps


@pytest.mark.slow
def test_the_observation_and_info_say_which_pass_runs():
    env, steps, _ = _episode()
    sim = env.unwrapped.sim
    layout = env.unwrapped.obs_layout
    assert layout["pass"].start == env.observation_space.shape[0] - 1
    tp = sim.pass2_start_s[0]
    for s in steps:
        end = s["info"]["time"]
        ran = s["info"]["pass"]
        coming = float(s["obs"][layout["pass"]][0])
        # info: the pass the step ran in; obs: the pass of the coming step
        assert ran == (2 if end - env.unwrapped.scenario.task.step_dt_s >= tp - 1e-9 else 1)
        assert coming == (2.0 if end >= tp - 1e-9 else 1.0)
    assert env.observation_space.contains(steps[-1]["obs"])


@pytest.mark.slow
def test_pass_two_is_scored_like_a_single_pass_episode_that_starts_there():
    # the metric window and the reward see pass 2 only: its metrics are force_metrics of
    # pass 2's trace alone (its first contact the pass's start), its tracking reward the
    # single pass's (the settle second after that start unscored), and pass 1 adds nothing
    # but the approach ticks before first contact
    env, steps, m = _episode("pulsating_membrane")
    t = env.unwrapped.scenario.task
    first = [s for s in steps if s["info"]["pass"] == 1]
    second = [s for s in steps if s["info"]["pass"] == 2]
    f2 = np.concatenate([s["info"]["force_true_ticks"] for s in second])
    assert f2[0] > 0  # in contact from pass 2's first tick
    alone = force_metrics(f2, t.force_desired_n, t.dt_s, settle_s=1.0)
    summary = m.summary()
    for key in ("rmse_n", "mae_n", "time_in_band", "ripple_n", "max_overshoot_n"):
        assert summary[key] == alone[key], key
    # pass 2's tracking reward: -sum min(e^2, 1) / T over the window from its start + 1 s
    k1 = round(1.0 / t.dt_s)
    e2 = ((f2[k1:] - t.force_desired_n) / t.force_desired_n) ** 2
    tracking = sum(s["info"]["reward_tracking"] for s in second)
    assert tracking == pytest.approx(-np.minimum(e2, 1.0).sum() / t.decision_ticks, rel=1e-9)
    # pass 1: the approach ticks only (-1 each), no overshoot or action-rate term
    f1 = np.concatenate([s["info"]["force_true_ticks"] for s in first])
    k0 = int(np.flatnonzero(f1 > 0)[0])
    assert sum(s["info"]["reward_tracking"] for s in first) == pytest.approx(-k0 / t.decision_ticks)
    for name in ("overshoot", "action_rate", "unsafe"):
        assert all(s["info"][f"reward_{name}"] == 0.0 for s in first), name
    assert m.first_pass_force_trace.size == f1.size


def test_an_unscored_pass_one_still_ends_unsafe_episodes():
    # the feed-forward pushing in at its limit with the PI loop at its floor presses through
    # F_max: the limit holds in pass 1
    env = SoftContactEnv("static_cubes", backend="reduced", overrides=TWO, action_mode="gains_ff")
    env.reset(seed=0)
    a = np.array([1.0, -1.0, -1.0, -1.0], dtype=np.float32)
    for _ in range(env.unwrapped.scenario.task.max_episode_steps):
        obs, r, te, tr, info = env.step(a)
        if te or tr:
            break
    assert te and info["pass"] == 1 and info["unsafe_overforce"]
    # the unsafe term counts every step not played, pass 2's too
    assert r < -(env.unwrapped.scenario.task.duration_s / env.unwrapped.scenario.task.step_dt_s)


def test_one_pass_is_unchanged_and_has_no_pass_component():
    env = SoftContactEnv("static_cubes", backend="reduced")
    assert "pass" not in env.unwrapped.obs_layout
    _, info = env.reset(seed=0)
    assert "pass" not in info


def test_two_passes_run_on_the_batched_loop_only():
    env = SoftContactEnv("static_cubes", backend="reduced", overrides=TWO)
    assert env.unwrapped.sim.step_path == "reference"
    assert "task.passes=2" in env.unwrapped.sim.step_path_reason
    for path in ("float", "compiled"):
        with pytest.raises(ValueError, match="passes=2"):
            SoftContactEnv("static_cubes", backend="reduced", overrides=TWO, step_path=path)


@pytest.mark.slow
def test_a_vector_env_ends_each_sub_env_at_its_own_pass_two():
    # random_tissue: each sub-env its own tissue and motion, so its own first contact and
    # pass 2; each is truncated duration_s after its own pass 2's start
    venv = make_vector_env(3, backend="reduced", scenario="random_tissue", overrides=TWO)
    venv.reset(seed=1_000_000)
    sim = venv.sim
    t = sim.scenario.task
    ends = np.full(3, -1)
    a = np.tile(np.array([0.5, 0.0, 0.0], dtype=np.float32), (3, 1))
    for k in range(t.max_episode_steps):
        obs, r, te, tr, info = venv.step(a)
        for i in np.flatnonzero((te | tr) & (ends < 0)):
            ends[i] = k + 1
            assert tr[i] and not te[i]
            # (NEXT_STEP autoreset: the sub-env's state is still the finished episode's)
            assert sim.pass2_start_s[i] + t.duration_s == pytest.approx((k + 1) * t.step_dt_s)
        if (ends >= 0).all():
            break
    assert (ends > 0).all()
    venv.close()


@pytest.mark.parametrize(
    "key, value, match",
    [
        ("task.passes", 3, "task.passes"),
        ("task.passes", True, "task.passes"),
        ("task.first_pass_speed_m_s", 0.0, "task.first_pass_speed_m_s"),
        ("task.first_pass_speed_m_s", 0.5, "task.first_pass_speed_m_s"),
        ("task.return_speed_m_s", -0.01, "task.return_speed_m_s"),
    ],
)
def test_bad_two_pass_settings_name_the_field(key, value, match):
    with pytest.raises(ValueError, match=match):
        load_scenario("static_cubes", **{"task.passes": 2, key: value})


def test_the_longest_two_pass_episode_bounds_every_one():
    t = load_scenario("static_cubes", **TWO).task
    assert t.episode_s == pytest.approx(
        2 * t.duration_s + t.slide_delay_s + t.first_pass_s + 3 * t.step_dt_s
    )
    assert t.first_pass_s == pytest.approx(t.path_length_m / 0.005 + t.path_length_m / 0.01)
    one = load_scenario("static_cubes").task
    assert one.episode_s == one.duration_s and one.first_pass_s == 0.0
