"""The leaderboard (``softcontact-bench``, ``make benchmark``).

Every policy x scenario x seed on both backends: the classical reference policies of
:mod:`baselines.policies` and the learned gain-scheduling agents of :mod:`agents` (trained
first by ``softcontact-train`` when their run folder is missing). One episode is one task;
tasks run in parallel processes (``--jobs``). Writes::

    results/leaderboard/episodes.csv   one row per episode (the raw results)
    results/leaderboard/summary.csv    mean, spread and 95 % interval per policy/scenario/backend
    results/leaderboard/summary.json   the same, with the ranking and the run's settings
    LEADERBOARD.md                     the tables (``--markdown``)
    docs/leaderboard/*.png             the figures (``--figures``)

Every file is written atomically (temporary file, then rename), so an interrupted run never
leaves a half-written table. While it runs, each episode is appended to the journal
``episodes.partial.csv`` (:mod:`leaderboard.store`), flushed and fsynced as it finishes, so a
killed run loses only the episodes in flight, and ``--resume`` reuses the rows of both files
run under the same settings (floats are written exactly: the resumed tables equal an
uninterrupted run's).

An episode that fails (the policy raises or returns a non-finite action, an agent's files do
not load) is recorded with its error in the ``failed`` column and counted as unsafe; the run
goes on and exits 1 at the end with one line per failure on stderr. Before any episode, a
preflight checks that the output folders are writable and that every policy and agent builds
on each backend's env (exit 2 with one line per problem).
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import importlib.util
import io
import json
import os
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from multiprocessing import get_context
from pathlib import Path

import numpy as np
from scipy import stats

from leaderboard.score import HIGH, LOW, REFERENCE, aggregate_scores, episode_scores
from leaderboard.store import EpisodeStore
from leaderboard.suite import (
    BenchmarkConfig,
    EpisodeTask,
    load_benchmark,
    load_user_policy,
    policy_label,
)
from softcontact_env.config import parse_set, to_dict
from softcontact_env.io import atomic_output, write_text_atomic

__all__ = [
    "run_episode",
    "run_tasks",
    "parallel_map",
    "aggregate",
    "ranking",
    "markdown",
    "read_train_json",
    "main",
]

#: the metrics aggregated over seeds
METRICS = (
    "rmse_n",
    "mae_n",
    "max_overshoot_n",
    "time_in_band",
    "ripple_n",
    "k_hat_error",
    "return",
    "score",
)
#: the per-episode columns of episodes.csv, in order
COLUMNS = (
    "policy",
    "kind",
    "scenario",
    "backend",
    "seed",
    *METRICS,
    "steps",
    "unsafe",
    "unsafe_cause",
    "first_contact_s",
    "wall_s",
    "failed",
    "config",
)
#: the type of each episodes.csv column that is not a float
COLUMN_TYPES = {
    "policy": str,
    "kind": str,
    "scenario": str,
    "backend": str,
    "seed": int,
    "steps": int,
    "unsafe": bool,
    "unsafe_cause": str,
    "failed": str,
    "config": str,
}


def _limit_threads() -> None:
    # one process per core: keep BLAS and torch to one thread each
    from threadpoolctl import threadpool_limits

    threadpool_limits(1)
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:  # pragma: no cover
        pass


@contextlib.contextmanager
def _threads_limited():
    """:func:`_limit_threads` inside the block, in this process; the caller's BLAS and torch
    thread counts are restored after it (a library call leaves the process as it found it)."""
    from threadpoolctl import threadpool_limits

    try:
        import torch
    except ImportError:  # pragma: no cover
        torch = None
    before = torch.get_num_threads() if torch is not None else None
    with threadpool_limits(1):
        if torch is not None:
            torch.set_num_threads(1)
        try:
            yield
        finally:
            if torch is not None:
                torch.set_num_threads(before)


def _action_mode(task: EpisodeTask) -> str:
    """The action mode the task's policy acts in: its class's ``action_mode`` (default
    ``"gains"``), or the one an agent was trained with."""
    if task.agent_dir is not None:
        from agents.policy import LearnedPolicy

        return LearnedPolicy.action_mode_of(task.agent_dir)
    if ":" in task.policy:
        return getattr(load_user_policy(task.policy), "action_mode", "gains")
    from baselines.policies import POLICIES

    return POLICIES[task.policy].action_mode


def _make_policy(task: EpisodeTask, env):
    if task.agent_dir is not None:
        from agents.policy import LearnedPolicy

        return LearnedPolicy(env, task.agent_dir), "learned"
    if ":" in task.policy:
        policy = load_user_policy(task.policy)(env)
        for method in ("reset", "act"):
            if not callable(getattr(policy, method, None)):
                raise ValueError(f"{task.policy}(env) returned {policy!r}: no {method}() method")
        return policy, "privileged" if getattr(policy, "privileged", False) else "user"
    from baselines.policies import make_policy

    policy = make_policy(task.policy, env)
    return policy, "privileged" if policy.privileged else "reference"


def _kind(task: EpisodeTask) -> str:
    """The kind of an entry without building it (for the row of an episode that failed)."""
    if task.agent_dir is not None:
        return "learned"
    if ":" in task.policy:
        try:
            return (
                "privileged"
                if getattr(load_user_policy(task.policy), "privileged", False)
                else "user"
            )
        except ValueError:
            return "user"
    from baselines.policies import POLICIES

    return "privileged" if getattr(POLICIES[task.policy], "privileged", False) else "reference"


def _one_line(exc: BaseException) -> str:
    return f"{type(exc).__name__}: {' '.join(str(exc).split())}"[:500]


def _make_env(task: EpisodeTask):
    from softcontact_env.envs import SoftContactEnv

    return SoftContactEnv(
        task.scenario,
        backend=task.backend,
        action_mode=_action_mode(task),
        overrides=dict(task.scenario_overrides),
    )


def run_episode(task: EpisodeTask, with_trace: bool = False):
    """One episode; returns its row of ``episodes.csv`` (see :data:`COLUMNS`), and with
    ``with_trace`` also the per-tick true force (N).

    ``k_hat_error`` is the median of ``|K_hat / K_probe - 1|`` over the steps in contact
    after the settling time, ``K_hat`` being the stiffness the action selects and ``K_probe``
    the true probe stiffness -- how well the policy's gain schedule knows the tissue.

    An episode that fails -- the policy or agent cannot be built or loaded, ``act`` raises,
    returns a non-finite action or one the env rejects -- is a result too: its row has the
    error in ``failed``, counts as unsafe (``unsafe_cause = "failed"``) and its metrics are
    NaN. Only ``KeyboardInterrupt`` and ``SystemExit`` propagate."""
    from softcontact_env.metrics import EpisodeMetrics

    t0 = time.perf_counter()
    env, kind, failed = None, None, ""
    metrics, ratios = None, []
    try:
        env = _make_env(task)
        policy, kind = _make_policy(task, env)
        obs, info = env.reset(seed=task.seed)
        policy.reset(info)
        metrics = EpisodeMetrics(env.scenario.task.dt_s, task.settle_s)
        first = None
        while True:
            action = policy.act(obs, info)
            a = np.asarray(action, dtype=float)
            if not np.all(np.isfinite(a)):
                raise ValueError(
                    f"act() returned a non-finite action {a.tolist()} at t={info.get('time', 0.0)} s"
                )
            obs, reward, term, trunc, info = env.step(action)
            metrics.add(reward, info)
            k_true = info["stiffness_probe_true"]
            if first is None and info["in_contact"]:
                first = info["time"]
            if k_true > 0 and first is not None and info["time"] >= first + task.settle_s:
                k_hat = float(env.mapper.stiffness(np.clip(a[:1], -1.0, 1.0))[0])
                ratios.append(abs(k_hat / k_true - 1.0))
            if term or trunc:
                break
    except Exception as exc:  # any failure of the policy or its files is recorded
        failed = _one_line(exc)
    finally:
        if env is not None:
            env.close()
    nan = float("nan")
    if failed:
        row = {c: nan for c in METRICS}
        row.update(steps=len(metrics.rewards) if metrics else 0, unsafe=True)
        row.update(unsafe_cause="failed", first_contact_s=nan)
    else:
        row = {
            **metrics.summary(),
            "k_hat_error": float(np.median(ratios)) if ratios else nan,
        }
    row.update(
        policy=policy_label(task.policy),
        kind=kind or _kind(task),
        scenario=task.reported_scenario,
        backend=task.backend,
        seed=task.seed,
        wall_s=time.perf_counter() - t0,
        failed=failed,
    )
    row = {c: row.get(c, "" if COLUMN_TYPES.get(c, float) is str else nan) for c in COLUMNS}
    del row["config"]
    trace = metrics.force_trace if metrics is not None else np.zeros(0)
    return (row, trace) if with_trace else row


def _call(fn, args):
    return fn(*args)


def _call_limited(fn, args):
    _limit_threads()
    return fn(*args)


def parallel_map(
    fn,
    args_list: list[tuple],
    jobs: int = 1,
    ray_address: str | None = None,
    desc: str = "tasks",
    progress: bool = True,
    on_result=None,
) -> list:
    """``fn(*args)`` for every tuple of ``args_list``, results in order.

    Locally: in this process (``jobs`` = 1) or in ``jobs`` spawned processes (torch and
    PyBullet are not fork-safe once initialised). With ``ray_address``: as Ray tasks of one
    CPU each, on the cluster at that address (``"auto"``: the one this machine belongs to;
    ``"local"``: start one here). On a cluster, every node needs softcontact installed and
    the results and agents folders on a shared file system.

    ``on_result(i, result)`` is called in this process as soon as task ``i`` finishes (in
    the order they finish), e.g. to save each result before the next one arrives.
    """
    from tqdm import tqdm

    done = on_result if on_result is not None else (lambda i, r: None)
    out: list = [None] * len(args_list)
    bar = tqdm(total=len(args_list), disable=not progress, desc=desc)
    if ray_address is not None:
        try:
            import ray
        except ImportError:
            raise ValueError(
                "--ray: ray is not installed (pip install 'softcontact[ray]')"
            ) from None
        if not ray.is_initialized():
            address = None if ray_address == "local" else ray_address
            ray.init(address=address, include_dashboard=False, log_to_driver=False)
        remote = ray.remote(num_cpus=1)(_call_limited)
        refs = [remote.remote(fn, args) for args in args_list]
        index = {ref: i for i, ref in enumerate(refs)}
        pending = list(refs)
        while pending:
            ready, pending = ray.wait(pending, num_returns=1)
            for ref in ready:
                out[index[ref]] = ray.get(ref)
                done(index[ref], out[index[ref]])
            bar.update(len(ready))
        bar.close()
        return out
    if jobs <= 1:
        with _threads_limited():  # the caller's thread settings are restored afterwards
            for i, args in enumerate(args_list):
                out[i] = fn(*args)
                done(i, out[i])
                bar.update()
        bar.close()
        return out
    with ProcessPoolExecutor(
        jobs, mp_context=get_context("spawn"), initializer=_limit_threads
    ) as ex:
        futures = {ex.submit(_call, fn, args): i for i, args in enumerate(args_list)}
        try:
            for fut in as_completed(futures):
                i = futures[fut]
                out[i] = fut.result()
                done(i, out[i])
                bar.update()
        except BaseException:
            ex.shutdown(wait=False, cancel_futures=True)
            raise
        bar.close()
        return out


def run_tasks(
    tasks: list[EpisodeTask],
    jobs: int = 1,
    progress: bool = True,
    ray_address: str | None = None,
    on_result=None,
) -> list[dict]:
    """Run episodes (see :func:`parallel_map`); rows in the order of ``tasks``;
    ``on_result(task, row)`` as each one finishes."""
    done = None if on_result is None else (lambda i, row: on_result(tasks[i], row))
    return parallel_map(
        run_episode, [(t,) for t in tasks], jobs, ray_address, "episodes", progress, done
    )


def _train_missing(
    cfg: BenchmarkConfig,
    agents_dir: Path,
    jobs: int,
    retrain: bool,
    ray_address: str | None = None,
) -> None:
    from agents.train import TrainArgs, train

    todo = []
    for algo, seed in cfg.agent_runs:
        args = TrainArgs(
            algo,
            seed,
            agents_dir / f"{algo}-seed{seed}",
            cfg.agents.hyperparams,
            dict(cfg.agents.overrides),
            cfg.agents.budget,
        )
        if retrain or agent_is_stale(args):
            todo.append(args)
    if not todo:
        return
    print(f"training {len(todo)} agent(s) into {agents_dir}/ ...", flush=True)
    args = [(a, _train_command(a)) for a in todo]
    parallel_map(train, args, min(jobs, len(todo)), ray_address, "training", progress=False)


#: the entries of train.json and their types
TRAIN_JSON = {
    "hyperparams_digest": str,
    "seconds": (int, float),
    "timesteps": int,
    "final_eval_return": (int, float),
}


def read_train_json(run_dir: str | os.PathLike, keys=tuple(TRAIN_JSON)) -> dict:
    """``run_dir/train.json`` (what a finished ``softcontact-train`` run wrote last), with
    ``keys`` checked; ``ValueError`` naming the file and what is wrong."""
    path = Path(run_dir) / "train.json"
    try:
        info = json.loads(path.read_bytes().decode("utf-8"))
    except FileNotFoundError:
        raise ValueError(f"{path}: no such file (the agent was not trained)") from None
    except (UnicodeDecodeError, ValueError) as exc:
        raise ValueError(
            f"{path}: not valid JSON ({type(exc).__name__}); delete the run folder or pass "
            "--retrain"
        ) from None
    if not isinstance(info, dict):
        raise ValueError(f"{path}: must hold a JSON object")
    for key in keys:
        tp = TRAIN_JSON[key]
        if not isinstance(info.get(key), tp) or isinstance(info.get(key), bool):
            raise ValueError(f"{path}: {key}={info.get(key)!r} is missing or of the wrong type")
    return info


def agent_is_stale(args) -> bool:
    """True if the run folder lacks a file of a finished run (``train.json`` is written last:
    an interrupted or missing run) or was trained with other hyperparameters than ``args``
    resolve to now. A ``train.json`` that does not parse raises ``ValueError`` naming it."""
    from agents.policy import RUN_FILES
    from agents.train import hyperparams_digest, load_hyperparams

    run = Path(args.out)
    if not all((run / name).is_file() for name in RUN_FILES):
        return True
    hp = load_hyperparams(args.algo, args.hyperparams, args.overrides, args.budget)
    saved = read_train_json(run, ("hyperparams_digest",))["hyperparams_digest"]
    return saved != hyperparams_digest(args.algo, args.seed, hp)


def _train_command(args) -> str:
    sets = " ".join(f"--set {k}={v}" for k, v in args.overrides.items())
    if args.budget != "default":
        sets = f"--budget {args.budget} {sets}"
    return (
        f"softcontact-train --algo {args.algo} --seed {args.seed} --out {args.out} {sets}".strip()
    )


# -- aggregation --------------------------------------------------------------------------
def _entry(policy: str) -> str:
    """Agents are reported per algorithm, over their training seeds."""
    name, sep, seed = policy.rpartition("-seed")
    return name if sep and seed.isdigit() else policy


def _ci95(values: np.ndarray) -> float:
    """Half-width of the 95 % t-interval of the mean (0 for one value)."""
    n = values.size
    if n < 2:
        return 0.0
    return float(stats.t.ppf(0.975, n - 1) * values.std(ddof=1) / np.sqrt(n))


def aggregate(rows: list[dict]) -> list[dict]:
    """Mean, standard deviation and 95 % interval of each metric per (entry, scenario,
    backend), with the number of episodes and of unsafe ones. Unsafe episodes end early; their
    force metrics still count (over the time they lasted) and ``unsafe`` says how many."""
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        groups.setdefault((_entry(r["policy"]), r["scenario"], r["backend"]), []).append(r)
    out = []
    for (entry, scenario, backend), rs in groups.items():
        g = {
            "policy": entry,
            "kind": rs[0]["kind"],
            "scenario": scenario,
            "backend": backend,
            "episodes": len(rs),
            "unsafe": int(sum(_truthy(r["unsafe"]) for r in rs)),
        }
        for m in METRICS:
            v = np.array([float(r[m]) for r in rs], dtype=float)
            v = v[np.isfinite(v)]
            g[f"{m}_mean"] = float(v.mean()) if v.size else float("nan")
            g[f"{m}_std"] = float(v.std(ddof=1)) if v.size > 1 else 0.0
            g[f"{m}_ci95"] = _ci95(v)
        out.append(g)
    return out


def _truthy(v) -> bool:
    return v is True or str(v).lower() in ("true", "1")


def ranking(
    summary: list[dict],
    backend: str,
    scenarios: list[str],
    rows: list[dict] | None = None,
    stress: list[str] = (),
) -> list[dict]:
    """Entries of one backend ranked by unsafe episodes (fewer first), then by the aggregate
    normalised score (higher first; :mod:`leaderboard.score`, from the episode ``rows``), or
    by the mean force RMSE over the scenarios without rows. Unsafe episodes of the
    ``stress`` scenarios are counted apart (``stress_unsafe``). Privileged entries are listed,
    not ranked."""
    by: dict[str, dict] = {}
    for g in summary:
        if g["backend"] != backend:
            continue
        e = by.setdefault(
            g["policy"],
            {
                "policy": g["policy"],
                "kind": g["kind"],
                "unsafe": 0,
                "episodes": 0,
                "stress_unsafe": 0,
                "stress_episodes": 0,
                "rmse": {},
            },
        )
        if g["scenario"] in stress:
            e["stress_unsafe"] += g["unsafe"]
            e["stress_episodes"] += g["episodes"]
            continue
        if g["scenario"] not in scenarios:
            continue
        e["unsafe"] += g["unsafe"]
        e["episodes"] += g["episodes"]
        e["rmse"][g["scenario"]] = (g["rmse_n_mean"], g["rmse_n_ci95"])
    table = []
    for e in by.values():
        vals = [e["rmse"][s][0] for s in scenarios if s in e["rmse"]]
        e["mean_rmse_n"] = float(np.mean(vals)) if vals else float("nan")
        table.append(e)
    if rows is not None:
        scored = [dict(r, entry=_entry(r["policy"])) for r in rows if r["backend"] == backend]
        agg = aggregate_scores(scored, backend, scenarios, [e["policy"] for e in table])
        for e in table:
            e["score"] = agg[e["policy"]]

    def key(e):
        s = e.get("score", {}).get("iqm", float("nan"))
        return (e["unsafe"], -s if np.isfinite(s) else np.inf, e["mean_rmse_n"])

    ranked = sorted((e for e in table if e["kind"] != "privileged"), key=key)
    for i, e in enumerate(ranked, 1):
        e["rank"] = i
    return ranked + [e for e in table if e["kind"] == "privileged"]


# -- writing --------------------------------------------------------------------------------
def _csv_text(rows: list[dict], columns) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(columns), lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({c: _fmt_cell(r.get(c, "")) for c in columns})
    return buf.getvalue()


def _fmt_cell(v):
    return f"{v:.6g}" if isinstance(v, float) else v


def _pm(mean: float, ci: float) -> str:
    return "–" if not np.isfinite(mean) else f"{mean:.2f} ± {ci:.2f}"


def _finite_mean(values) -> float:
    """Mean of the finite values (NaN, without a warning, if there are none)."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    return float(v.mean()) if v.size else float("nan")


def _score_cell(e: dict) -> str:
    sc = e.get("score", {})
    if not np.isfinite(sc.get("iqm", float("nan"))):
        return "–"
    return f"{sc['iqm']:.0f} [{sc['iqm_low']:.0f}, {sc['iqm_high']:.0f}]"


def _p_cell(e: dict) -> str:
    sc = e.get("score", {})
    if not np.isfinite(sc.get("p_improve", float("nan"))):
        return "–"
    return f"{sc['p_improve']:.2f} [{sc['p_low']:.2f}, {sc['p_high']:.2f}]"


def markdown(
    cfg: BenchmarkConfig,
    summary: list[dict],
    agents: list[dict],
    command: str,
    figure_link: str | None = None,
    digest: str = "",
    ranks: dict[str, list[dict]] | None = None,
) -> str:
    """LEADERBOARD.md: the ranking per backend, the secondary metrics, the agents' training;
    ``figure_link`` is the RMSE figure's path relative to the Markdown file, ``digest`` the
    run's settings digest, ``ranks`` the rankings per backend (:func:`ranking`; computed
    from ``summary`` alone if not given)."""
    sc = cfg.scenarios
    stress = cfg.stress_scenarios
    if ranks is None:
        ranks = {b: ranking(summary, b, sc, stress=stress) for b in cfg.backends}
    lines = [
        "# softcontact leaderboard",
        "",
        "<!-- generated by softcontact-bench; do not edit by hand -->",
        "",
        f"Generated by `{command}` (benchmark `{cfg.name}`, settings digest `{digest}`).",
        "**Score**: per episode `100 (RMSE_fixed - RMSE) / (RMSE_fixed - RMSE_clairvoyant)` on "
        "the same scenario, backend and seed, so 0 is the paper's fixed-gain controller and 100 "
        "the privileged limit (`clairvoyant`: exact knowledge of tissue, motion and path, fed "
        "forward across the loop delay); the table gives its interquartile mean over the "
        "scenarios' episodes with a stratified-bootstrap 95 % interval and the probability of "
        f"improvement over `{REFERENCE}` (rliable, Agarwal et al. NeurIPS 2021). "
        "Force RMSE in N of the true contact force against F_d = 5 N, per 1 kHz tick, from "
        f"first contact + {cfg.settle_s:g} s; mean ± 95 % t-interval over the episodes. Ranked by "
        "unsafe episodes (over-force, contact loss, divergence), then by the score. Episode "
        "seeds: "
        + ", ".join(f"{b} {s.seeds}" for b, s in cfg.backends.items())
        + " per scenario (random_tissue: its held-out test seeds). `oracle` (true stiffness) "
        "and `clairvoyant` are privileged: shown for reference, not ranked.",
        "",
    ]
    if stress:
        lines += [
            "**Stress unsafe**: unsafe episodes on the stress setting (`configs/benchmark/"
            f"{Path(str(cfg.stress)).stem}.yaml`: random_tissue's held-out tissues with a faster "
            "heartbeat, deeper respiration and a larger pulsation than anything in training); "
            "not part of the score.",
            "",
        ]
    for backend in cfg.backends:
        rank = ranks[backend]
        lines += [f"## Backend `{backend}`", ""]
        stress_head = " stress unsafe |" if stress else ""
        head = (
            f"| rank | policy | kind | score | P(better than {REFERENCE}) | mean RMSE (N) | "
            f"unsafe |{stress_head} " + " | ".join(sc) + " |"
        )
        lines += [head, "|" + "---|" * (7 + bool(stress) + len(sc))]
        for e in rank:
            cells = [_pm(*e["rmse"].get(s, (float("nan"), 0.0))) for s in sc]
            stress_cell = f" {e['stress_unsafe']}/{e['stress_episodes']} |" if stress else ""
            lines.append(
                f"| {e.get('rank', '†')} | `{e['policy']}` | {e['kind']} | {_score_cell(e)} | "
                f"{_p_cell(e)} | {e['mean_rmse_n']:.2f} | {e['unsafe']}/{e['episodes']} |"
                f"{stress_cell} " + " | ".join(cells) + " |"
            )
        lines.append("")
        lines += [
            f"Secondary metrics on `{backend}` (mean over scenarios and episodes): time within "
            "±10 % of F_d, max overshoot (N), force ripple above 5 Hz (RMS, N: chatter of the "
            "gain schedule on top of the probe's own 20 Hz ripple), median |K_hat/K − 1| of the "
            "selected stiffness.",
            "",
            "| policy | time in band | max overshoot (N) | ripple > 5 Hz (N) | K_hat error |",
            "|---|---|---|---|---|",
        ]
        for e in rank:
            gs = [
                g
                for g in summary
                if g["backend"] == backend and g["policy"] == e["policy"] and g["scenario"] in sc
            ]
            band = _finite_mean([g["time_in_band_mean"] for g in gs])
            over = _finite_mean([g["max_overshoot_n_mean"] for g in gs])
            kerr = [g["k_hat_error_mean"] for g in gs if np.isfinite(g["k_hat_error_mean"])]
            k = f"{100 * np.mean(kerr):.0f} %" if kerr else "–"
            ripple = _finite_mean([g["ripple_n_mean"] for g in gs])
            lines.append(f"| `{e['policy']}` | {band:.2f} | {over:.2f} | {ripple:.3f} | {k} |")
        lines.append("")
    if agents:
        lines += [
            "## Learned agents",
            "",
            "Trained by `softcontact-train` on the batched reduced backend over `random_tissue`'s "
            "train seeds (hyperparameters and budgets: `configs/training/agents.yaml`); "
            "evaluated deterministically. Final evaluation return: the mean return of the "
            "agent's episodes on the fixed validation seeds after training (reduced backend; "
            "the seeds are in the run folder's `train.json`, plain SB3 `evaluate_policy` on them "
            "gives the same number; the periodic evaluations with the leaderboard's RMSE are in "
            "`evaluations.npz` and the learning-curve figure).",
            "",
            "| agent | timesteps | training wall time (s, this machine) | final evaluation return |",
            "|---|---|---|---|",
        ]
        for a in agents:
            lines.append(
                f"| `{a['name']}` | {a['timesteps']} | {a['seconds']:.0f} | "
                f"{a['final_eval_return']:.1f} |"
            )
        lines.append("")
    lines += [
        "## What this is not",
        "",
        "A simulation benchmark: the tissue is an analytic contact law over a stiffness field "
        "(its depth law calibrated against axisymmetric finite elements, docs/tissue.md), not "
        "FEM at run time, and the arm is PyBullet's iiwa model with rough inertias (README, "
        "*Physics and its sources*). The score's 100 is a privileged controller, not a bound "
        "any causal policy can reach: it knows the tissue ahead of the tool. The agents' budgets are small (minutes on two CPU cores); their "
        "ranks say what such a budget buys against the classical reference, not what RL can "
        "reach. A few seeds per cell: read the intervals before the ranks.",
        "",
    ]
    if figure_link:
        traces = str(Path(figure_link).with_name("traces.png"))
        score = str(Path(figure_link).with_name("score.png"))
        curves = str(Path(figure_link).with_name("learning_curves.png"))
        lines += [
            f"![normalised score per policy with 95 % intervals]({score})",
            "",
            f"![learning curves: validation force RMSE against environment steps]({curves})",
            "",
            f"![force RMSE per scenario and policy]({figure_link})",
            "",
            f"![force traces of the best agent, the paper's method and fixed gains]({traces})",
            "",
        ]
    return "\n".join(lines)


def score_figure(cfg: BenchmarkConfig, ranks: dict[str, list[dict]], path: Path) -> None:
    """The aggregate normalised score of every entry with its 95 % interval, one panel per
    backend (0: fixed gains, 100: clairvoyant)."""
    import matplotlib.pyplot as plt

    backends = list(cfg.backends)
    fig, axes = plt.subplots(
        1,
        len(backends),
        figsize=(5.5 * len(backends), 0.35 * len(ranks[backends[0]]) + 1.4),
        squeeze=False,
    )
    for ax, backend in zip(axes[0], backends, strict=True):
        rank = [e for e in ranks[backend] if np.isfinite(e.get("score", {}).get("iqm", np.nan))]
        y = np.arange(len(rank))[::-1]
        for yi, e in zip(y, rank, strict=True):
            sc = e["score"]
            color = (
                "0.55" if e["kind"] == "privileged" else ("C1" if e["kind"] == "learned" else "C0")
            )
            ax.errorbar(
                sc["iqm"],
                yi,
                xerr=[[sc["iqm"] - sc["iqm_low"]], [sc["iqm_high"] - sc["iqm"]]],
                fmt="o",
                color=color,
                capsize=3,
            )
        ax.set_yticks(y, [e["policy"] for e in rank])
        ax.axvline(0, color="k", lw=0.6, ls=":")
        ax.axvline(100, color="k", lw=0.6, ls=":")
        ax.set_xlabel("normalised score (IQM, 95 % CI): 0 fixed gains, 100 clairvoyant")
        ax.set_title(f"backend: {backend}")
        ax.grid(axis="x", alpha=0.3)
    fig.tight_layout()
    with atomic_output(path) as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)


def figure(cfg: BenchmarkConfig, summary: list[dict], path: Path) -> None:
    """Grouped bars: force RMSE per scenario and policy, one panel per backend."""
    import matplotlib.pyplot as plt

    backends = list(cfg.backends)
    entries = [e["policy"] for e in ranking(summary, backends[0], cfg.scenarios)]
    fig, axes = plt.subplots(1, len(backends), figsize=(6.5 * len(backends), 4), squeeze=False)
    width = 0.8 / max(len(entries), 1)
    for ax, backend in zip(axes[0], backends, strict=True):
        for j, entry in enumerate(entries):
            m, ci = [], []
            for s in cfg.scenarios:
                g = next(
                    (
                        g
                        for g in summary
                        if (g["policy"], g["scenario"], g["backend"]) == (entry, s, backend)
                    ),
                    None,
                )
                m.append(g["rmse_n_mean"] if g else np.nan)
                ci.append(g["rmse_n_ci95"] if g else 0.0)
            x = np.arange(len(cfg.scenarios)) + (j - (len(entries) - 1) / 2) * width
            ax.bar(x, m, width, yerr=ci, label=entry, capsize=2)
        ax.set_xticks(np.arange(len(cfg.scenarios)), cfg.scenarios, rotation=15)
        ax.set_ylabel("force RMSE (N)")
        ax.set_title(f"backend: {backend}")
        ax.grid(axis="y", alpha=0.3)
    axes[0][-1].legend(fontsize=7, ncol=2)
    fig.tight_layout()
    with atomic_output(path) as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)


def trace_figure(cfg: BenchmarkConfig, summary: list[dict], agents_dir: Path, path: Path) -> None:
    """Force against time on each scenario (first episode seed) for the best-ranked learned
    entry, the paper's method and the fixed-gain baseline, on the most faithful backend run
    (PyBullet if present)."""
    import matplotlib.pyplot as plt

    from leaderboard.suite import episode_seeds

    backend = "pybullet" if "pybullet" in cfg.backends else next(iter(cfg.backends))
    rank = ranking(summary, backend, cfg.scenarios)
    learned = [e["policy"] for e in rank if e["kind"] == "learned"][:1]
    shown = learned + [
        p for p in ("clairvoyant", "predictive_ff", "adaptive_rls", "fixed") if p in cfg.policies
    ]
    # an agent entry is drawn with its first training seed
    runs = {a: f"{a}-seed{s}" for a, s in reversed(cfg.agent_runs)}
    tasks = []
    for scenario in cfg.scenarios:
        seed = episode_seeds(scenario, 1)[0]
        for entry in shown:
            name = runs.get(entry, entry)
            agent = str(agents_dir / name) if entry in runs else None
            overrides = tuple(sorted(cfg.scenario_overrides.items()))
            tasks.append(EpisodeTask(name, scenario, backend, seed, agent, overrides, cfg.settle_s))
    traces = [run_episode(t, with_trace=True)[1] for t in tasks]
    n = len(cfg.scenarios)
    fig, axes = plt.subplots(n, 1, figsize=(9, 2.3 * n), sharex=True, squeeze=False)
    dt = 1e-3
    for i, scenario in enumerate(cfg.scenarios):
        ax = axes[i][0]
        for j, entry in enumerate(shown):
            f = traces[i * len(shown) + j]
            ax.plot(np.arange(f.size) * dt, f, lw=0.7, label=entry)
        ax.axhline(5.0, color="k", lw=0.6, ls="--")
        ax.set_ylabel("force (N)")
        ax.set_title(f"{scenario} ({backend}, seed {episode_seeds(scenario, 1)[0]})", fontsize=9)
        ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize=7, loc="upper right")
    axes[-1][0].set_xlabel("time (s)")
    fig.tight_layout()
    with atomic_output(path) as tmp:
        fig.savefig(tmp, dpi=100)
    plt.close(fig)


def learning_curve_figure(cfg: BenchmarkConfig, agents_dir: Path, path: Path) -> None:
    """Per algorithm: the leaderboard's metric (force RMSE after first contact + settle,
    mean over the fixed validation episodes) against environment steps, the mean over training
    seeds with their min/max band, from each run's ``evaluations.npz``; unsafe validation
    episodes count as missing. Nothing is drawn without agents."""
    import matplotlib.pyplot as plt

    curves: dict[str, list[tuple[np.ndarray, np.ndarray]]] = {}
    for algo, seed in cfg.agent_runs:
        f = agents_dir / f"{algo}-seed{seed}" / "evaluations.npz"
        if not f.is_file():
            continue
        with np.load(f, allow_pickle=False) as d:
            if "rmse_n" not in d.files or d["rmse_n"].size == 0:
                continue
            rmse = np.where(d["unsafe"], np.nan, d["rmse_n"])
            curves.setdefault(algo, []).append((d["timesteps"], _nanmean(rmse, 1)))
    if not curves:
        return
    fig, axes = plt.subplots(1, len(curves), figsize=(4.2 * len(curves), 3.3), squeeze=False)
    for ax, (algo, runs) in zip(axes[0], sorted(curves.items()), strict=True):
        n = min(len(t) for t, _ in runs)
        steps = runs[0][0][:n]
        y = np.array([r[:n] for _, r in runs])
        # fmin/fmax ignore NaN (an evaluation with every episode unsafe)
        low, high = np.fmin.reduce(y, axis=0), np.fmax.reduce(y, axis=0)
        ax.fill_between(steps, low, high, alpha=0.25, color="C1", label="min/max over seeds")
        ax.plot(steps, _nanmean(y, 0), color="C1", label=f"mean of {len(runs)} seed(s)")
        ax.set_title(algo)
        ax.set_xlabel("environment steps")
        ax.set_ylabel("validation force RMSE (N)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    with atomic_output(path) as tmp:
        fig.savefig(tmp, dpi=100)
    plt.close(fig)


def _nanmean(a: np.ndarray, axis: int) -> np.ndarray:
    """Mean over the finite entries along ``axis`` (NaN where there is none), silently."""
    ok = np.isfinite(a)
    return np.where(
        ok.any(axis), np.where(ok, a, 0.0).sum(axis) / np.maximum(ok.sum(axis), 1), np.nan
    )


def _agent_digests(cfg: BenchmarkConfig, agents_dir: Path) -> list[str]:
    return [
        read_train_json(agents_dir / f"{a}-seed{s}")["hyperparams_digest"]
        for a, s in cfg.agent_runs
    ]


def _agent_table(cfg: BenchmarkConfig, agents_dir: Path) -> list[dict]:
    out = []
    for algo, seed in cfg.agent_runs:
        info = read_train_json(agents_dir / f"{algo}-seed{seed}")
        out.append({"name": f"{algo}-seed{seed}", **info})
    return out


def _writable(folder: Path) -> str | None:
    """None if files can be created in ``folder`` (made if missing), else why not."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=folder, prefix=".softcontact-write-test-"):
            pass
    except OSError as exc:
        return f"{folder}: not writable ({exc.strerror or exc})"
    return None


def _preflight_outputs(args) -> list[str]:
    folders = [("--out", Path(args.out))]
    if args.markdown:
        folders.append(("--markdown", Path(args.markdown).parent))
    if args.figures:
        folders.append(("--figures", Path(args.figures)))
    return [f"{opt} {why}" for opt, folder in folders if (why := _writable(folder))]


def preflight(tasks: list[EpisodeTask]) -> list[str]:
    """One line per entry of ``tasks`` that cannot be built on one of its backends' envs (a
    user class without ``reset``/``act``, a wrong ``action_mode``, an agent whose files do
    not load), so that it is found before any episode runs. Each (entry, backend) is built
    once, on the env of its first task."""
    problems, seen, envs = [], set(), {}
    try:
        for t in tasks:
            if (t.policy, t.backend) in seen:
                continue
            seen.add((t.policy, t.backend))
            try:
                key = (t.backend, _action_mode(t), t.scenario, repr(t.scenario_overrides))
                if key not in envs:
                    envs[key] = _make_env(t)
                _make_policy(t, envs[key])
            except Exception as exc:  # whatever the user's code raises
                problems.append(f"{policy_label(t.policy)} on {t.backend}: {_one_line(exc)}")
    finally:
        for env in envs.values():
            env.close()
    return problems


def _result_command(argv: list[str]) -> str:
    """The command line that reproduces the results: without the options that change only
    how they are computed (``--jobs``, ``--ray``, ``--resume``, ``--no-progress``)."""
    keep, skip = [], False
    for a in argv:
        if skip:
            skip = False
        elif a in ("--jobs", "--ray"):
            skip = True
        elif a.startswith(("--jobs=", "--ray=")) or a in ("--resume", "--no-progress"):
            continue
        else:
            keep.append(a)
    return " ".join(["softcontact-bench", *keep])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="softcontact-bench", description=__doc__.splitlines()[0])
    parser.add_argument("--config", default="default", help="default, quick, or a YAML file")
    parser.add_argument("--out", default="results/leaderboard")
    parser.add_argument("--agents-dir", default="results/agents")
    parser.add_argument("--markdown", default="LEADERBOARD.md", help="'' to skip")
    parser.add_argument("--figures", default="docs/leaderboard", help="'' to skip")
    parser.add_argument("--jobs", type=int, default=min(2, os.cpu_count() or 1))
    parser.add_argument(
        "--policy",
        action="append",
        default=[],
        metavar="MODULE:CLASS",
        help="add your own policy class to the run (repeatable)",
    )
    parser.add_argument(
        "--ray",
        default=None,
        metavar="ADDRESS",
        help="run on a Ray cluster ('auto', an address, or 'local' to start one here)",
    )
    parser.add_argument(
        "--resume",
        action="store_true",
        help="continue an interrupted run: reuse the episodes.csv rows of the same settings",
    )
    parser.add_argument("--retrain", action="store_true", help="train the agents again")
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override one setting of the config, a dotted key with a YAML value "
        "(backends.reduced.seeds=2, settle_s=0.5, agents.overrides.total_timesteps=2048)",
    )
    parser.add_argument("--no-progress", action="store_true")
    args = parser.parse_args(argv)
    command = _result_command(argv if argv is not None else sys.argv[1:])
    try:
        if args.jobs < 1:
            raise ValueError(f"--jobs={args.jobs}: must be >= 1")
        if args.ray is not None and importlib.util.find_spec("ray") is None:
            raise ValueError("--ray: ray is not installed (pip install 'softcontact[ray]')")
        cfg = load_benchmark(args.config, **parse_set(args.set))
        if args.policy:
            cfg = BenchmarkConfig(**{**vars(cfg), "policies": [*cfg.policies, *args.policy]})
    except ValueError as exc:
        print(f"softcontact-bench: {exc}", file=sys.stderr)
        return 2
    out, agents_dir = Path(args.out), Path(args.agents_dir)
    t0 = time.perf_counter()
    tasks = cfg.tasks(agents_dir)
    # preflight: every output folder writable, every entry buildable, before any episode
    problems = _preflight_outputs(args) or preflight([t for t in tasks if t.agent_dir is None])
    if not problems:
        try:
            _train_missing(cfg, agents_dir, args.jobs, args.retrain, args.ray)
            problems = preflight([t for t in tasks if t.agent_dir is not None])
            # rows are reusable only under the same settings, columns and agents
            digest = cfg.digest(COLUMNS + tuple(_agent_digests(cfg, agents_dir)))
        except ValueError as exc:
            problems = [str(exc)]
    if problems:
        for p in problems:
            print(f"softcontact-bench: {p}", file=sys.stderr)
        return 2
    store = EpisodeStore(out / "episodes.csv", COLUMNS, COLUMN_TYPES)
    keys = {t.key for t in tasks}
    done: dict[tuple, dict] = {}
    if args.resume:
        reusable, notes = store.read()
        for note in notes:
            print(f"note: {note}", flush=True)
        for r in reusable:
            key = (r["policy"], r["scenario"], r["backend"], r["seed"])
            # failed episodes are run again
            if r["config"] == digest and not r["failed"] and key in keys:
                done.setdefault(key, r)
    todo = [t for t in tasks if t.key not in done]
    print(
        f"{len(tasks)} episodes ({len(tasks) - len(todo)} reused), {args.jobs} job(s)", flush=True
    )
    fresh: dict[tuple, dict] = {}

    def save(task: EpisodeTask, row: dict) -> None:
        # exactly what a resumed run will read back; durable before the next episode lands
        row = store.roundtrip({**row, "config": digest})
        store.append(row)
        fresh[task.key] = row

    store.start([done[t.key] for t in tasks if t.key in done])
    try:
        run_tasks(todo, args.jobs, not args.no_progress, args.ray, on_result=save)
    except KeyboardInterrupt:
        store.close()
        kept = len(store.read_journal()[0])  # what is on disk, wherever the signal landed
        print(
            f"softcontact-bench: interrupted; {kept} of {len(tasks)} episodes "
            f"are in {store.journal} (--resume continues from them)",
            file=sys.stderr,
        )
        return 130
    finally:
        store.close()
    rows = [fresh[t.key] if t.key in fresh else done[t.key] for t in tasks]
    for r, score in zip(rows, episode_scores(rows), strict=True):
        r["score"] = score
    # the rows as the file holds them, whether they were run now or reused
    rows = [store.roundtrip(r) for r in rows]
    store.finish(rows)
    summary = aggregate(rows)
    cols = list(summary[0])
    write_text_atomic(out / "summary.csv", _csv_text(summary, cols))
    agents = _agent_table(cfg, agents_dir)
    ranks = {
        b: ranking(summary, b, cfg.scenarios, rows, cfg.stress_scenarios) for b in cfg.backends
    }
    result = {
        "command": command,
        "config": {
            "name": cfg.name,
            "digest": digest,
            "scenarios": cfg.scenarios,
            "backends": to_dict(cfg.backends),
            "policies": cfg.policies,
            "agents": to_dict(cfg.agents),
            "scenario_overrides": cfg.scenario_overrides,
            "settle_s": cfg.settle_s,
            "stress": cfg.stress,
            "score": {"low": LOW, "high": HIGH, "reference": REFERENCE},
        },
        "ranking": ranks,
        "summary": summary,
        "agents": agents,
    }
    write_text_atomic(out / "summary.json", json.dumps(result, indent=2, default=float))
    fig = Path(args.figures) / "rmse.png" if args.figures else None
    if fig is not None:
        import matplotlib

        matplotlib.use("Agg")  # the CLI draws to files (never in library functions)
        figure(cfg, summary, fig)
        score_figure(cfg, ranks, fig.with_name("score.png"))
        trace_figure(cfg, summary, agents_dir, fig.with_name("traces.png"))
        learning_curve_figure(cfg, agents_dir, fig.with_name("learning_curves.png"))
    for path in [out / "LEADERBOARD.md"] + ([Path(args.markdown)] if args.markdown else []):
        link = os.path.relpath(fig, path.parent) if fig is not None else None
        md = markdown(cfg, summary, agents, command, link, digest, ranks)
        write_text_atomic(path, md + "\n")
    print(md)
    print(f"wrote {out}/ in {time.perf_counter() - t0:.0f} s")
    failures = [r for r in rows if r["failed"]]
    for r in failures:
        print(
            f"softcontact-bench: episode failed: {r['policy']} on {r['scenario']} "
            f"({r['backend']}, seed {r['seed']}): {r['failed']}",
            file=sys.stderr,
        )
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
