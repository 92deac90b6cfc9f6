"""The leaderboard's batched evaluation (a reduced cell's seeds in one vector env,
:func:`leaderboard.cells.run_cell`) gives the rows of one episode at a time, and the batched
RLS and lock-in rows (:class:`baselines.estimators.RowBatch`) equal single estimators bit for
bit."""

from __future__ import annotations

import math

import numpy as np
import pytest

from baselines.estimators import (
    BatchLeastSquares,
    KalmanRandomWalk,
    LockInEstimator,
    RLSAdaptiveForgetting,
    RLSExponentialForgetting,
    RowBatch,
)
from baselines.estimators.lockin import _rowdot
from leaderboard.cells import (
    _run_batched,
    _share_estimators,
    batchable,
    cells,
    run_cell,
    run_tasks,
)
from leaderboard.episodes import _make_env, _make_policy, run_episode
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
    "clairvoyant",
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


def _rows_equal_singles(batch, singles, d, f) -> None:
    """Each row of a stepped RowBatch equals its single estimator run on the same (ticks, rows)
    samples ``d``, ``f``: the step's worst residual, stiffness, damping, error and stiffness
    variance, and a lock-in's window (what ``mapped_ff`` records of its estimator)."""
    for i, single in enumerate(singles):
        worst = single.update_ticks(d[:, i], f[:, i])
        assert batch.rows[i].update_ticks(d[:, i], f[:, i]) == worst
        assert batch.rows[i].stiffness == single.stiffness
        assert batch.rows[i].damping == single.damping
        assert batch.rows[i].error == single.error
        var = batch.rows[i].stiffness_variance
        if isinstance(single, LockInEstimator):  # element-wise: bit for bit
            assert var == single.stiffness_variance
            assert batch.rows[i].window_s == single.window_s
        else:  # the batched w^T P w sums in another order: to rounding
            np.testing.assert_allclose(var, single.stiffness_variance, rtol=1e-12)
            with pytest.raises(AttributeError):
                _ = batch.rows[i].window_s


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
        _rows_equal_singles(batch, singles, d[sl], f[sl])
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
        for key in (
            "_theta",
            "P",
            "error",
            "forgetting",
            "_e2",
            "_d_prev",
            "_f_prev",
            "n_skipped",
            "_stale",
        ):
            a, b = np.asarray(getattr(fast, key)), np.asarray(getattr(slow, key))
            assert a.shape == b.shape and np.array_equal(a, b), (k, key)
        assert fast.n_updates == slow.n_updates and fast.batch_shape == ()
        assert fast.stiffness == slow.stiffness and fast.damping == slow.damping
    assert fast.n_skipped == 0


def test_row_batch_refuses_what_it_cannot_batch():
    with pytest.raises(ValueError, match="cannot join"):
        RowBatch([RLSAdaptiveForgetting(1e-3), RLSExponentialForgetting(1e-3)])
    with pytest.raises(ValueError, match="cannot join"):
        RowBatch([BatchLeastSquares(1e-3)])
    with pytest.raises(ValueError, match="cannot join"):
        RowBatch([LockInEstimator(1e-3, batch_shape=(2,))])
    with pytest.raises(ValueError, match="cannot join"):
        RowBatch([KalmanRandomWalk(1e-3), LockInEstimator(1e-3)])
    with pytest.raises(ValueError, match="settings differ"):
        RowBatch([KalmanRandomWalk(1e-3), KalmanRandomWalk(1e-3, q=1e-3)])
    with pytest.raises(ValueError, match="settings differ"):
        RowBatch([RLSAdaptiveForgetting(1e-3), RLSAdaptiveForgetting(1e-3, e0=0.01)])
    batch = RowBatch([RLSAdaptiveForgetting(1e-3) for _ in range(2)])
    with pytest.raises(RuntimeError, match="before its RowBatch.step"):
        batch.rows[0].update_ticks(np.zeros(3), np.zeros(3))
    batch.step(np.zeros((2, 3)), np.zeros((2, 3)))
    with pytest.raises(RuntimeError, match="other samples"):
        batch.rows[0].update_ticks(np.ones(3), np.zeros(3))


def _lockin_data(rng, ticks: int, n: int) -> tuple[np.ndarray, np.ndarray]:
    # a 20 Hz, 0.05 mm probe (random phase per row) into a spring-damper whose stiffness
    # steps at a random time per row (with a force step: the band-pass ringing that gates
    # the lock-in), a slow drift, 3 mN of force noise; shape (ticks, n)
    t = np.arange(ticks)[:, None] * 1e-3
    phase = rng.uniform(0.0, 2.0 * np.pi, n)
    d = 5e-5 * np.sin(2.0 * np.pi * 20.0 * t + phase)
    v = 5e-5 * 2.0 * np.pi * 20.0 * np.cos(2.0 * np.pi * 20.0 * t + phase)
    edge = rng.uniform(0.2, 0.8, n) * t[-1]
    k = np.where(t >= edge, 2000.0, 800.0)
    f = k * d + 2e-3 * k * v + 0.05 * (t >= edge) + 0.02 * np.sin(2.0 * np.pi * 1.3 * t)
    return d, f + rng.normal(0.0, 3e-3, d.shape)


def test_rowdot_rows_equal_single_rows_over_random_windows():
    # the lock-in's sums over windows of its doubled ring (at every length it fits, at
    # random positions): a row of a batch of 1..16 rows gives the bits of the row alone
    # (shape ()), where BLAS's matmul does not
    rng = np.random.default_rng(7)
    est = LockInEstimator(1e-3)
    p, n = est.period, est.window
    blas_differs = 0
    for m in range(p, n + 1, p):
        for degree in (1, est.detrend):
            proj, x = est._projector(m, degree)
            for b in range(1, 17):
                ring = rng.normal(0.0, 1e-4, (b, 2 * n))
                end = int(rng.integers(m, 2 * n + 1))
                seg = ring[..., end - m : end]
                coef = _rowdot(seg, proj)
                fit = _rowdot(coef, x)
                blas = seg @ proj.T
                for i in range(b):
                    assert np.array_equal(coef[i], _rowdot(seg[i], proj))
                    assert np.array_equal(fit[i], _rowdot(coef[i], x))
                    blas_differs += not np.array_equal(blas[i], seg[i] @ proj.T)
            assert _rowdot(seg[0], proj).shape == (proj.shape[0],)
    assert blas_differs > 0  # what the row-invariant sums are for


@pytest.mark.parametrize("n", [1, 2, 5, 16])
def test_batched_lockin_rows_equal_single_lockins(n):
    # a LockInEstimator of batch shape (n,) on n streams through stiffness edges (gated
    # windows of different lengths per row, the ring wrapping at every position)
    rng = np.random.default_rng(n)
    ticks, t = 1400, 20
    d, f = _lockin_data(rng, ticks, n)
    batched = LockInEstimator(1e-3, batch_shape=(n,))
    singles = [LockInEstimator(1e-3) for _ in range(n)]
    lengths = set()
    for k in range(ticks // t):
        for j in range(k * t, (k + 1) * t):
            batched.update(d[j], f[j])
            for i, s in enumerate(singles):
                s.update(d[j, i], f[j, i])
                assert batched.error[i] == s.error
        lengths.update(((batched._clean // batched.period) * batched.period).tolist())
        for i, s in enumerate(singles):
            assert batched.complex_stiffness[i] == s.complex_stiffness
            assert batched.stiffness_variance[i] == s.stiffness_variance
            assert batched.amplitude_m[i] == s.amplitude_m
            assert batched.gated[i] == s.gated
    assert len(lengths) > 2  # restarted windows: the fits ran at several lengths at once
    assert np.all(batched.stiffness > 1500.0)  # each row found its stiffer tissue


def test_lockin_row_batch_equals_single_estimators():
    n, steps, t = 6, 100, 20
    rng = np.random.default_rng(11)
    d, f = _lockin_data(rng, steps * t, n)
    d[700:703, :] = np.nan  # a bad stretch on every row: the batch skips it together
    f[1234, 4] = np.inf  # one bad sample on row 4 alone: the batch splits at its step
    singles = [LockInEstimator(1e-3) for _ in range(n)]
    batch = RowBatch([LockInEstimator(1e-3) for _ in range(n)])
    for s, row in zip(singles, batch.rows, strict=True):  # every row resets at the start
        s.reset()
        row.reset()
    for k in range(steps):
        if k == 80:  # row 2 starts a new episode alone
            singles[2].reset()
            batch.rows[2].reset()
            assert batch.rows[2].stiffness == singles[2].stiffness
        sl = slice(k * t, (k + 1) * t)
        batch.step(d[sl].T, f[sl].T)
        assert (batch.split is None) == (k < 1234 // t)
        _rows_equal_singles(batch, singles, d[sl], f[sl])
    assert [s.n_skipped for s in singles] == [3, 3, 0, 3, 4, 3]  # row 2 was reset
    assert batch.split[4].n_skipped == 4


def test_lockin_row_batch_splits_when_some_rows_only_reset():
    n, t = 3, 20
    d, f = _lockin_data(np.random.default_rng(5), 60 * t, n)
    singles = [LockInEstimator(1e-3) for _ in range(n)]
    batch = RowBatch([LockInEstimator(1e-3) for _ in range(n)])
    batch.rows[1].reset()  # before any sample: nothing to split
    for k in range(60):
        if k == 30:  # every row starts over together: still one batch
            for s, row in zip(singles, batch.rows, strict=True):
                s.reset()
                row.reset()
        if k == 45:  # row 0 alone
            singles[0].reset()
            batch.rows[0].reset()
        sl = slice(k * t, (k + 1) * t)
        batch.step(d[sl].T, f[sl].T)
        assert (batch.split is None) == (k < 45)
        for i in range(n):
            assert batch.rows[i].update_ticks(d[sl, i], f[sl, i]) == singles[i].update_ticks(
                d[sl, i], f[sl, i]
            )
            assert batch.rows[i].stiffness == singles[i].stiffness


def test_batched_lockin_refuses_a_sample_bad_on_some_rows_only():
    est = LockInEstimator(1e-3, batch_shape=(3,))
    with pytest.raises(ValueError, match="non-finite on 1 of 3"):
        est.update(np.array([0.0, np.nan, 0.0]), np.zeros(3))
    est.update(np.full(3, np.nan), np.zeros(3))  # bad on every row: skipped together
    assert est.n_skipped == 1 and est.n_updates == 0


def _closed_loop_probe_channel(policy: str, seeds: range, duration_s: float):
    # the probe channel a policy's estimator sees on closed-loop reduced episodes (one per
    # seed), shape (ticks, seeds), cut to the shortest episode
    from softcontact_env.rollout import Rollout

    records = []
    for seed in seeds:
        task = EpisodeTask(
            policy,
            "random_tissue",
            "reduced",
            seed,
            scenario_overrides=(("task.duration_s", duration_s),),
        )
        env = _make_env(task)
        pol, _ = _make_policy(task, env)
        seen = []
        update_ticks = pol.estimator.update_ticks

        def record(d, f, seen=seen, update_ticks=update_ticks):
            seen.append((np.array(d, dtype=float), np.array(f, dtype=float)))
            return update_ticks(d, f)

        pol.estimator.update_ticks = record
        Rollout(env, pol, settle_s=task.settle_s).run(seed)
        env.close()
        records.append([np.concatenate(c) for c in zip(*seen, strict=True)])
    ticks = min(len(d) for d, _ in records)
    return (np.stack([r[j][:ticks] for r in records], axis=1) for j in (0, 1))


def test_kalman_row_batch_equals_filterpy_on_a_closed_loop_episode():
    # the stacked filter (baselines.estimators.kalman._KalmanRows) against filterpy's, tick by tick
    # on what adaptive_kf's estimator saw in closed loop: the state, P and the residual
    n, t = 3, 20
    d, f = _closed_loop_probe_channel("adaptive_kf", range(n), 2.0)
    d[1000, 1] = np.nan  # one bad sample on row 1: it holds, then refills its regressor
    singles = [KalmanRandomWalk(1e-3) for _ in range(n)]
    batch = RowBatch([KalmanRandomWalk(1e-3) for _ in range(n)])
    rows = batch.batched
    for k in range(d.shape[0] // t):
        if k == 60:  # row 2 starts a new episode alone
            singles[2].reset()
            batch.rows[2].reset()
        sl = slice(k * t, (k + 1) * t)
        batch.step(d[sl].T, f[sl].T)
        _rows_equal_singles(batch, singles, d[sl], f[sl])
        for i in range(n):
            assert np.array_equal(rows.x[i], singles[i].kf.x)
            assert np.array_equal(rows.P[i], singles[i].kf.P)
    assert [s.n_skipped for s in singles] == rows.n_skipped.tolist() == [0, 1, 0]
    assert [s.n_updates for s in singles] == rows.n_updates.tolist()
    assert singles[0].n_updates > 1500


def test_kalman_rows_equal_filterpy_at_every_batch_size():
    # 1 to 16 stacked filters on probe data through a stiffness edge: each row's state and
    # P are its filterpy filter's, whatever the size of the stack
    rng = np.random.default_rng(2)
    d, f = _lockin_data(rng, 300, 16)
    for n in (1, 2, 3, 5, 8, 13, 16):
        singles = [KalmanRandomWalk(1e-3) for _ in range(n)]
        batch = RowBatch([KalmanRandomWalk(1e-3) for _ in range(n)])
        batch.step(d[:, :n].T, f[:, :n].T)
        for i, s in enumerate(singles):
            s.update_ticks(d[:, i], f[:, i])
            assert np.array_equal(batch.batched.x[i], s.kf.x)
            assert np.array_equal(batch.batched.P[i], s.kf.P)


@pytest.mark.parametrize("policy", ["adaptive_lockin", "predictive_ff_lockin"])
def test_a_cells_lockin_estimators_share_one_row_batch(policy):
    tasks = [EpisodeTask(policy, "static_cubes", "reduced", s) for s in range(3)]
    envs = [_make_env(t) for t in tasks]
    policies = [_make_policy(t, env)[0] for t, env in zip(tasks, envs, strict=True)]
    batches = _share_estimators(policies)
    assert len(batches) == 1 and isinstance(batches[0].batched, LockInEstimator)
    assert [p.estimator for p in policies] == batches[0].rows


@pytest.mark.parametrize("policy", BATCHED_POLICIES)
def test_run_cell_rows_equal_run_episode_rows(policy):
    # random tissue: a tissue each seed, with and without layers and nodules; the force
    # limit ends episodes at different steps, the others run on in the batch
    tasks = [
        EpisodeTask(
            policy, "random_tissue", "reduced", s, scenario_overrides=SHORT_UNSAFE, settle_s=0.5
        )
        for s in range(4)
    ]
    assert all(batchable(t) for t in tasks)
    batched = _run_batched(tasks)
    single = [run_episode(t) for t in tasks]
    _same_rows(batched, single)
    if policy != "clairvoyant":  # (it keeps under the limit: every episode runs to its end)
        assert len({r["steps"] for r in single}) > 1  # the episodes ended at different steps


@pytest.mark.parametrize("policy", BATCHED_POLICIES)
def test_a_cell_steps_one_batched_backend_unless_its_policy_reads_the_sim(policy):
    # every reference policy builds on a row of the cell's backend but clairvoyant, which
    # reads the simulation's state (its env's sim) and steps one env per row
    from leaderboard.cells import _BatchedRows, _cell_rows, _SingleEnvRows

    tasks = [EpisodeTask(policy, "static_cubes", "reduced", s) for s in range(2)]
    rows, built = _cell_rows(tasks)
    expected = _SingleEnvRows if policy == "clairvoyant" else _BatchedRows
    assert type(rows) is expected and len(built) == 2
    rows.close()


def test_run_cell_failed_rows_equal_run_episode_rows(monkeypatch):
    from baselines import policies

    def act(self, obs, info=None):
        # a policy that returns NaN once the force passes 4 N (seed-dependent times)
        if info and info.get("force_true", 0.0) > 4.0:
            return np.full(3, np.nan)
        return self._action(self.k_safe)

    monkeypatch.setattr(policies.FixedGains, "act", act)
    tasks = [
        EpisodeTask(
            "fixed",
            "static_cubes",
            "reduced",
            s,
            scenario_overrides=(("task.duration_s", 1.5),),
            settle_s=0.5,
        )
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
    tasks.insert(
        1, EpisodeTask("fixed", "static_cubes", "reduced", 0, scenario_overrides=ov, settle_s=0.5)
    )
    assert cells(tasks) == [[0, 2], [1], [3, 4]]
    assert cells(tasks, size=1) == [[0], [1], [2], [3], [4]]
    seen = []
    rows = run_tasks(tasks, progress=False, on_result=lambda t, r: seen.append(t))
    _same_rows(rows, run_tasks(tasks, progress=False, batch=False))
    assert sorted(seen, key=tasks.index) == tasks
    assert [r["policy"] for r in rows] == [t.policy for t in tasks]
    assert run_cell(tasks[3:]) and batchable(tasks[3])
    # a task that cannot join a batch (the PyBullet arm) is a cell of its own
    arm = EpisodeTask("fixed", "static_cubes", "pybullet", 0, scenario_overrides=ov)
    assert not batchable(arm) and cells([*tasks, arm])[-1] == [5]


@pytest.mark.slow
def test_run_cell_rows_of_a_trained_agent_equal_run_episode_rows(tmp_path):
    # a residual agent, briefly trained: one LearnedPolicy per sub-env, its reference
    # policy's RLS estimators in one RowBatch
    from agents.train import TrainArgs, train

    agent = "residual_sac_predictive_ff"
    out = tmp_path / agent
    sets = {
        "total_timesteps": 200,
        "n_envs": 2,
        "learning_starts": 50,
        "batch_size": 32,
        "buffer_size": 1000,
        "gradient_steps": 1,
        "n_eval_episodes": 1,
        "eval_freq": 1000,
    }
    train(TrainArgs(agent, 0, out, None, sets))
    tasks = [
        EpisodeTask(
            f"{agent}-seed0",
            "random_tissue",
            "reduced",
            s,
            agent_dir=str(out),
            scenario_overrides=SHORT_UNSAFE,
            settle_s=0.5,
        )
        for s in range(3)
    ]
    assert all(batchable(t) for t in tasks)
    _same_rows(_run_batched(tasks), [run_episode(t) for t in tasks])


def test_bench_cli_no_batch_writes_the_same_tables(tmp_path):
    from leaderboard.cli import main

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

    model = _algo_class(algo)(
        "MlpPolicy", _Spaces(), policy_kwargs={"net_arch": [64, 64]}, device="cpu", seed=0
    )
    rng = np.random.default_rng(1)
    x = rng.normal(0.0, 2.0, (2 * PREDICT_ROWS + 3, dim)).astype(np.float32)
    together = predict_rows(model, x)
    alone = np.concatenate([predict_rows(model, x[i : i + 1]) for i in range(len(x))])
    assert together.shape == (len(x), 3)
    np.testing.assert_array_equal(together, alone)
    shuffled = rng.permutation(len(x))
    np.testing.assert_array_equal(predict_rows(model, x[shuffled]), together[shuffled])
    # what the block size buys: a plain 1-row call is not always the same as a batch's row
    single = np.concatenate(
        [model.predict(x[i : i + 1], deterministic=True)[0] for i in range(len(x))]
    )
    batch = model.predict(x, deterministic=True)[0]
    assert np.max(np.abs(single - batch)) < 1e-5
