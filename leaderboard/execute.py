"""The leaderboard's execution: an episode task's env and policy, the episode itself (one
:func:`softcontact_env.rollout.rollout`, its row of ``episodes.csv``), a reduced cell's seeds
stepped together with their estimators and agents batched (:func:`run_cell`: the same
rows), running many in parallel processes or on Ray, the preflight that builds every entry
first, and training the agents that are missing. The tables and figures are :mod:`leaderboard.report`'s; the command
line is :mod:`leaderboard.cli`'s."""

from __future__ import annotations

import json
import os
import time
from collections.abc import Mapping
from pathlib import Path

import gymnasium as gym
import numpy as np

from leaderboard.entries import PolicyEntry
from leaderboard.suite import (
    BenchmarkConfig,
    EpisodeTask,
    policy_label,
)
from softcontact_env.tools.parallel import parallel_map

__all__ = [
    "METRICS",
    "COLUMNS",
    "COLUMN_TYPES",
    "run_episode",
    "run_cell",
    "run_tasks",
    "parallel_map",
    "preflight",
    "read_train_json",
    "agent_is_stale",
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


def _policy_entry(task: EpisodeTask) -> PolicyEntry:
    return PolicyEntry(task.policy, task.agent_dir)


def _action_mode(task: EpisodeTask) -> str:
    """The action mode the task's policy acts in (:meth:`PolicyEntry.action_mode`)."""
    return _policy_entry(task).action_mode()


def _make_policy(task: EpisodeTask, env):
    return _policy_entry(task).build(env)


def _kind(task: EpisodeTask) -> str:
    """The kind of an entry without building it (for the row of an episode that failed)."""
    return _policy_entry(task).kind()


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
    from softcontact_env.rollout import Rollout

    t0 = time.perf_counter()
    env, kind, failed, loop, result = None, None, "", None, None
    try:
        env = _make_env(task)
        policy, kind = _make_policy(task, env)
        loop = Rollout(env, policy, settle_s=task.settle_s)
        result = loop.run(task.seed)
    except Exception as exc:  # any failure of the policy or its files is recorded
        failed = _one_line(exc)
    finally:
        if env is not None:
            env.close()
    nan = float("nan")
    if failed:
        row = {c: nan for c in METRICS}
        row.update(steps=loop.steps if loop else 0, unsafe=True)
        row.update(unsafe_cause="failed", first_contact_s=nan)
    else:
        row = dict(result.metrics)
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
    trace = result.force_n if result is not None else np.zeros(0)
    return (row, trace) if with_trace else row


def batchable(task: EpisodeTask) -> bool:
    """True if ``task`` can run inside a batch of its cell's seeds (:func:`run_cell`): a
    reduced-backend episode of a reference policy or of a trained agent."""
    from baselines.policies import POLICIES

    if task.backend != "reduced":
        return False
    if task.agent_dir is not None:
        return True
    return task.policy in POLICIES


def _cell_key(task: EpisodeTask) -> tuple:
    """The tasks that can share a cell: equal but for the seed (the overrides by
    their ``repr``: a nested one holds a dict)."""
    return (
        task.policy,
        task.scenario,
        task.backend,
        task.agent_dir,
        repr(task.scenario_overrides),
        task.settle_s,
        task.label,
    )


def _share_estimators(policies: list) -> list:
    """:func:`baselines.estimators.share_estimators` (imported when a cell runs)."""
    from baselines.estimators import share_estimators

    return share_estimators(policies)


def _act_rows(policies: list, obs: np.ndarray, infos: list) -> list:
    """Each policy's ``act`` on its row (the action, or the exception it raised): in one
    call of the policies' ``act_rows`` where they have one (trained agents: one model call
    for the cell, :meth:`agents.policy.LearnedPolicy.act_rows`), else one by one."""
    act_rows = getattr(type(policies[0]), "act_rows", None) if policies else None
    if act_rows is not None:
        return act_rows(policies, obs, infos)
    out = []
    for p, o, info in zip(policies, obs, infos, strict=True):
        try:
            out.append(p.act(o, info))
        except Exception as exc:  # a failing policy fails its episode only
            out.append(exc)
    return out


class _RowInfo(Mapping):
    """Row ``i`` of a batched step ``info`` as a single env's ``info`` (read on access:
    Python scalars for the (N,) entries, the row's (T,) trace for the ``*_ticks`` ones, as
    :func:`softcontact_env.envs._first` makes them)."""

    __slots__ = ("_info", "_i")

    def __init__(self, info: dict, i: int):
        self._info, self._i = info, i

    def __getitem__(self, key):
        v = self._info[key]
        return v[self._i].item() if v.ndim == 1 else v[self._i]

    def __iter__(self):
        return iter(self._info)

    def __len__(self) -> int:
        return len(self._info)


class _RowSim:
    """What a :class:`_RowEnv` shows of its backend: the constants that describe it (its
    name and the wrist sensor's delay), none of its state."""

    def __init__(self, sim):
        self.name = sim.name
        self.sensor_delay_ticks = sim.sensor_delay_ticks


class _RowEnv(gym.Env):
    """Row ``i`` of a cell's batched reduced backend as the policies see an env when they
    are built and reset: its scenario, action mapping, observation layout and spaces, and
    the row's tissue and motion (a ``gymnasium.Env`` for the SB3 views a trained agent
    builds on its spaces; never stepped itself: :class:`_BatchedRows` steps the rows). Its
    ``sim`` is a :class:`_RowSim`, no state: a policy that reads the simulation's state
    (``reads_sim``: ``clairvoyant``) steps its cell one env per row (:class:`_SingleEnvRows`)."""

    backend_name = "reduced"

    def __init__(self, sim, i: int):
        self._sim, self._i = sim, i
        self.sim = _RowSim(sim)
        self.scenario = sim.scenario
        self.mapper = sim.mapper
        self.obs_layout = sim.task.layout
        self.observation_space = sim.task.observation_space
        self.action_space = sim.mapper.space

    @property
    def tissue_config(self):
        return self._sim.tissue_configs[self._i]

    @property
    def motion_config(self):
        return self._sim.motion_configs[self._i]


class _BatchedRows:
    """A cell's episodes in one reduced backend of N = seeds environments, stepped in one
    call (:meth:`ReducedBackend._step_compiled_rows`: each row the numbers of its own single
    env, bit for bit); row ``i`` is reset as ``SoftContactEnv.reset(seed=seed_i)`` resets
    its env (a generator from ``gymnasium.utils.seeding.np_random(seed_i)``)."""

    def __init__(self, tasks: list[EpisodeTask]):
        from softcontact_env.envs import make_backend, resolve_scenario

        t = tasks[0]
        scenario = resolve_scenario(t.scenario, dict(t.scenario_overrides), None, None, None)
        self.sim = make_backend(scenario, "reduced", len(tasks), _action_mode(t))
        self.envs = [_RowEnv(self.sim, i) for i in range(len(tasks))]
        self.seeds = [t.seed for t in tasks]
        self._actions = np.zeros((len(tasks), self.sim.mapper.dim))

    def reset(self) -> tuple[np.ndarray, list]:
        from gymnasium.utils import seeding

        obs = np.stack(
            [self.sim.reset(i, seeding.np_random(s)[0]) for i, s in enumerate(self.seeds)]
        )
        info = self.sim.reset_info()
        return obs, [_RowInfo(info, i) for i in range(len(self.seeds))]

    def step(self, actions: dict[int, np.ndarray], live: np.ndarray) -> dict:
        """Step the rows ``live`` (N,) bool (the others are stepped on their last action,
        their noise held, their results dropped) with ``actions`` {row: action}; returns
        {row: (obs, reward, terminated, truncated, info) or the exception that rejected its
        action}."""
        out, check = {}, self.sim.mapper.check_one
        stepped = live.copy()
        for i, a in actions.items():
            try:
                check(a)  # a rejected action (shape, non-finite) fails its row only
            except ValueError as exc:
                out[i] = exc
                stepped[i] = False
                continue
            self._actions[i] = a
        obs, reward, term, trunc, info = self.sim.step(self._actions, active=stepped)
        for i in np.flatnonzero(stepped).tolist():
            out[i] = (obs[i], float(reward[i]), bool(term[i]), bool(trunc[i]), _RowInfo(info, i))
        return out

    def close(self) -> None:
        pass


class _SingleEnvRows:
    """A cell's episodes each in its own env as :func:`run_episode` makes it (the compiled
    single-env step), for policies a :class:`_RowEnv` cannot build."""

    def __init__(self, tasks: list[EpisodeTask]):
        self.envs = []
        try:
            for t in tasks:
                self.envs.append(_make_env(t))
        except Exception:
            self.close()
            raise
        self.seeds = [t.seed for t in tasks]

    def reset(self) -> tuple[np.ndarray, list]:
        pairs = [env.reset(seed=s) for env, s in zip(self.envs, self.seeds, strict=True)]
        return np.stack([o for o, _ in pairs]), [info for _, info in pairs]

    def step(self, actions: dict[int, np.ndarray], live: np.ndarray) -> dict:
        out = {}
        for i, a in actions.items():
            try:
                out[i] = self.envs[i].step(a)
            except Exception as exc:  # a rejected action fails its row
                out[i] = exc
        return out

    def close(self) -> None:
        for env in self.envs:
            env.close()


def _cell_rows(tasks: list[EpisodeTask]):
    """The cell's envs and its policies built on them: one batched backend
    (:class:`_BatchedRows`), or one env per row (:class:`_SingleEnvRows`) for a policy that
    reads the simulation's state (``reads_sim``, or one that a :class:`_RowEnv` cannot
    build: it has no state to read)."""
    from baselines.policies import POLICIES

    if not getattr(POLICIES.get(tasks[0].policy), "reads_sim", False):
        rows = _BatchedRows(tasks)
        try:
            return rows, [_make_policy(t, env) for t, env in zip(tasks, rows.envs, strict=True)]
        except AttributeError:  # it reads what a _RowEnv does not have
            pass
    rows = _SingleEnvRows(tasks)
    try:
        return rows, [_make_policy(t, env) for t, env in zip(tasks, rows.envs, strict=True)]
    except Exception:
        rows.close()
        raise


def _run_batched(tasks: list[EpisodeTask]) -> list[dict]:
    """The episodes of one cell (:func:`_cell_key`) stepped together: the envs in one
    batched backend (:class:`_BatchedRows`; one env per row, :class:`_SingleEnvRows`, for
    a policy that reads the simulation), the policies' side batched: their estimators as
    one :class:`baselines.estimators.RowBatch` (:func:`_share_estimators`), a trained
    agent's rows in one model call (:func:`_act_rows`). Each row is what :func:`run_episode`
    gives for its task (the loop of :meth:`softcontact_env.rollout.Rollout.run` per row; a
    row whose episode ended, or whose policy failed, stops, and its estimator row sees its
    last samples again until the last one ends). ``wall_s`` is the cell's wall time over
    its episodes."""
    from softcontact_env.metrics import EpisodeMetrics

    t0 = time.perf_counter()
    first_task = tasks[0]
    n = len(tasks)
    cell, built = _cell_rows(tasks)
    envs = cell.envs
    policies = [p for p, _ in built]
    kinds = [k for _, k in built]
    mapper = envs[0].unwrapped.mapper
    layout = envs[0].unwrapped.obs_layout
    batches = _share_estimators(policies)
    obs, infos = cell.reset()
    for p, info in zip(policies, infos, strict=True):
        p.reset(info)
    dt = envs[0].unwrapped.scenario.task.dt_s
    metrics = [EpisodeMetrics(dt, first_task.settle_s) for _ in range(n)]
    ratios: list[list[float]] = [[] for _ in range(n)]
    first: list[float | None] = [None] * n
    steps = np.zeros(n, dtype=int)
    failed = [""] * n
    done = np.zeros(n, dtype=bool)
    while not done.all():
        for batch in batches:
            batch.step(obs[:, layout["probe_displacement"]], obs[:, layout["probe_force"]])
        live = np.flatnonzero(~done)
        results = _act_rows([policies[i] for i in live], obs[live], [infos[i] for i in live])
        actions = {}
        for i, result in zip(live.tolist(), results, strict=True):
            try:
                if isinstance(result, Exception):
                    raise result
                a = np.asarray(result, dtype=float)
                if not np.all(np.isfinite(a)):
                    raise ValueError(
                        f"act() returned a non-finite action {a.tolist()} at "
                        f"t={infos[i].get('time', 0.0)} s"
                    )
            except Exception as exc:  # a failing policy fails its row
                failed[i] = _one_line(exc)
                done[i] = True
                continue
            actions[i] = a
        stepped = cell.step(actions, ~done)
        for i, a in actions.items():
            out = stepped[i]
            if isinstance(out, Exception):  # the env rejected the action
                failed[i] = _one_line(out)
                done[i] = True
                continue
            obs_i, reward, term, trunc, info_i = out
            infos[i] = info_i
            obs[i] = obs_i
            steps[i] += 1
            metrics[i].add(float(reward), info_i)
            # the loop of Rollout.run: k_hat_error over the settled steps in contact
            k_true = info_i["stiffness_probe_true"]
            if first[i] is None and info_i["in_contact"]:
                first[i] = info_i["time"]
            settled = first[i] is not None and info_i["time"] >= first[i] + first_task.settle_s
            if k_true > 0 and settled:
                k_hat = float(mapper.stiffness(np.clip(a[:1], -1.0, 1.0))[0])
                ratios[i].append(abs(k_hat / k_true - 1.0))
            if bool(term) or bool(trunc):
                done[i] = True
    cell.close()
    wall = (time.perf_counter() - t0) / n
    nan = float("nan")
    rows = []
    for i, task in enumerate(tasks):
        if failed[i]:
            row = {c: nan for c in METRICS}
            row.update(steps=int(steps[i]), unsafe=True, unsafe_cause="failed")
            row.update(first_contact_s=nan)
        else:
            row = metrics[i].summary()
            row["k_hat_error"] = float(np.median(ratios[i])) if ratios[i] else nan
        row.update(
            policy=policy_label(task.policy),
            kind=kinds[i],
            scenario=task.reported_scenario,
            backend=task.backend,
            seed=task.seed,
            wall_s=wall,
            failed=failed[i],
        )
        row = {c: row.get(c, "" if COLUMN_TYPES.get(c, float) is str else nan) for c in COLUMNS}
        del row["config"]
        rows.append(row)
    return rows


def run_cell(tasks: list[EpisodeTask]) -> list[dict]:
    """The rows of ``tasks`` (one cell's seeds, equal but for the seed): batched
    (:func:`_run_batched`) if they are :func:`batchable`, else one :func:`run_episode`
    each. Both give the same rows but for ``wall_s``
    (``tests/leaderboard/test_batched_eval.py::test_run_cell_rows_equal_run_episode_rows``)."""
    if len(tasks) > 1 and all(batchable(t) for t in tasks):
        if len({_cell_key(t) for t in tasks}) != 1:
            raise ValueError("run_cell: the tasks must differ in their seed only")
        try:
            return _run_batched(tasks)
        except Exception:  # building the cell failed (a policy, the env): each on its own
            pass
    return [run_episode(t) for t in tasks]


def cells(tasks: list[EpisodeTask], size: int | None = None) -> list[list[int]]:
    """Indices of ``tasks`` grouped into cells for :func:`run_cell`: the batchable tasks
    that differ only in their seed (at most ``size`` per cell), every other task alone; in
    the order of each cell's first task."""
    groups: dict[tuple, list[int]] = {}
    out: list[list[int]] = []
    for i, t in enumerate(tasks):
        if not batchable(t):
            out.append([i])
            continue
        key = _cell_key(t)
        group = groups.get(key)
        if group is None or (size is not None and len(group) >= size):
            group = groups[key] = []
            out.append(group)
        group.append(i)
    return out


def run_tasks(
    tasks: list[EpisodeTask],
    jobs: int = 1,
    progress: bool = True,
    ray_address: str | None = None,
    on_result=None,
    batch: bool = True,
) -> list[dict]:
    """Run episodes (see :func:`parallel_map`); rows in the order of ``tasks``;
    ``on_result(task, row)`` as each one finishes. With ``batch`` (default) the reduced
    episodes of a policy or agent on one scenario run together, a cell's seeds with their
    estimators and agents batched (:func:`run_cell`; the same rows but for ``wall_s``),
    else one by one."""
    groups = cells(tasks) if batch else [[i] for i in range(len(tasks))]
    rows: list = [None] * len(tasks)

    def done(g: int, cell_rows: list[dict]) -> None:
        for i, row in zip(groups[g], cell_rows, strict=True):
            rows[i] = row
            if on_result is not None:
                on_result(tasks[i], row)

    args = [([tasks[i] for i in g],) for g in groups]
    parallel_map(run_cell, args, jobs, ray_address, "cells", progress, done)
    return rows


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
