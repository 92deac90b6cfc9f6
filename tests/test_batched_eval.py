"""The leaderboard's batched evaluation (a reduced cell's seeds in one vector env,
:func:`leaderboard.execute.run_cell`) gives the rows of one episode at a time, and the batched
RLS rows (:class:`baselines.estimators.RowBatch`) equal single estimators bit for bit."""

from __future__ import annotations

import math

import numpy as np
import pytest

from baselines.estimators import (
    KalmanRandomWalk,
    RLSAdaptiveForgetting,
    RLSExponentialForgetting,
    RowBatch,
)
from leaderboard.execute import _run_batched, batchable, cells, run_cell, run_episode, run_tasks
from leaderboard.suite import EpisodeTask

#: every reference policy that runs batched
BATCHED_POLICIES = (
    "fixed",
    "oracle",
    "adaptive_rls",
    "adaptive_rls_exp",
    "adaptive_kf",
    "adaptive_lockin",
    "adaptive_rls_ff",
    "predictive_ff",
    "predictive_ff_lockin",
)
#: short episodes whose force limit ends some of them early, at different steps
SHORT_UNSAFE = (("task.duration_s", 2.0), ("task.force_max_n", 6.0))


def _same_rows(a: list[dict], b: list[dict]) -> None:
    assert len(a) == len(b)
    for ra, rb in zip(a, b, strict=True):
        assert ra.keys() == rb.keys()
        for key in ra:
            if key == "wall_s":
                continue
            x, y = ra[key], rb[key]
            if isinstance(x, float) and math.isnan(x):
                assert isinstance(y, float) and math.isnan(y), key
            else:
                assert x == y, (key, ra["seed"], x, y)


def _probe_data(rng, ticks: int, n: int) -> tuple[np.ndarray, np.ndarray]:
    # a 0.05 mm probe into 800 N/m tissue that stiffens 2.5x halfway, 3 mN of force noise
    d = rng.normal(0.0, 5e-5, (ticks, n))
    f = 800.0 * d + rng.normal(0.0, 3e-3, d.shape)
    f[ticks // 2 :] *= 2.5
    return d, f


@pytest.mark.parametrize("compiled", [True, False])
@pytest.mark.parametrize("cls", [RLSAdaptiveForgetting, RLSExponentialForgetting])
def test_row_batch_equals_single_estimators(cls, compiled):
    n, steps, t = 5, 300, 20
    rng = np.random.default_rng(3)
    d, f = _probe_data(rng, steps * t, n)
    d[417, 2] = np.nan  # one bad sample: row 2 holds its state, the others do not notice
    d[1000:5000, 3] = 0.0  # no excitation: the exponential variant's trace cap
    singles = [cls(1e-3) for _ in range(n)]
    batch = RowBatch([cls(1e-3) for _ in range(n)])
    capped = False
    for k in range(steps):
        if k == 25:  # row 1 starts a new episode
            singles[1].reset()
            batch.rows[1].reset()
        sl = slice(k * t, (k + 1) * t)
        batch.step(d[sl].T, f[sl].T, compiled=compiled)
        for i in range(n):
            worst = singles[i].update_ticks(d[sl, i], f[sl, i])
            assert batch.rows[i].update_ticks(d[sl, i], f[sl, i]) == worst
            assert batch.rows[i].stiffness == singles[i].stiffness
            assert batch.rows[i].damping == singles[i].damping
            assert batch.rows[i].error == singles[i].error
        capped |= bool(np.trace(singles[3].P) >= getattr(singles[3], "p_max", np.inf))
    assert singles[2].n_skipped == 1
    assert capped == (cls is RLSExponentialForgetting)


@pytest.mark.parametrize("cls", [RLSAdaptiveForgetting, RLSExponentialForgetting])
def test_a_single_estimators_compiled_ticks_equal_its_numpy_update(cls, monkeypatch):
    # update_ticks of a batch_shape () estimator runs as a batch of one in the numba kernels
    import baselines.estimators as estimators

    steps, t = 300, 20
    d, f = _probe_data(np.random.default_rng(4), steps * t, 1)
    d, f = d[:, 0], f[:, 0]
    d[417] = np.nan  # a bad sample mid-step, another at a step's first tick
    f[2000] = np.inf
    d[3000:5000] = 0.0  # no excitation: the exponential variant's trace cap
    fast, slow = cls(1e-3), cls(1e-3)
    for k in range(steps):
        sl = slice(k * t, (k + 1) * t)
        if k == 150:
            assert fast.n_skipped == 2  # both bad samples were seen
            fast.reset()
            slow.reset()
        worst = fast.update_ticks(d[sl], f[sl])
        monkeypatch.setattr(estimators, "COMPILED_TICKS", False)
        assert slow.update_ticks(d[sl], f[sl]) == worst
        monkeypatch.setattr(estimators, "COMPILED_TICKS", True)
        for key in ("_theta", "P", "error", "forgetting", "_e2", "_d_prev", "_f_prev",
                    "n_skipped", "_stale"):
            a, b = np.asarray(getattr(fast, key)), np.asarray(getattr(slow, key))
            assert a.shape == b.shape and np.array_equal(a, b), (k, key)
        assert fast.n_updates == slow.n_updates and fast.batch_shape == ()
        assert fast.stiffness == slow.stiffness and fast.damping == slow.damping
    assert fast.n_skipped == 0


def test_row_batch_refuses_what_it_cannot_batch():
    with pytest.raises(ValueError, match="cannot join"):
        RowBatch([RLSAdaptiveForgetting(1e-3), RLSExponentialForgetting(1e-3)])
    with pytest.raises(ValueError, match="cannot join"):
        RowBatch([KalmanRandomWalk(1e-3)])
    with pytest.raises(ValueError, match="settings differ"):
        RowBatch([RLSAdaptiveForgetting(1e-3), RLSAdaptiveForgetting(1e-3, e0=0.01)])
    batch = RowBatch([RLSAdaptiveForgetting(1e-3) for _ in range(2)])
    with pytest.raises(RuntimeError, match="before its RowBatch.step"):
        batch.rows[0].update_ticks(np.zeros(3), np.zeros(3))
    batch.step(np.zeros((2, 3)), np.zeros((2, 3)))
    with pytest.raises(RuntimeError, match="other samples"):
        batch.rows[0].update_ticks(np.ones(3), np.zeros(3))


@pytest.mark.parametrize("policy", BATCHED_POLICIES)
def test_run_cell_rows_equal_run_episode_rows(policy):
    # random tissue: a tissue each seed, with and without layers and nodules; the force
    # limit ends episodes at different steps, the others run on in the batch
    tasks = [
        EpisodeTask(policy, "random_tissue", "reduced", s, scenario_overrides=SHORT_UNSAFE,
                    settle_s=0.5)
        for s in range(4)
    ]
    assert all(batchable(t) for t in tasks)
    batched = _run_batched(tasks)
    single = [run_episode(t) for t in tasks]
    _same_rows(batched, single)
    assert len({r["steps"] for r in single}) > 1  # the episodes ended at different steps


def test_run_cell_failed_rows_equal_run_episode_rows(monkeypatch):
    from baselines import policies

    def act(self, obs, info=None):
        # a policy that returns NaN once the force passes 4 N (seed-dependent times)
        if info and info.get("force_true", 0.0) > 4.0:
            return np.full(3, np.nan)
        return self._action(self.k_safe)

    monkeypatch.setattr(policies.FixedGains, "act", act)
    tasks = [
        EpisodeTask("fixed", "static_cubes", "reduced", s,
                    scenario_overrides=(("task.duration_s", 1.5),), settle_s=0.5)
        for s in range(3)
    ]
    batched = _run_batched(tasks)
    single = [run_episode(t) for t in tasks]
    _same_rows(batched, single)
    assert any(r["failed"] for r in single)


def test_run_tasks_batched_equals_one_at_a_time():
    ov = (("task.duration_s", 1.0),)
    tasks = [
        EpisodeTask(p, "static_cubes", "reduced", s, scenario_overrides=ov, settle_s=0.5)
        for p in ("adaptive_rls", "clairvoyant")
        for s in range(2)
    ]
    tasks.insert(1, EpisodeTask("fixed", "static_cubes", "reduced", 0, scenario_overrides=ov,
                                settle_s=0.5))
    assert cells(tasks) == [[0, 2], [1], [3], [4]]
    assert cells(tasks, size=1) == [[0], [1], [2], [3], [4]]
    seen = []
    rows = run_tasks(tasks, progress=False, on_result=lambda t, r: seen.append(t))
    _same_rows(rows, run_tasks(tasks, progress=False, batch=False))
    assert sorted(seen, key=tasks.index) == tasks
    assert [r["policy"] for r in rows] == [t.policy for t in tasks]
    assert run_cell(tasks[3:]) and not batchable(tasks[3])


def test_run_cell_rows_of_a_trained_agent_equal_run_episode_rows(tmp_path):
    # a residual agent, briefly trained: one LearnedPolicy per sub-env, its reference
    # policy's RLS estimators in one RowBatch
    from agents.train import TrainArgs, train

    agent = "residual_sac_predictive_ff"
    out = tmp_path / agent
    sets = {"total_timesteps": 200, "n_envs": 2, "learning_starts": 50, "batch_size": 32,
            "buffer_size": 1000, "gradient_steps": 1, "n_eval_episodes": 1, "eval_freq": 1000}
    train(TrainArgs(agent, 0, out, None, sets))
    tasks = [
        EpisodeTask(f"{agent}-seed0", "random_tissue", "reduced", s, agent_dir=str(out),
                    scenario_overrides=SHORT_UNSAFE, settle_s=0.5)
        for s in range(3)
    ]
    assert all(batchable(t) for t in tasks)
    _same_rows(_run_batched(tasks), [run_episode(t) for t in tasks])


def test_bench_cli_no_batch_writes_the_same_tables(tmp_path):
    from leaderboard.run import main

    cfg = tmp_path / "tiny.yaml"
    cfg.write_text(
        "scenarios: [static_cubes]\nbackends: {reduced: {seeds: 2}}\n"
        "policies: [fixed, adaptive_rls]\nscenario_overrides: {task.duration_s: 1.0}\n"
        "settle_s: 0.2\n"
    )
    outs = []
    for extra in ([], ["--no-batch"]):
        out = tmp_path / ("plain" if extra else "batched")
        args = ["--config", str(cfg), "--out", str(out), "--markdown", "", "--figures", ""]
        assert main([*args, "--no-progress", "--jobs", "1", *extra]) == 0
        outs.append(out)
    batched, plain = ((o / "summary.csv").read_bytes() for o in outs)
    assert batched == plain
    # the command that reproduces the results does not name how they were computed
    assert "--no-batch" not in (outs[1] / "summary.json").read_text()


@pytest.mark.parametrize("algo", ["sac", "td3", "ppo", "tqc"])
@pytest.mark.parametrize("frames", [1, 4])
def test_predict_rows_gives_a_row_the_same_action_alone_and_in_any_batch(algo, frames):
    # torch's action for a row depends on the call's batch size, never on the other rows at
    # one size: agents.policy.predict_rows always calls in blocks of PREDICT_ROWS
    import gymnasium as gym
    import torch

    from agents.policy import PREDICT_ROWS, predict_rows
    from agents.train import _algo_class

    torch.manual_seed(0)
    dim = 23 * frames
    space = gym.spaces.Box(-10.0, 10.0, (dim,), np.float32)
    action = gym.spaces.Box(-1.0, 1.0, (3,), np.float32)

    class _Spaces(gym.Env):
        observation_space, action_space = space, action

    model = _algo_class(algo)("MlpPolicy", _Spaces(), policy_kwargs={"net_arch": [64, 64]},
                              device="cpu", seed=0)
    rng = np.random.default_rng(1)
    x = rng.normal(0.0, 2.0, (2 * PREDICT_ROWS + 3, dim)).astype(np.float32)
    together = predict_rows(model, x)
    alone = np.concatenate([predict_rows(model, x[i : i + 1]) for i in range(len(x))])
    assert together.shape == (len(x), 3)
    np.testing.assert_array_equal(together, alone)
    shuffled = rng.permutation(len(x))
    np.testing.assert_array_equal(predict_rows(model, x[shuffled]), together[shuffled])
    # what the block size buys: a plain 1-row call is not always the same as a batch's row
    single = np.concatenate([model.predict(x[i : i + 1], deterministic=True)[0] for i in
                             range(len(x))])
    batch = model.predict(x, deterministic=True)[0]
    assert np.max(np.abs(single - batch)) < 1e-5
