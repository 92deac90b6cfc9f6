"""The action statistics of a trained Gaussian policy: the leaderboard's numbers, the clipping's
closed form, the stochastic pass, one-line errors."""

import json

import numpy as np
import pytest

from agents.action_stats import _clipped_mean, action_stats, main
from agents.train import TrainArgs, train


def test_the_clipped_mean_is_the_mean_of_clipped_samples():
    rng = np.random.default_rng(0)
    mu, sigma = np.array([0.0, 0.9, -1.3, 2.0]), np.array([0.5, 0.3, 0.4, 0.1])
    samples = np.clip(rng.normal(mu, sigma, (400_000, 4)), -1.0, 1.0).mean(axis=0)
    assert np.allclose(_clipped_mean(mu, sigma), samples, atol=3e-3)
    assert _clipped_mean(np.array([0.0]), np.array([1e-6]))[0] == pytest.approx(0.0, abs=1e-9)


@pytest.mark.slow  # a tiny training run and 4 episodes
def test_a_run_folder_gives_its_leaderboard_numbers_and_a_stochastic_pass(tmp_path, capsys):
    from agents.policy import LearnedPolicy
    from softcontact_env.envs import SoftContactEnv
    from softcontact_env.rollout import rollout

    run = tmp_path / "ppo-seed0"
    sets = {"total_timesteps": 256, "n_envs": 4, "n_steps": 32, "batch_size": 64}
    train(TrainArgs("ppo", 0, run, None, {**sets, "n_eval_episodes": 1, "eval_freq": 1000}))
    rows = action_stats(str(run), "random_tissue", "reduced", 2)
    det, sto = rows["deterministic"], rows["stochastic"]
    # the deterministic pass is the leaderboard's policy on its test seeds
    env = SoftContactEnv("random_tissue", backend="reduced")
    ref = [
        rollout(env, LearnedPolicy(env, str(run)), seed=s).metrics for s in (1_000_000, 1_000_001)
    ]
    assert det["rmse_n"] == pytest.approx(np.mean([m["rmse_n"] for m in ref]), rel=1e-12)
    assert det["mean_error_n"] == pytest.approx(
        np.mean([m["mean_error_n"] for m in ref]), rel=1e-12
    )
    assert len(det["raw_mean"]) == 3 and all(0 <= f <= 1 for f in det["outside_bounds"])
    assert all(s > 0 for s in det["policy_std"])
    # sampling changes the episodes (an untrained policy's spread is large)
    assert sto["rmse_n"] != det["rmse_n"]
    assert main(["--policy", str(run), "--seeds", "1"]) == 0
    lines = [json.loads(x) for x in capsys.readouterr().out.splitlines()]
    assert [x["pass"] for x in lines] == ["deterministic", "stochastic"]


def test_user_errors_are_one_line_and_exit_2(tmp_path, capsys):
    assert main(["--policy", str(tmp_path / "nope")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("python -m agents.action_stats:")
