"""``softcontact-train --optimize``: an Optuna study over the agents' hyperparameters, each
trial a run of agents.train's own code path, reported and pruned on the validation RMSE."""

import json

import numpy as np
import optuna
import pytest
import yaml
from optuna.trial import FixedTrial, TrialState

from agents.hyperparams import load_hyperparams
from agents.optimize import (
    OptimizeArgs,
    _repair,
    optimize,
    sample_off_policy,
    sample_on_policy,
    validation_objective,
)
from agents.train import main
from softcontact_env.config import load_scenario

#: a PPO study small enough for the fast tier: 2 sub-envs, rollouts of 64 steps, one
#: validation episode, 2 evaluations per 256-step trial (eval_freq 64 steps per sub-env)
TINY = {"n_envs": 2, "n_steps": 32, "batch_size": 64, "n_eval_episodes": 1}
#: the desired force of random_tissue (N)
F_D = load_scenario("random_tissue").task.force_desired_n
SETS = [x for k, v in TINY.items() for x in ("--set", f"{k}={v}")]


def _study(folder, algo="ppo"):
    storage = optuna.storages.RDBStorage(f"sqlite:///{folder / 'study.db'}")
    return optuna.load_study(study_name=algo, storage=storage)


def _argv(folder, n_trials=2, n_timesteps=256):
    return [
        "--algo",
        "ppo",
        "--optimize",
        "--n-trials",
        str(n_trials),
        "--n-timesteps",
        str(n_timesteps),
        "--n-evaluations",
        "2",
        "--n-startup-trials",
        "2",
        "--seed",
        "3",
        "--study-out",
        str(folder),
        *SETS,
    ]


@pytest.mark.slow
def test_two_trial_study_end_to_end_and_its_best_block_trains(tmp_path, capsys):
    folder = tmp_path / "study"
    assert main(_argv(folder)) == 0
    out = capsys.readouterr().out.strip().splitlines()
    assert len(out) == 1 and out[0].startswith("optimized ppo: 2 trials (2 complete)")
    study = _study(folder)
    trials = study.get_trials()
    assert [t.state for t in trials] == [TrialState.COMPLETE] * 2
    # the sampler drew different hyperparameters; --set keys were fixed, not sampled
    assert trials[0].params != trials[1].params
    assert not {"n_steps", "batch_size"} & set(trials[0].params)
    for t in trials:
        run = folder / "trials" / f"trial_{t.number}"
        # the trial trained with what it sampled (agents.train's config.yaml), the study's
        # budget and the --set keys
        trained = yaml.safe_load((run / "config.yaml").read_text())["hyperparams"]
        assert trained["total_timesteps"] == 256 and trained["eval_freq"] == 64
        assert trained["n_steps"] == 32 and trained["n_envs"] == 2
        sampled = t.user_attrs["hyperparams"]
        assert trained["learning_rate"] == sampled["learning_rate"]
        assert trained["gamma"] == pytest.approx(1 - t.params["one_minus_gamma"], abs=0)
        assert trained["policy_kwargs"]["log_std_init"] == t.params["log_std_init"]
        # every evaluation was reported: -RMSE (N) of the recorded validation episode
        with np.load(run / "evaluations.npz") as d:
            expected = [
                validation_objective(r, u, F_D)
                for r, u in zip(d["rmse_n"], d["unsafe"], strict=True)
            ]
        assert [t.intermediate_values[k] for k in (1, 2)] == expected
        assert t.value == expected[-1]
        assert json.loads((run / "train.json").read_text())["timesteps"] == 256
    csv = (folder / "trials.csv").read_text().splitlines()
    assert len(csv) == 3 and csv[0].startswith("number,value")
    # best.yaml: the best trial's block, loaded by the typed loader, with its header
    best = study.best_trial
    text = (folder / "best.yaml").read_text()
    for part in (
        "n_trials=2",
        "n_timesteps=256",
        "seed=3",
        "TPESampler(",
        "MedianPruner(",
        "wall time: ",
    ):
        assert part in text
    assert "# command: softcontact-train --algo ppo --optimize --n-trials 2" in text
    # 2 evaluations: none in the first third (2 // 3 = 0), pruning from the first on
    assert "MedianPruner(n_startup_trials=2, n_warmup_steps=1)" in text
    hp = load_hyperparams("ppo", folder / "best.yaml")
    for key, value in best.user_attrs["hyperparams"].items():
        section, _, sub = key.partition(".")
        assert (hp[section][sub] if sub else hp[key]) == value
    assert hp["n_envs"] == 2 and hp["total_timesteps"] == load_hyperparams("ppo")["total_timesteps"]
    # ... and softcontact-train --hyperparams trains it
    run = tmp_path / "best-run"
    argv = ["--algo", "ppo", "--hyperparams", str(folder / "best.yaml"), "--out", str(run)]
    assert main([*argv, "--set", "total_timesteps=64"]) == 0
    assert (run / "train.json").is_file()
    # the same command resumes the study: 2 trials finished, none added
    capsys.readouterr()
    assert main(_argv(folder)) == 0
    assert len(_study(folder).trials) == 2
    # another budget in the same folder is a one-line error
    assert main(_argv(folder, n_timesteps=512)) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "n_timesteps=256" in err[0] and "another folder" in err[0]


class AlwaysPrune(optuna.pruners.BasePruner):
    def prune(self, study, trial):
        return True


@pytest.mark.slow
def test_a_pruned_trial_stops_training_and_is_recorded_as_pruned(tmp_path):
    args = OptimizeArgs("ppo", 1, 256, n_evaluations=2, study_out=tmp_path, overrides=TINY)
    result = optimize(args, pruner=AlwaysPrune())
    (trial,) = result.study.get_trials()
    assert trial.state == TrialState.PRUNED
    # stopped at its first evaluation (of 2): no final evaluation, no train.json
    assert trial.user_attrs["evaluations"] == 1 and list(trial.intermediate_values) == [1]
    assert not (tmp_path / "trials" / "trial_0" / "train.json").exists()
    assert result.best_yaml is None and not (tmp_path / "best.yaml").exists()
    assert "none completed" in result.summary
    assert "PRUNED" in (tmp_path / "trials.csv").read_text()


@pytest.mark.slow
def test_a_rollout_longer_than_the_budget_is_rejected_without_training(tmp_path):
    overrides = {**TINY, "n_steps": 512}
    args = OptimizeArgs("ppo", 1, 256, n_evaluations=2, study_out=tmp_path, overrides=overrides)
    (trial,) = optimize(args).study.get_trials()
    assert trial.state == TrialState.PRUNED
    assert trial.user_attrs["rejected"] == "rollout n_steps * n_envs = 512 * 2 > n_timesteps=256"
    assert not (tmp_path / "trials").exists()


def test_sampled_combinations_are_repaired_or_rejected():
    base = load_hyperparams("ppo", overrides={"n_envs": 2})
    trial = FixedTrial({"n_steps": 32, "batch_size": 1024})
    sampled, rejected = _repair({"n_steps": 32, "batch_size": 1024}, base, 1000, trial)
    assert rejected is None and sampled["batch_size"] == 64
    assert trial.user_attrs["repaired"] == "batch_size 1024 -> 64 (n_steps * n_envs)"
    sampled, rejected = _repair({"n_steps": 32, "batch_size": 64}, base, 1000, trial)
    assert rejected is None and sampled["batch_size"] == 64
    assert _repair({"n_steps": 512}, base, 1000, trial)[1].startswith("rollout")
    sac = load_hyperparams("sac")
    assert _repair({"learning_starts": 5000}, sac, 5000, trial)[1] == (
        "learning_starts=5000 >= n_timesteps=5000"
    )
    assert _repair({"learning_starts": 5000}, sac, 5001, trial)[1] is None


def test_search_spaces_map_the_sampled_values_and_skip_fixed_keys():
    params = {
        "learning_rate": 1e-4,
        "n_steps": 64,
        "batch_size": 256,
        "n_epochs": 10,
        "one_minus_gamma": 0.01,
        "one_minus_gae_lambda": 0.05,
        "clip_range": 0.3,
        "ent_coef": 1e-3,
        "log_std_init": -1.5,
        "net_arch": "medium",
    }
    hp = sample_on_policy(FixedTrial(params), fixed=set())
    assert hp["gamma"] == 1 - 0.01 and hp["gae_lambda"] == 1 - 0.05
    assert hp["policy_kwargs.net_arch"] == [256, 256]
    assert hp["policy_kwargs.log_std_init"] == -1.5
    fixed = {"n_steps", "policy_kwargs.net_arch"}
    assert not fixed & set(sample_on_policy(FixedTrial(params), fixed))
    off = {
        "learning_rate": 1e-4,
        "batch_size": 128,
        "one_minus_gamma": 0.02,
        "tau": 0.01,
        "train_freq": 2,
        "gradient_steps": 4,
        "net_arch": "big",
        "learning_starts": 1000,
    }
    hp = sample_off_policy(FixedTrial(off), fixed=set())
    assert hp["policy_kwargs.net_arch"] == [400, 300] and hp["gamma"] == 1 - 0.02
    assert hp["train_freq"] == 2 and hp["gradient_steps"] == 4
    # every sampled value is one the typed loader accepts
    load_hyperparams("sac", overrides=hp)


def test_objective_is_the_negated_mean_rmse_with_failed_episodes_at_least_f_d():
    # 0.2 N tracked; never touched (NaN) counts as F_d = 2; unsafe at 0.5 N counts as 2,
    # unsafe at 3 N stays 3
    value = validation_objective([0.2, np.nan, 0.5, 3.0], [False, False, True, True], 2.0)
    assert value == -np.mean([0.2, 2.0, 2.0, 3.0])
    assert validation_objective([0.4], [False], 2.0) == -0.4


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--optimize", "--n-trials", "0", "--n-timesteps", "256"], "--n-trials=0"),
        (["--optimize", "--n-trials", "2"], "--n-timesteps: required"),
        (["--optimize", "--n-trials", "2", "--n-timesteps", "100"], "--n-timesteps=100"),
        (
            ["--optimize", "--n-trials", "1", "--n-timesteps", "9999", "--n-evaluations", "0"],
            "--n-evaluations=0",
        ),
        (
            ["--optimize", "--n-trials", "1", "--n-timesteps", "9999", "--n-startup-trials", "-1"],
            "--n-startup-trials=-1",
        ),
        (["--optimize", "--n-trials", "1", "--n-timesteps", "9999", "--out", "x"], "--out"),
        (
            ["--optimize", "--n-trials", "1", "--n-timesteps", "9999", "--budget", "full"],
            "--budget",
        ),
        (
            [
                "--optimize",
                "--n-trials",
                "1",
                "--n-timesteps",
                "9999",
                "--set",
                "total_timesteps=5",
            ],
            "total_timesteps",
        ),
        (["--optimize", "--n-trials", "1", "--n-timesteps", "9999", "--set", "gama=0.9"], "gama"),
        (["--n-trials", "2"], "--n-trials: only with --optimize"),
        (["--study-out", "x"], "--study-out: only with --optimize"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(tmp_path, capsys, monkeypatch, extra, message):
    monkeypatch.chdir(tmp_path)
    assert main(["--algo", "ppo", *extra]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("softcontact-train: ") and message in err[0]
    assert not (tmp_path / "results").exists()  # no study folder for a bad command


def test_unknown_agent_is_one_line_and_exit_2(tmp_path, capsys):
    argv = ["--algo", "nope", "--optimize", "--n-trials", "1", "--n-timesteps", "9999"]
    assert main([*argv, "--study-out", str(tmp_path / "s")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "algo='nope'" in err[0]
    assert not (tmp_path / "s").exists()
