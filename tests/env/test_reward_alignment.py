"""The reward ranks what the leaderboard ranks: on the shipped scenarios (reduced backend),
the reference policies' episode returns order like their force RMSEs."""

import numpy as np
import pytest

from baselines.policies import make_policy
from softcontact_env.envs import SoftContactEnv
from softcontact_env.metrics import EpisodeMetrics

POLICIES = ("fixed", "adaptive_rls", "predictive_ff", "clairvoyant")


def _episode(scenario, name, seed):
    mode = "gains_ff" if name in ("predictive_ff", "clairvoyant") else "gains"
    env = SoftContactEnv(scenario, backend="reduced", action_mode=mode)
    rng = np.random.default_rng(0)
    pol = None if name == "random" else make_policy(name, env)
    obs, info = env.reset(seed=seed)
    if pol is not None:
        pol.reset(info)
    m = EpisodeMetrics(env.unwrapped.scenario.task.dt_s, settle_s=1.0)
    done = False
    while not done:
        a = rng.uniform(-1, 1, 3) if pol is None else pol.act(obs, info)
        obs, r, te, tr, info = env.step(a)
        m.add(r, info)
        done = te or tr
    return m.summary()


@pytest.mark.parametrize(
    "scenario", ["static_cubes", "pulsating_membrane", "cardiac", "random_tissue"]
)
def test_reference_policies_returns_order_like_their_rmse(scenario):
    seed = 1_000_000 if scenario == "random_tissue" else 0  # random_tissue: a test seed
    runs = {name: _episode(scenario, name, seed) for name in POLICIES}
    assert not any(r["unsafe"] for r in runs.values())
    by_rmse = sorted(POLICIES, key=lambda n: runs[n]["rmse_n"])
    by_return = sorted(POLICIES, key=lambda n: -runs[n]["return"])
    assert by_return == by_rmse, {n: (runs[n]["return"], runs[n]["rmse_n"]) for n in POLICIES}


def test_random_actions_rank_by_their_rmse_too():
    # the example (pulsating_membrane, seed 0): random actions track with a lower
    # RMSE than adaptive_rls (with 3x its ripple) but the old reward, which counted the
    # approach and the settling, ranked them the other way round from the RMSE; the new
    # return follows the RMSE
    rls = _episode("pulsating_membrane", "adaptive_rls", 0)
    rand = _episode("pulsating_membrane", "random", 0)
    assert (rls["return"] > rand["return"]) == (rls["rmse_n"] < rand["rmse_n"])


def test_the_episode_tracking_reward_is_the_leaderboards_squared_error_plus_the_approach():
    # sum_steps tracking = -(k0 + sum_w min(e^2 / F_d^2, 1)) / T: k0 approach ticks (no force
    # yet, each scored 1), the settle window unscored, then the ticks of the RMSE window
    # (metrics.force_metrics: from first contact + settle_s); without clipping the sum is
    # n_w RMSE^2 / F_d^2
    env = SoftContactEnv("pulsating_membrane", backend="reduced")
    pol = make_policy("adaptive_rls", env)
    obs, info = env.reset(seed=0)
    pol.reset(info)
    t = env.unwrapped.scenario.task
    m = EpisodeMetrics(t.dt_s, settle_s=1.0)
    tracking, done = 0.0, False
    while not done:
        obs, r, te, tr, info = env.step(pol.act(obs, info))
        m.add(r, info)
        tracking += info["reward_tracking"]
        done = te or tr
    f = m.force_trace
    k0 = int(np.flatnonzero(f > 0)[0])
    window = f[k0 + round(1.0 / t.dt_s) :]
    e2 = ((window - t.force_desired_n) / t.force_desired_n) ** 2
    assert np.sqrt(np.mean(e2)) * t.force_desired_n == pytest.approx(m.summary()["rmse_n"])
    want = -(k0 + np.minimum(e2, 1.0).sum()) / t.decision_ticks
    assert tracking == pytest.approx(want, rel=1e-9)
