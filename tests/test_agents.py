"""The SB3 view of the batched reduced backend."""

import numpy as np
import pytest

from agents.vec_env import BatchedVecEnv
from softcontact_env.envs import SoftContactEnv


def test_batched_vec_env_equals_single_envs_with_sb3_autoreset():
    n, steps = 3, 40
    venv = BatchedVecEnv("static_cubes", num_envs=n, overrides={"task.duration_s": 0.5})
    venv.seed(10)
    obs_v = venv.reset()
    actions = np.random.default_rng(0).uniform(-1, 1, (steps, n, 3)).astype(np.float32)
    trace = []
    for k in range(steps):
        o, r, d, infos = venv.step(actions[k])
        trace.append((o.copy(), r.copy(), d.copy(), infos))
    for i in range(n):
        env = SoftContactEnv("static_cubes", backend="reduced", duration_s=0.5)
        o, _ = env.reset(seed=10 + i)
        assert np.array_equal(o, obs_v[i])
        for k in range(steps):
            o, r, te, tr, _ = env.step(actions[k, i])
            ov, rv, dv, infos = trace[k]
            assert r == pytest.approx(float(rv[i]), rel=1e-6)
            assert dv[i] == (te or tr)
            if te or tr:  # SB3: same-step reset, the last observation in the info
                assert np.array_equal(infos[i]["terminal_observation"], o)
                assert infos[i]["TimeLimit.truncated"] == (tr and not te)
                o, _ = env.reset()
            assert np.array_equal(o, ov[i])


def test_sac_trains_a_few_hundred_steps_on_the_batched_backend(tmp_path):
    from stable_baselines3 import SAC
    from stable_baselines3.common.vec_env import VecMonitor

    venv = VecMonitor(
        BatchedVecEnv("pulsating_membrane", num_envs=8, overrides={"task.duration_s": 1.0})
    )
    venv.seed(0)
    model = SAC(
        "MlpPolicy",
        venv,
        learning_starts=64,
        batch_size=64,
        buffer_size=2000,
        train_freq=1,
        gradient_steps=1,
        policy_kwargs={"net_arch": [32, 32]},
        seed=0,
        device="cpu",
    )
    model.learn(total_timesteps=400)
    model.save(tmp_path / "sac")
    obs = venv.reset()
    action, _ = model.predict(obs, deterministic=True)
    assert action.shape == (8, 3) and np.all(np.abs(action) <= 1)


def test_train_script_smoke_and_learned_policy_acts(tmp_path):
    # the real training script for a few hundred steps in a temporary folder (rl-zoo style)
    from agents.policy import LearnedPolicy
    from agents.train import main

    out = tmp_path / "ppo-seed0"
    args = ["--algo", "ppo", "--seed", "0", "--out", str(out)]
    sets = ["total_timesteps=256", "n_envs=4", "n_steps=32", "batch_size=64", "n_eval_episodes=1"]
    assert main(args + [x for s in sets for x in ("--set", s)]) == 0
    for name in ("model.zip", "vecnormalize.npz", "config.yaml", "train.json"):
        assert (out / name).is_file()
    env = SoftContactEnv("static_cubes", backend="reduced", duration_s=0.3)
    policy = LearnedPolicy(env, out)
    obs, info = env.reset(seed=0)
    policy.reset(info)
    first = policy.act(obs, info)
    assert first.shape == (3,) and np.all(np.abs(first) <= 1)
    # deterministic: the same observation gives the same action
    assert np.array_equal(policy.act(obs, info), first)
    # a gains_ff env does not fit an agent trained on gains
    with pytest.raises(ValueError, match="action_mode"):
        LearnedPolicy(
            SoftContactEnv("static_cubes", backend="reduced", action_mode="gains_ff"), out
        )


def test_train_rejects_bad_settings(tmp_path, capsys):
    from agents.train import load_hyperparams, main

    with pytest.raises(ValueError, match="no_such_key"):
        load_hyperparams("sac", overrides={"no_such_key": 1})
    with pytest.raises(ValueError, match="total_timesteps"):
        load_hyperparams("sac", overrides={"total_timesteps": 0})
    with pytest.raises(ValueError, match="algo"):
        load_hyperparams("a2c")
    assert main(["--algo", "sac", "--set", "nokey", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("softcontact-train:")
    from agents.policy import LearnedPolicy

    with pytest.raises(ValueError, match="run_dir"):
        LearnedPolicy(SoftContactEnv("static_cubes", backend="reduced"), tmp_path)


def test_training_seeds_stay_inside_the_train_split():
    from agents.train import _train_seed
    from softcontact_env.config import load_scenario

    cfg = load_scenario("random_tissue")
    lo, hi = cfg.random_tissue.train_seeds
    assert _train_seed(cfg, 3, 16) == lo + 48
    with pytest.raises(ValueError, match="train_seeds"):
        _train_seed(cfg, hi // 16, 16)
