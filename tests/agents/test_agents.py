"""The SB3 view of the batched reduced backend."""

import pickle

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


@pytest.mark.parametrize("info_keys", [(), ("force_true_ticks", "unsafe")])
def test_batched_vec_env_equals_single_envs_exactly_on_a_procedural_scenario(info_keys):
    # what a training run sees, bit for bit (issue 25 item 3: step_wait's info dicts built
    # only where needed, a procedural reset recomputing only its own row): observations,
    # float32 rewards, dones and every info dict entry of BatchedVecEnv against one
    # SoftContactEnv(backend="reduced") per sub-env, across SB3 autoresets that draw new
    # random tissues; episodes of different lengths (a low force limit ends one early)
    n, steps = 4, 45
    over = {"task.duration_s": 0.3, "task.force_max_n": 6.0}
    venv = BatchedVecEnv("random_tissue", num_envs=n, overrides=over, info_keys=info_keys)
    venv.seed(7)
    obs_v = venv.reset()
    rng = np.random.default_rng(1)
    actions = rng.uniform(-1, 1, (steps, n, 3)).astype(np.float32)
    trace = []
    for k in range(steps):
        o, r, d, infos = venv.step(actions[k])
        assert o.dtype == np.float32 and r.dtype == np.float32 and d.dtype == bool
        trace.append((o.copy(), r.copy(), d.copy(), infos))
    ended, unsafe = 0, 0
    for i in range(n):
        env = SoftContactEnv("random_tissue", backend="reduced", overrides=over)
        o, _ = env.reset(seed=7 + i)
        assert np.array_equal(o, obs_v[i])
        for k in range(steps):
            o, r, te, tr, info = env.step(actions[k, i])
            ov, rv, dv, infos = trace[k]
            assert rv[i] == np.float32(r)
            assert dv[i] == (te or tr)
            want = {key: info[key] for key in info_keys}
            if te or tr:  # SB3: same-step reset, the last observation in the info
                ended += 1
                want["terminal_observation"] = o
                want["TimeLimit.truncated"] = tr and not te
                want["unsafe"] = bool(info["unsafe"])
                unsafe += te
                o, _ = env.reset()
            assert infos[i].keys() == want.keys()
            for key, value in want.items():
                assert np.array_equal(infos[i][key], value), key
                assert np.asarray(infos[i][key]).dtype == np.asarray(value).dtype, key
            assert np.array_equal(o, ov[i])
    assert ended >= 2 * n and unsafe >= 1  # every sub-env reset twice, one ended early


@pytest.mark.slow  # ~17 s: SAC training (make test-all)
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
    probe = venv.reset()
    before, _ = model.predict(probe, deterministic=True)
    model.learn(total_timesteps=400)
    # 50 steps per environment = one 1 s episode each: SB3 saw every episode end (the batched
    # env's done flags and same-step resets reach VecMonitor)
    lengths = [ep["l"] for ep in model.ep_info_buffer]
    assert lengths == [50] * 8
    # the gradient steps changed the policy, and the saved model acts like the trained one
    after, _ = model.predict(probe, deterministic=True)
    assert not np.allclose(after, before)
    model.save(tmp_path / "sac")
    again, _ = SAC.load(tmp_path / "sac", device="cpu").predict(probe, deterministic=True)
    assert np.array_equal(again, after)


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
    assert first.shape == (3,) and first.dtype == np.float32
    # deterministic: the same observation gives the same action; another, another
    assert np.array_equal(policy.act(obs, info), first)
    for _ in range(10):
        obs, *_ = env.step(first)
    assert not np.array_equal(policy.act(obs, info), first)
    # a gains_ff env does not fit an agent trained on gains
    with pytest.raises(ValueError, match="action_mode"):
        LearnedPolicy(
            SoftContactEnv("static_cubes", backend="reduced", action_mode="gains_ff"), out
        )
    # a second policy of the same run shares the loaded model (loaded once, in eval mode,
    # which training mode can still leave) and gets its own copy of the run config
    other = LearnedPolicy(env, out)
    assert other.model is policy.model and not policy.model.policy.training
    assert np.array_equal(other.act(obs, info), policy.act(obs, info))
    from agents.policy import read_run_config

    hp = read_run_config(out)
    hp["algo"] = "changed"
    assert read_run_config(out)["algo"] == "ppo"
    model_policy = policy.model.policy
    pickle.loads(pickle.dumps(model_policy))  # still pickles with the eval-mode shortcut
    model_policy.set_training_mode(True)
    assert model_policy.training
    model_policy.set_training_mode(False)
    assert not model_policy.training
    # a changed model file is loaded anew
    (out / "model.zip").write_bytes((out / "model.zip").read_bytes() + b"")
    import os

    st = (out / "model.zip").stat()
    os.utime(out / "model.zip", ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))
    assert LearnedPolicy(env, out).model is not policy.model


def _saved_obs_statistics(run):
    """``(mean, var, clip, epsilon)`` of the observation normalisation a run saved (the
    arrays of ``vecnormalize.npz``, or SB3's pickled ``vecnormalize.pkl``)."""
    if (run / "vecnormalize.npz").is_file():
        with np.load(run / "vecnormalize.npz") as d:
            return d["obs_mean"], d["obs_var"], float(d["clip_obs"]), float(d["epsilon"])
    with open(run / "vecnormalize.pkl", "rb") as f:
        vn = pickle.load(f)  # our own file, just written by the training script
    return vn.obs_rms.mean, vn.obs_rms.var, float(vn.clip_obs), float(vn.epsilon)


def _save_obs_statistics(run, mean, var):
    if (run / "vecnormalize.npz").is_file():
        with np.load(run / "vecnormalize.npz") as d:
            arrays = {k: d[k] for k in d.files}
        np.savez(run / "vecnormalize.npz", **{**arrays, "obs_mean": mean, "obs_var": var})
        return
    with open(run / "vecnormalize.pkl", "rb") as f:
        vn = pickle.load(f)
    vn.set_venv(BatchedVecEnv("static_cubes", num_envs=1))  # unpickled without one
    vn.obs_rms.mean, vn.obs_rms.var = mean, var
    vn.save(run / "vecnormalize.pkl")


def test_learned_policy_normalises_the_observation_with_the_saved_statistics(tmp_path):
    # the agent acts on (obs - mean) / sqrt(var + eps), clipped, with the statistics the run
    # saved: its action is the SB3 model's on that, and it follows the saved file
    from agents.policy import LearnedPolicy
    from agents.train import main

    out = tmp_path / "ppo-seed0"
    sets = ["total_timesteps=256", "n_envs=4", "n_steps=32", "batch_size=64", "n_eval_episodes=1"]
    args = ["--algo", "ppo", "--seed", "0", "--out", str(out)]
    assert main(args + [x for s in sets for x in ("--set", s)]) == 0
    env = SoftContactEnv("static_cubes", backend="reduced", duration_s=1.0)
    obs, info = env.reset(seed=0)
    for _ in range(20):  # into contact: an observation far from the all-zero start
        obs, *_ = env.step(env.mapper.from_params(533.0))
    policy = LearnedPolicy(env, out)
    mean, var, clip, eps = _saved_obs_statistics(out)
    assert mean.shape == obs.shape and np.ptp(mean) > 0  # statistics of the training rollouts

    def model_action(mean, var):
        x = np.clip((obs.astype(np.float64) - mean) / np.sqrt(var + eps), -clip, clip)
        action, _ = policy.model.predict(x[None].astype(np.float32), deterministic=True)
        return action[0]

    acted = policy.act(obs, info)
    np.testing.assert_allclose(acted, model_action(mean, var), rtol=0, atol=1e-6)
    # without the normalisation the model would act otherwise
    raw, _ = policy.model.predict(obs[None], deterministic=True)
    assert np.abs(raw[0] - acted).max() > 1e-3
    # other saved statistics, other actions: the ones the model takes under them
    mean2, var2 = mean + 2.0 * np.sqrt(var + eps), 9.0 * var
    _save_obs_statistics(out, mean2, var2)
    shifted = LearnedPolicy(env, out).act(obs, info)
    np.testing.assert_allclose(shifted, model_action(mean2, var2), rtol=0, atol=1e-6)
    assert np.abs(shifted - acted).max() > 1e-3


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


def test_a_training_run_resets_on_its_own_seeds_not_the_models():
    """SB3's constructor seeds the env with ``seed + i``; build_run seeds it again with the
    run's own streams ``first + i``, so that training seeds 0 and 2 share no tissue stream
    (they shared all but two of them before the fix)."""
    from agents.train import TrainArgs, _train_seed, build_run
    from softcontact_env.config import load_scenario

    sets = {
        "n_envs": 4,
        "total_timesteps": 64,
        "n_steps": 16,
        "batch_size": 64,
        "n_eval_episodes": 1,
    }
    cfg = load_scenario("random_tissue")
    pending = {}
    for seed in (0, 2):
        r = build_run(TrainArgs("ppo", seed, "/tmp/unused", None, dict(sets)))
        try:
            inner = r.model.get_env().unwrapped
            pending[seed] = list(inner._seeds)
        finally:
            r.venv.close()
            r.eval_env.close()
        first = _train_seed(cfg, seed, 4)
        assert pending[seed] == list(range(first, first + 4))
    assert not set(pending[0]) & set(pending[2])


def test_batched_vec_env_refuses_a_step_before_reset():
    # issue 29, item 9: it stepped silently from the state of its construction
    from gymnasium.error import ResetNeeded

    venv = BatchedVecEnv("static_cubes", num_envs=2)
    with pytest.raises(ResetNeeded, match="before reset"):
        venv.step(np.zeros((2, venv.action_space.shape[0])))
    venv.reset()
    venv.step(np.zeros((2, venv.action_space.shape[0])))


def test_batched_vec_env_clips_a_huge_action_as_the_single_env_does():
    # issue 29, item 9: 1e300 was refused (an overflow to inf in float32); the single env clips
    venv = BatchedVecEnv("static_cubes", num_envs=1)
    venv.seed(3)
    venv.reset()
    obs, reward, _, _ = venv.step(np.array([[1e300, -1e300, 1e300]]))
    env = SoftContactEnv("static_cubes", backend="reduced")
    env.reset(seed=3)
    obs1, reward1, *_ = env.step(np.array([1e300, -1e300, 1e300]))
    assert np.isfinite(obs).all() and np.isfinite(reward).all()
    np.testing.assert_array_equal(obs[0], obs1.astype(np.float32))
    assert reward[0] == np.float32(reward1)


def test_a_run_reproduces_bit_for_bit_at_the_same_seed_and_thread_count(tmp_path, capsys):
    """What the README's 'What reproduces where' promises of the agents: the same model
    file bytes from the same seed and torch thread count (softcontact-train --threads)."""
    import zipfile

    from agents.train import main

    sets = ["total_timesteps=512", "n_envs=4", "n_steps=32", "batch_size=64", "n_eval_episodes=1"]
    weights = []
    for run in ("a", "b"):
        out = tmp_path / run
        argv = ["--algo", "ppo", "--seed", "3", "--threads", "1", "--out", str(out)]
        assert main(argv + [x for s in sets for x in ("--set", s)]) == 0
        weights.append(zipfile.ZipFile(out / "model.zip").read("policy.pth"))
    assert weights[0] == weights[1]
    assert main(["--algo", "ppo", "--threads", "0", "--out", str(tmp_path / "c")]) == 2
    assert "--threads=0" in capsys.readouterr().err


def test_reward_overrides_set_the_training_envs_reward_weights_only():
    """``reward_overrides``: the training and validation envs run the scenario with the
    agent's reward weights; the shipped scenario keeps its own; bad keys and values are
    ValueErrors naming the field."""
    from agents.hyperparams import load_hyperparams
    from agents.train import TrainArgs, build_run
    from softcontact_env.config import load_scenario

    sets = {
        "n_envs": 2,
        "total_timesteps": 64,
        "n_steps": 16,
        "batch_size": 32,
        "n_eval_episodes": 1,
        "reward_overrides": {"weight_overshoot": 0.0, "weight_action_rate": 0.5},
    }
    r = build_run(TrainArgs("ppo", 0, "/tmp/unused", None, sets))
    try:
        for venv in (r.venv, r.eval_env):
            task = venv.unwrapped.scenario.task
            assert (task.weight_overshoot, task.weight_action_rate) == (0.0, 0.5)
    finally:
        r.venv.close()
        r.eval_env.close()
    shipped = load_scenario("random_tissue").task
    assert (shipped.weight_overshoot, shipped.weight_action_rate) == (1.0, 0.01)
    with pytest.raises(ValueError, match=r"reward_overrides\.force_max_n"):
        load_hyperparams("ppo", overrides={"reward_overrides": {"force_max_n": 30.0}})
    with pytest.raises(ValueError, match=r"reward_overrides\.weight_overshoot=-1"):
        load_hyperparams("ppo", overrides={"reward_overrides.weight_overshoot": -1.0})
