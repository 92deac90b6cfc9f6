"""Plain SB3 on a softcontact-train run folder: agents.policy.load_vecnormalize builds the
VecNormalize SB3's own VecNormalize.load cannot read from vecnormalize.npz."""

import gymnasium as gym
import numpy as np
import pytest

import softcontact_env  # noqa: F401  (registers the IDs)
from agents.policy import load_vecnormalize
from agents.train import TrainArgs, train

TINY = {"total_timesteps": 256, "n_envs": 4, "n_steps": 32, "batch_size": 64, "eval_freq": 10**6}


@pytest.fixture(scope="module")
def ppo_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("runs") / "ppo-seed0"
    train(TrainArgs("ppo", 0, out, None, dict(TINY)))
    return out


def _venv():
    from stable_baselines3.common.vec_env import DummyVecEnv

    return DummyVecEnv([lambda: gym.make("SoftContact/RandomTissue-Reduced-v0", duration_s=0.4)])


@pytest.mark.slow  # ~10 s: trains a tiny PPO run
def test_load_vecnormalize_then_plain_sb3_predicts(ppo_run):
    from stable_baselines3 import PPO
    from stable_baselines3.common.evaluation import evaluate_policy

    venv = load_vecnormalize(ppo_run, _venv())
    assert not venv.training and not venv.norm_reward
    with np.load(ppo_run / "vecnormalize.npz") as d:
        np.testing.assert_array_equal(venv.obs_rms.mean, d["obs_mean"])
        np.testing.assert_array_equal(venv.obs_rms.var, d["obs_var"])
        assert venv.obs_rms.count == float(d["obs_count"])
        raw = venv.venv.reset()
        want = np.clip(
            (raw - d["obs_mean"]) / np.sqrt(d["obs_var"] + d["epsilon"]),
            -d["clip_obs"],
            d["clip_obs"],
        )
    np.testing.assert_allclose(venv.normalize_obs(raw), want, rtol=1e-6)
    # without env=: the run's observation bounds are its training scenario's (the same size)
    model = PPO.load(ppo_run / "model.zip", device="cpu")
    mean, _ = evaluate_policy(model, venv, n_eval_episodes=2, deterministic=True)
    assert np.isfinite(mean) and mean < 0


def test_load_vecnormalize_names_a_missing_folder_and_file(tmp_path):
    with pytest.raises(ValueError, match="no such run folder"):
        load_vecnormalize(tmp_path / "nope", _venv())
    with pytest.raises(ValueError, match="vecnormalize.npz: no such file"):
        load_vecnormalize(tmp_path, _venv())
