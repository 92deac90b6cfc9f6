"""Training's evaluations are reproducible: fixed validation seeds, plain-SB3 equality, the
leaderboard's metric recorded, budgets, the CSV log in the run folder."""

import json

import numpy as np
import pytest

from agents.train import TrainArgs, load_hyperparams, make_eval_env, train

TINY = {
    "total_timesteps": 256,
    "n_envs": 4,
    "n_steps": 32,
    "batch_size": 64,
    "n_eval_episodes": 2,
    "eval_freq": 16,
}


@pytest.fixture(scope="module")
def ppo_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("runs") / "ppo-seed0"
    train(TrainArgs("ppo", 0, out, None, dict(TINY)))
    return out


def _plain_sb3_eval(run, seed0):
    """``evaluate_policy`` of the saved model on an eval env seeded at ``seed0``, observations
    normalised with the saved statistics: what a user would do with plain SB3."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.evaluation import evaluate_policy

    env = make_eval_env(load_hyperparams("ppo"), 2)
    with np.load(run / "vecnormalize.npz") as d:
        env.obs_rms.mean, env.obs_rms.var = d["obs_mean"], d["obs_var"]
        env.obs_rms.count = float(d["obs_count"])
    env.seed(seed0)
    model = PPO.load(run / "model.zip", device="cpu")
    mean, _ = evaluate_policy(model, env, n_eval_episodes=2, deterministic=True)
    return mean


@pytest.mark.slow
def test_final_eval_return_equals_plain_sb3_evaluate_policy_on_the_saved_seeds(ppo_run):
    info = json.loads((ppo_run / "train.json").read_text())
    seeds = info["eval_seeds"]
    # validation seeds: just below random_tissue's test seeds, above its train seeds
    assert seeds == [999_900, 999_901]
    first = _plain_sb3_eval(ppo_run, seeds[0])
    assert info["final_eval_return"] == pytest.approx(first, rel=1e-6)
    # a second evaluation of the same model gives the same return
    assert _plain_sb3_eval(ppo_run, seeds[0]) == pytest.approx(first, rel=1e-12)


def test_every_evaluation_scores_the_same_tissues_and_records_the_rmse(ppo_run):
    with np.load(ppo_run / "evaluations.npz") as d:
        results, rmse, unsafe, seeds = d["results"], d["rmse_n"], d["unsafe"], d["seeds"]
        timesteps = d["timesteps"]
    # 256 steps / 4 envs = 64 calls, every 16 calls -> 4 evaluations of 2 episodes
    assert results.shape == rmse.shape == unsafe.shape == (4, 2)
    assert list(seeds) == [999_900, 999_901]
    assert list(timesteps) == [64, 128, 192, 256]
    assert np.all(np.isfinite(rmse[~unsafe])) and np.all(rmse[np.isfinite(rmse)] > 0)
    # the CSV log of SB3 is in the run folder
    log = (ppo_run / "logs" / "progress.csv").read_text()
    assert "eval/rmse_n" in log.splitlines()[0]


def test_budgets_scale_timesteps_and_eval_freq():
    base = load_hyperparams("sac")
    full = load_hyperparams("sac", budget="full")
    assert full["total_timesteps"] == 10 * base["total_timesteps"]
    assert full["eval_freq"] == 10 * base["eval_freq"]
    # an explicit override wins over the budget
    assert load_hyperparams("sac", None, {"total_timesteps": 5}, "full")["total_timesteps"] == 5
    with pytest.raises(ValueError, match="budget='nightly'"):
        load_hyperparams("sac", budget="nightly")


@pytest.mark.slow
def test_two_evaluations_of_the_same_model_give_the_same_return(tmp_path):
    """The callback alone, twice on a frozen model: the eval env is reseeded each time (SB3's
    EvalCallback would draw new tissues for the second evaluation)."""
    from stable_baselines3 import PPO

    from agents.evaluation import FixedSeedEval
    from agents.vec_env import BatchedVecEnv

    norm = {"norm_obs": False}
    eval_env = make_eval_env({**load_hyperparams("ppo"), "normalize": norm}, 2)
    from stable_baselines3.common.logger import Logger
    from stable_baselines3.common.vec_env import VecNormalize

    train_env = VecNormalize(BatchedVecEnv("random_tissue", num_envs=2), norm_obs=False)
    model = PPO("MlpPolicy", train_env, seed=0, device="cpu")
    model.set_logger(Logger(None, []))
    cb = FixedSeedEval(
        eval_env,
        999_900,
        5.0,
        0.001,
        n_eval_episodes=2,
        eval_freq=1,
        log_path=str(tmp_path),
        verbose=0,
    )
    cb.init_callback(model)
    cb.on_step()
    cb.on_step()
    first, second = cb.evaluations_results
    assert first == second
    assert cb.rmse_n[0] == cb.rmse_n[1]
    # other seeds, other tissues: another return (the seeds matter)
    cb.first_seed = 999_950
    cb.on_step()
    assert cb.evaluations_results[2] != first
    # the recorded RMSE is the leaderboard's metric: EpisodeMetrics of the same episode
    from softcontact_env.envs import SoftContactEnv
    from softcontact_env.metrics import EpisodeMetrics

    env = SoftContactEnv("random_tissue", backend="reduced")
    obs, _ = env.reset(seed=999_901)
    m = EpisodeMetrics(env.unwrapped.scenario.task.dt_s, settle_s=1.0)
    done = False
    while not done:
        a, _ = model.predict(obs, deterministic=True)
        obs, r, te, tr, info = env.step(a)
        m.add(r, info)
        done = te or tr
    assert m.summary()["rmse_n"] == pytest.approx(cb.rmse_n[0][1], rel=1e-9)
    assert m.summary()["return"] == pytest.approx(first[1], rel=1e-5)


def test_learning_curve_figure_draws_the_validation_rmse_of_every_algorithm(tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from leaderboard.cli import learning_curve_figure
    from leaderboard.suite import load_benchmark

    cfg = load_benchmark("default")
    drawn = []
    real_plot = plt.Axes.plot

    def spy(ax, x, y, *a, **k):
        drawn.append((np.asarray(x), np.asarray(y)))
        return real_plot(ax, x, y, *a, **k)

    for seed, scale in ((0, 1.0), (1, 3.0)):
        run = tmp_path / f"ppo-seed{seed}"
        run.mkdir()
        rmse = scale * np.array([[2.0, 4.0], [1.0, 9.0]])
        unsafe = np.array([[False, False], [False, True]])
        np.savez(run / "evaluations.npz", timesteps=[100, 200], rmse_n=rmse, unsafe=unsafe)
    plt.Axes.plot = spy
    try:
        learning_curve_figure(cfg, tmp_path, tmp_path / "curves.png")
    finally:
        plt.Axes.plot = real_plot
    assert (tmp_path / "curves.png").read_bytes()[:4] == b"\x89PNG"
    ((steps, mean),) = drawn  # one panel: only ppo has runs
    # per seed: mean over safe episodes (3, 1) and (9, 3); then the mean over seeds
    assert list(steps) == [100, 200] and mean == pytest.approx([6.0, 2.0])
    # no agent folders: no figure
    learning_curve_figure(cfg, tmp_path / "none", tmp_path / "none.png")
    assert not (tmp_path / "none.png").exists()


def test_the_full_benchmark_trains_with_the_full_budget(tmp_path):
    from leaderboard.cli import _train_command, agent_is_stale
    from leaderboard.suite import load_benchmark

    assert load_benchmark("full").agents.budget == "full"
    assert load_benchmark("default").agents.budget == "default"
    args = TrainArgs("ppo", 0, tmp_path, None, {}, "full")
    assert "--budget full" in _train_command(args)
    assert agent_is_stale(args)
