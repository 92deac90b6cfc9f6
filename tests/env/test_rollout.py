"""The one episode loop (softcontact_env.rollout) and the policy entries it plays."""

import numpy as np
import pytest

from baselines.policies import make_policy
from leaderboard.entries import PolicyEntry, resolve_policy
from softcontact_env.envs import SoftContactEnv
from softcontact_env.metrics import EpisodeMetrics
from softcontact_env.rollout import Policy, Rollout, rollout

SHORT = {"task.duration_s": 1.5}


def _env(scenario="pulsating_membrane", mode="gains"):
    return SoftContactEnv(scenario, backend="reduced", action_mode=mode, overrides=SHORT)


def _same(a: dict, b: dict) -> bool:
    """Equal dicts, NaN equal to NaN."""
    return a.keys() == b.keys() and all(
        a[k] == b[k] or (isinstance(a[k], float) and np.isnan(a[k]) and np.isnan(b[k])) for k in a
    )


def _hand_loop(env, policy, seed, settle_s):
    """The loop as it was written by hand before the rollout existed (the reference)."""
    obs, info = env.reset(seed=seed)
    policy.reset(info)
    metrics = EpisodeMetrics(env.scenario.task.dt_s, settle_s)
    while True:
        obs, reward, term, trunc, info = env.step(policy.act(obs, info))
        metrics.add(reward, info)
        if term or trunc:
            break
    return metrics


@pytest.mark.parametrize("name", ["adaptive_rls", "predictive_ff", "oracle"])
def test_rollout_equals_the_hand_written_loop(name):
    from baselines.policies import POLICIES

    mode = POLICIES[name].action_mode
    env = _env(mode=mode)
    ref = _hand_loop(env, make_policy(name, env), 3, 0.5)
    res = rollout(env, make_policy(name, env), 3, settle_s=0.5)
    env.close()
    expected = ref.summary()
    assert _same({k: res.metrics[k] for k in expected}, expected)
    np.testing.assert_array_equal(res.force_n, ref.force_trace)
    np.testing.assert_array_equal(res.stiffness_probe_n_per_m, np.concatenate(ref.stiffness_probe))
    assert res.dt_s == env.scenario.task.dt_s


def test_trace_has_one_row_per_step_and_the_selected_stiffness():
    env = _env()
    pol = make_policy("adaptive_rls", env)
    res = rollout(env, pol, 0, trace=True)
    steps = res.metrics["steps"]
    assert set(res.trace) == {
        "time_s",
        "action",
        "k_hat_n_per_m",
        "stiffness_probe_n_per_m",
        "in_contact",
        "reward",
    }
    assert all(len(v) == steps for v in res.trace.values())
    assert res.trace["action"].shape == (steps, env.action_space.shape[0])
    # K_hat is the stiffness the clipped action maps to
    a = np.clip(res.trace["action"][-1, :1], -1, 1)
    assert res.trace["k_hat_n_per_m"][-1] == float(env.mapper.stiffness(a)[0])
    assert res.force_n.size == steps * env.scenario.task.decision_ticks
    # the same metrics with and without the trace
    again = rollout(env, make_policy("adaptive_rls", env), 0)
    env.close()
    assert again.trace is None
    assert _same(again.metrics, res.metrics)


def test_hooks_max_steps_and_a_non_finite_action():
    env = _env()
    calls = {"reset": 0, "before": 0, "after": 0}

    def count(key):
        def f(*args):
            calls[key] += 1

        return f

    loop = Rollout(
        env,
        make_policy("fixed", env),
        max_steps=4,
        after_reset=count("reset"),
        before_step=count("before"),
        after_step=count("after"),
    )
    res = loop.run(0)
    assert res.metrics["steps"] == loop.steps == 4
    assert calls == {"reset": 1, "before": 4, "after": 4}

    class Bad:
        action_mode, privileged = "gains", False

        def __init__(self):
            self.n = 0

        def reset(self, info=None):
            self.n = 0

        def act(self, obs, info=None):
            self.n += 1
            return np.full(3, np.nan if self.n > 2 else 0.0)

    assert isinstance(Bad(), Policy)
    loop = Rollout(env, Bad())
    with pytest.raises(ValueError, match="non-finite action"):
        loop.run(0)
    env.close()
    assert loop.steps == 2


def test_resolve_policy_forms(tmp_path):
    assert resolve_policy("adaptive_rls") == PolicyEntry("adaptive_rls")
    entry = resolve_policy("baselines.policies:FixedGains")
    assert entry.label == "FixedGains" and entry.action_mode() == "gains"
    assert entry.kind() == "user"
    for bad, match in [
        ("nope", "not a reference policy"),
        ("no_such_module:X", "cannot be imported"),
        (str(tmp_path), "config.yaml"),
    ]:
        with pytest.raises(ValueError, match=match):
            resolve_policy(bad)


def test_the_recorder_plays_any_policy(tmp_path):
    import imageio.v2 as imageio

    from softcontact_env.tools.render import record_episode

    out = tmp_path / "rls.gif"
    n = record_episode(
        "static_cubes",
        str(out),
        every=2,
        max_steps=4,
        policy=lambda env: make_policy("predictive_ff", env),
        action_mode="gains_ff",
    )
    assert n == 3 and len(imageio.mimread(out)) == 3
