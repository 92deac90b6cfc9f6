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
