"""Where a reduced-backend leaderboard episode spends its time, one JSON line per figure.

Run as ``python -m leaderboard.timing [--policy P ...] [--scenario S ...] [--agent DIR ...]
[--seeds N] [--duration S] [--cells]``. It answers where batching a (policy, scenario)
cell's seeds can speed the leaderboard's reduced part up:

* ``episode_split``: per policy, one warm episode per scenario (seed 0, after a warm-up one)
  as :func:`leaderboard.episodes.run_episode` plays it, its wall time split into the env's
  ``step``, the policy's ``act`` and the rest (env and policy construction, the metrics);
* ``episode_split_total``: the same summed over every policy, and ``bound_if_env_step_free``
  ``= 1 / (1 - step share)`` (Amdahl's law): the most any speed-up of the env step alone can
  give the reduced part;
* ``vector_env_step``: seconds per sub-env step of the reduced vector env at N = 1 and at
  N = ``--seeds`` (a cell's seeds; its compiled rows, what a cell steps, ``step_path``
  ``"compiled"``, and the batched loop, ``"reference"``), stepped with a constant action as :func:`softcontact_env.tools.perf.bench_reduced` does;
* ``rls_update``: seconds per seed and 1 kHz tick of :class:`RLSAdaptiveForgetting`'s update
  at batch shape ``()`` and ``(seeds,)``: what stepping the estimators batched would save;
* ``rls_step``: the same per seed and tick for a whole 20-tick step as the leaderboard runs
  it: ``update_ticks`` of one estimator (N = 1; compiled, and ``path="numpy"`` with
  ``baselines.estimators.COMPILED_TICKS`` off) and :meth:`RowBatch.step` of ``--seeds`` of
  them (N = seeds);
* ``tanh_libm_mismatch``: the share of 50 000 arguments in [0, 3) on which numpy's float64
  ``tanh`` (SIMD on this CPU) and libm's (``math.tanh``, what numba compiles to) differ: the
  RLS forgetting law ``mu = tanh(|e| / e0)`` compiled with numba would not be bit-identical
  to the numpy estimator wherever this is nonzero, so the compiled RLS step
  (:func:`baselines.estimators.rls_ticks`) leaves the ``tanh`` to numpy between its kernels;
* with ``--cells``, ``cell_wall``: per policy, the wall time of its cells (``--seeds`` seeds
  of each scenario) run one episode at a time (:func:`leaderboard.episodes.run_episode`, the
  leaderboard's path before batching) and batched (:func:`leaderboard.cells.run_cell`: the rows
  in one backend, the estimators and agents batched), one after the other after a warm-up cell, and their ratio
  ``speedup``; ``cell_wall_total`` sums them over the policies.

Figures of one run compare (the machine may be shared and noisy); each is measured on one
thread (BLAS and torch limited with :func:`softcontact_env.tools.parallel.threads_limited`).
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

__all__ = ["episode_split", "cell_wall", "main"]

#: the reference policies of configs/benchmark/default.yaml
DEFAULT_POLICIES = (
    "fixed",
    "adaptive_rls",
    "adaptive_rls_exp",
    "adaptive_kf",
    "adaptive_lockin",
    "adaptive_rls_ff",
    "predictive_ff",
    "oracle",
    "clairvoyant",
)
#: the scenarios of configs/benchmark/default.yaml
DEFAULT_SCENARIOS = ("static_cubes", "pulsating_membrane", "cardiac", "random_tissue")


def episode_split(
    policy: str,
    scenario: str,
    agent_dir: str | None = None,
    seed: int = 0,
    scenario_overrides: tuple = (),
) -> dict[str, float]:
    """One reduced episode of ``policy`` on ``scenario`` as the leaderboard plays it (its env
    and policy built the way :func:`leaderboard.episodes.run_episode` builds them); returns
    ``wall_s`` (construction included, as in ``episodes.csv``), ``step_s`` (inside the env's
    ``step``), ``act_s`` (inside the policy's ``act``) and ``steps``. ``ValueError`` if the
    episode fails."""
    from leaderboard import episodes
    from leaderboard.suite import EpisodeTask
    from softcontact_env.rollout import Rollout

    task = EpisodeTask(
        policy,
        scenario,
        "reduced",
        seed,
        agent_dir=agent_dir,
        scenario_overrides=scenario_overrides,
    )
    spent = {"step_s": 0.0, "act_s": 0.0}

    def timed(fn, key):
        def call(*args):
            t = time.perf_counter()
            out = fn(*args)
            spent[key] += time.perf_counter() - t
            return out

        return call

    t0 = time.perf_counter()
    env = episodes._make_env(task)
    try:
        policy_obj, _ = episodes._make_policy(task, env)
        # instance attributes shadow the methods for this episode only
        env.step = timed(env.step, "step_s")
        policy_obj.act = timed(policy_obj.act, "act_s")
        loop = Rollout(env, policy_obj, settle_s=task.settle_s)
        loop.run(seed)
    finally:
        env.close()
    return {"wall_s": time.perf_counter() - t0, "steps": float(loop.steps), **spent}


def cell_wall(
    policy: str,
    scenario: str,
    seeds: int,
    agent_dir: str | None = None,
    scenario_overrides: tuple = (),
) -> dict[str, float]:
    """Wall time of one reduced cell (``seeds`` episodes of ``policy`` on ``scenario``, seeds
    ``0..seeds-1``): ``episodes_s`` one :func:`leaderboard.episodes.run_episode` after the
    other, ``batched_s`` in one :func:`leaderboard.cells.run_cell`; ``equal`` whether the
    rows agree (but for ``wall_s``)."""
    from leaderboard.cells import run_cell
    from leaderboard.episodes import run_episode
    from leaderboard.suite import EpisodeTask

    tasks = [
        EpisodeTask(
            policy,
            scenario,
            "reduced",
            s,
            agent_dir=agent_dir,
            scenario_overrides=scenario_overrides,
        )
        for s in range(seeds)
    ]
    t0 = time.perf_counter()
    one = [run_episode(t) for t in tasks]
    t1 = time.perf_counter()
    batched = run_cell(tasks)
    t2 = time.perf_counter()

    def strip(rows):
        return [repr({k: v for k, v in r.items() if k != "wall_s"}) for r in rows]

    return {"episodes_s": t1 - t0, "batched_s": t2 - t1, "equal": strip(one) == strip(batched)}


def tanh_libm_mismatch(samples: int = 50_000) -> float:
    """Share of ``samples`` arguments in [0, 3) where ``np.tanh`` and ``math.tanh`` differ."""
    import math

    x = np.random.default_rng(0).uniform(0.0, 3.0, samples)
    return float(np.mean(np.tanh(x) != np.array([math.tanh(v) for v in x])))


def _vector_step_s(n: int, seconds: float, rows: bool = True) -> float:
    from softcontact_env.envs import SoftContactVectorEnv
    from softcontact_env.tools.perf import best_time

    path = "auto" if rows else "reference"
    env = SoftContactVectorEnv(
        num_envs=n, scenario="static_cubes", backend="reduced", step_path=path
    )
    env.reset(seed=0)
    action = np.tile(env.mapper.from_params(530.0), (n, 1))
    return best_time(lambda: env.step(action), seconds, 3) / n


def _rls_tick_s(n: int | None, ticks: int = 5000) -> float:
    from baselines.estimators import RLSAdaptiveForgetting

    shape = () if n is None else (n,)
    rng = np.random.default_rng(0)
    # a probe displacement of 0.1 mm rms into 500 N/m tissue, with 10 mN of force noise
    d = rng.normal(0.0, 1e-4, (ticks, *shape))
    f = 500.0 * d + rng.normal(0.0, 1e-2, d.shape)
    est = RLSAdaptiveForgetting(1e-3, batch_shape=shape)
    est.update(d[0], f[0])  # warm-up
    t0 = time.perf_counter()
    for k in range(ticks):
        est.update(d[k], f[k])
    return (time.perf_counter() - t0) / ticks / (1 if n is None else n)


def _rls_step_s(n: int | None, compiled: bool, steps: int = 250, ticks: int = 20) -> float:
    import baselines.estimators as estimators

    rows = 1 if n is None else n
    rng = np.random.default_rng(0)
    d = rng.normal(0.0, 1e-4, (steps, rows, ticks))
    f = 500.0 * d + rng.normal(0.0, 1e-2, d.shape)
    before = estimators.COMPILED_TICKS
    estimators.COMPILED_TICKS = compiled
    try:
        if n is None:
            est = estimators.RLSAdaptiveForgetting(1e-3)
            step = lambda k: est.update_ticks(d[k, 0], f[k, 0])  # noqa: E731
        else:
            batch = estimators.RowBatch([estimators.RLSAdaptiveForgetting(1e-3) for _ in range(n)])
            step = lambda k: batch.step(d[k], f[k], compiled=compiled)  # noqa: E731
        step(0)  # warm-up
        t0 = time.perf_counter()
        for k in range(steps):
            step(k)
        return (time.perf_counter() - t0) / (steps * ticks * rows)
    finally:
        estimators.COMPILED_TICKS = before


def _emit_cells(entries, scenarios, seeds: int, overrides: tuple) -> None:
    from softcontact_env.tools.perf import emit

    total = {"episodes_s": 0.0, "batched_s": 0.0}
    for name, agent_dir in entries:
        # warm-up: imports, compiled kernels, the agent's first load
        cell_wall(name, scenarios[0], min(seeds, 2), agent_dir, overrides)
        sub = {"episodes_s": 0.0, "batched_s": 0.0}
        equal = True
        for scenario in scenarios:
            one = cell_wall(name, scenario, seeds, agent_dir, overrides)
            equal &= one["equal"]
            for k in sub:
                sub[k] += one[k]
        for k in total:
            total[k] += sub[k]
        emit(
            "cell_wall",
            sub["batched_s"],
            "s",
            seeds,
            policy=name,
            episodes_s=round(sub["episodes_s"], 3),
            speedup=round(sub["episodes_s"] / sub["batched_s"], 3),
            rows_equal=equal,
        )
    emit(
        "cell_wall_total",
        total["batched_s"],
        "s",
        seeds,
        episodes_s=round(total["episodes_s"], 3),
        speedup=round(total["episodes_s"] / total["batched_s"], 3),
    )


def main(argv: list[str] | None = None) -> int:
    from softcontact_env.tools.parallel import threads_limited
    from softcontact_env.tools.perf import emit

    parser = argparse.ArgumentParser(
        prog="python -m leaderboard.timing", description=__doc__.splitlines()[0]
    )
    parser.add_argument("--policy", action="append", help="default: the default config's")
    parser.add_argument("--scenario", action="append", help="default: the default config's")
    parser.add_argument(
        "--agent", action="append", default=[], help="a softcontact-train run folder"
    )
    parser.add_argument("--seeds", type=int, default=10, help="a cell's seeds (default 10)")
    parser.add_argument(
        "--duration", type=float, default=None, help="task.duration_s of the episodes (s)"
    )
    parser.add_argument(
        "--cells",
        action="store_true",
        help="also time each policy's cells one episode at a time and batched",
    )
    args = parser.parse_args(argv)
    if args.seeds < 1:
        print(f"timing: --seeds={args.seeds}: must be >= 1", file=sys.stderr)
        return 2
    if args.duration is not None and not args.duration > 0:
        print(f"timing: --duration={args.duration}: must be > 0", file=sys.stderr)
        return 2
    overrides = () if args.duration is None else (("task.duration_s", args.duration),)
    entries = [(p, None) for p in (args.policy or DEFAULT_POLICIES)]
    entries += [(a.rstrip("/").split("/")[-1], a) for a in args.agent]
    scenarios = args.scenario or DEFAULT_SCENARIOS
    total = {"wall_s": 0.0, "step_s": 0.0, "act_s": 0.0}
    try:
        with threads_limited():
            for name, agent_dir in entries:
                sub = dict.fromkeys(total, 0.0)
                for scenario in scenarios:
                    episode_split(name, scenario, agent_dir, 0, overrides)  # warm-up
                    one = episode_split(name, scenario, agent_dir, 0, overrides)
                    for k in sub:
                        sub[k] += one[k]
                for k in total:
                    total[k] += sub[k]
                emit(
                    "episode_split",
                    sub["wall_s"],
                    "s",
                    None,
                    policy=name,
                    step_share=round(sub["step_s"] / sub["wall_s"], 4),
                    act_share=round(sub["act_s"] / sub["wall_s"], 4),
                )
            share = total["step_s"] / total["wall_s"]
            emit(
                "episode_split_total",
                total["wall_s"],
                "s",
                None,
                step_share=round(share, 4),
                act_share=round(total["act_s"] / total["wall_s"], 4),
                # Amdahl: with the env step free, the rest of the time remains
                bound_if_env_step_free=round(1.0 / (1.0 - share), 3),
            )
            emit("vector_env_step", _vector_step_s(1, 0.5) * 1e3, "ms/sub-env step", 1)
            if args.seeds > 1:
                for rows in (True, False):
                    emit(
                        "vector_env_step",
                        _vector_step_s(args.seeds, 0.5, rows) * 1e3,
                        "ms/sub-env step",
                        args.seeds,
                        path="compiled_rows" if rows else "batched_loop",
                    )
            emit("rls_update", _rls_tick_s(None) * 1e6, "us/seed-tick", 1)
            emit("rls_update", _rls_tick_s(args.seeds) * 1e6, "us/seed-tick", args.seeds)
            for compiled in (True, False):
                path = "compiled" if compiled else "numpy"
                emit("rls_step", _rls_step_s(None, compiled) * 1e6, "us/seed-tick", 1, path=path)
                emit(
                    "rls_step",
                    _rls_step_s(args.seeds, compiled) * 1e6,
                    "us/seed-tick",
                    args.seeds,
                    path=path,
                )
            emit("tanh_libm_mismatch", tanh_libm_mismatch(), "share", None)
            if args.cells:
                _emit_cells(entries, scenarios, args.seeds, overrides)
    except (ValueError, KeyError) as exc:
        print(f"timing: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
