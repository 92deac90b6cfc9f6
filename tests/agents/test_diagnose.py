"""agents.diagnose: the smoke run of the tool, its errors, that its probe changes no number of
the training, and the two defects its runs found (docs/agents-diagnosis.md), fixed in the
shipped normalize block: each test fails with SB3's defaults (epsilon 1e-8, clip_reward 10)."""

import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from agents.diagnose import DiagnoseSettings, main
from agents.hyperparams import agent_names
from softcontact_env.config import load_scenario

SCENARIOS = Path(__file__).resolve().parents[2] / "configs" / "scenarios"
#: a few hundred steps on two envs: one PPO rollout per 32 steps
TINY = ["--set", "n_envs=2", "--set", "n_steps=32", "--set", "batch_size=32"]
TINY += ["--set", "n_epochs=1", "--set", "n_eval_episodes=2", "--noise-episodes", "2"]


@pytest.fixture
def short_scenario(tmp_path):
    """random_tissue with 0.4 s episodes (20 steps): episodes end inside a tiny budget."""
    path = tmp_path / "short.yaml"
    data = yaml.safe_load(open(SCENARIOS / "random_tissue.yaml"))
    data.setdefault("task", {})["duration_s"] = 0.4
    path.write_text(yaml.safe_dump(data))
    return str(path)


def test_diagnose_smoke_writes_the_report_and_checks_the_bootstrap(tmp_path, short_scenario):
    out = tmp_path / "run"
    argv = ["--algo", "ppo", "--budget-steps", "128", "--out", str(out), *TINY]
    assert main([*argv, "--set", f"scenario={short_scenario}"]) == 0
    report = json.loads((out / "diagnosis.json").read_text())
    assert (out / "diagnosis.md").read_text().startswith("# Diagnosis: ppo seed 0")
    assert set(report["policies"]) == {
        "initial_deterministic",
        "initial_stochastic",
        "trained_deterministic",
        "trained_stochastic",
    }
    for r in report["policies"].values():
        assert set(r["terms_mean_per_step"]) == {"tracking", "overshoot", "action_rate", "unsafe"}
        assert set(r["actions"]) == {"k_hat", "kp_mult", "ki_mult"}
    # the zero action: the log-scale midpoint of 50..5000 N/m, the nominal PI gains
    z = report["zero_action"]
    assert z["k_hat_n_per_m"] == pytest.approx(500.0)
    assert z["kp_mult"] == pytest.approx(1.0) and z["ki_mult"] == pytest.approx(1.0)
    # every time-limit end reached SB3 with its flags, and PPO bootstrapped exactly there
    tr = report["truncation"]
    assert tr["ended_truncated"] > 0
    assert tr["ended_with_terminal_observation"] == tr["episodes_ended"]
    assert tr["truncated_flag_on_unsafe_end"] == 0
    assert tr["bootstrapped_entries"] == tr["ended_truncated"]
    assert tr["bootstrap_max_abs_error"] < 1e-5 and tr["other_entries_max_abs_error"] == 0.0
    # the deterministic evaluation equals train.json's (the same seeds and statistics)
    final = json.loads((out / "train.json").read_text())["final_eval_return"]
    assert report["policies"]["trained_deterministic"]["return_mean"] == pytest.approx(
        final, rel=1e-5
    )


def test_diagnose_probe_changes_no_number_of_the_training(tmp_path, short_scenario):
    from stable_baselines3 import PPO

    from agents.diagnose import _probed_training, _Record
    from agents.train import TrainArgs, train

    overrides = {
        "scenario": short_scenario,
        "n_envs": 2,
        "n_steps": 32,
        "batch_size": 32,
        "n_epochs": 1,
        "total_timesteps": 128,
        "n_eval_episodes": 1,
    }
    plain = train(TrainArgs("ppo", 0, tmp_path / "plain", overrides=overrides))
    with _probed_training(_Record(), 128):
        probed = train(TrainArgs("ppo", 0, tmp_path / "probed", overrides=overrides))
    a = PPO.load(plain / "model.zip", device="cpu").policy.state_dict()
    b = PPO.load(probed / "model.zip", device="cpu").policy.state_dict()
    assert all(np.array_equal(a[k].numpy(), b[k].numpy()) for k in a)
    # and the lookup is restored
    import agents.train
    from agents.algos import _algo_class

    assert agents.train._algo_class is _algo_class


@pytest.mark.parametrize(
    "argv, field",
    [
        (["--budget-steps", "0"], "budget_steps=0"),
        (["--seed", "-1"], "seed=-1"),
        (["--noise-episodes", "0"], "noise_episodes=0"),
        (["--algo", "nope"], "algo='nope'"),
        (["--algo", "residual_sac_adaptive_rls"], "residual"),
    ],
)
def test_diagnose_bad_input_is_a_one_line_error(tmp_path, capsys, argv, field):
    assert main([*argv, "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("agents.diagnose: ") and field in err and "\n" not in err
    assert not (tmp_path / "x").exists()


def test_diagnose_settings_check_their_fields():
    with pytest.raises(ValueError, match="noise_episodes=101"):
        DiagnoseSettings(noise_episodes=101)
    assert DiagnoseSettings(algo="sac", seed=3).folder.as_posix() == "results/diagnose/sac-seed3"


@pytest.mark.parametrize("agent", agent_names())
def test_unsafe_penalty_keeps_its_steps_left_scaling_after_reward_normalisation(agent):
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    from agents.hyperparams import load_hyperparams
    from softcontact_env.envs import SoftContactEnv

    hp = load_hyperparams(agent)
    cfg = load_scenario(hp["scenario"])
    t = cfg.task
    venv = VecNormalize(
        DummyVecEnv([lambda: SoftContactEnv(hp["scenario"], backend="reduced")]),
        **hp["normalize"],
    )
    venv.ret_rms.var = np.array(9.33**2)  # the return RMS std measured after 100k PPO steps
    early = venv.normalize_reward(np.array([-(t.weight_unsafe + t.max_episode_steps - 1)]))
    late = venv.normalize_reward(np.array([-(t.weight_unsafe + 100.0)]))
    assert early[0] < late[0]  # an unsafe end 449 steps early costs more than 100 steps early


@pytest.mark.parametrize("agent", agent_names())
def test_probe_displacement_keeps_unit_scale_after_observation_normalisation(agent):
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    from agents.hyperparams import load_hyperparams
    from softcontact_env.envs import SoftContactEnv

    hp = load_hyperparams(agent)
    env = SoftContactEnv(hp["scenario"], backend="reduced")
    venv = VecNormalize(DummyVecEnv([lambda: env]), **hp["normalize"])
    sl = env.obs_layout["probe_displacement"]
    std = 3.36e-5  # m, the running std measured after 100k PPO steps (seed 0)
    venv.obs_rms.var[sl] = std**2
    sample = np.zeros(env.observation_space.shape, dtype=np.float32)
    sample[sl] = std  # one standard deviation
    assert venv.normalize_obs(sample)[sl].min() > 0.9
