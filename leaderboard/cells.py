"""A reduced cell's seeds stepped together: the episodes of one policy or agent on one
scenario that differ only in their seed, in one batched reduced backend with their estimators
and agents batched (:func:`run_cell`: the rows :func:`leaderboard.episodes.run_episode` gives
one by one), and many cells run in parallel processes or on Ray (:func:`run_tasks`)."""

from __future__ import annotations

import time

import numpy as np

from leaderboard.episodes import (
    COLUMN_TYPES,
    COLUMNS,
    METRICS,
    _action_mode,
    _make_env,
    _make_policy,
    _one_line,
    _with_policy_metrics,
    reports_episode_metrics,
    run_episode,
)
from leaderboard.suite import EpisodeTask, policy_label
from softcontact_env.backends.rows import RowEnv, RowInfo
from softcontact_env.tools.parallel import parallel_map

__all__ = [
    "batchable",
    "cells",
    "run_cell",
    "run_tasks",
]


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


class _BatchedRows:
    """A cell's episodes in one reduced backend of N = seeds environments, stepped in one
    call (:class:`softcontact_env.backends.compiled.CompiledStep`: each row the numbers of its own single
    env, bit for bit); row ``i`` is reset as ``SoftContactEnv.reset(seed=seed_i)`` resets
    its env (a generator from ``gymnasium.utils.seeding.np_random(seed_i)``)."""

    def __init__(self, tasks: list[EpisodeTask]):
        from softcontact_env.envs import make_backend, resolve_scenario

        t = tasks[0]
        scenario = resolve_scenario(t.scenario, dict(t.scenario_overrides), None, None, None)
        self.sim = make_backend(scenario, "reduced", len(tasks), _action_mode(t))
        self.envs = [RowEnv(self.sim, i) for i in range(len(tasks))]
        self.seeds = [t.seed for t in tasks]
        self._actions = np.zeros((len(tasks), self.sim.mapper.dim))

    def reset(self) -> tuple[np.ndarray, list]:
        from gymnasium.utils import seeding

        obs = np.stack(
            [self.sim.reset(i, seeding.np_random(s)[0]) for i, s in enumerate(self.seeds)]
        )
        info = self.sim.reset_info()
        return obs, [RowInfo(info, i) for i in range(len(self.seeds))]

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
            out[i] = (obs[i], float(reward[i]), bool(term[i]), bool(trunc[i]), RowInfo(info, i))
        return out

    def close(self) -> None:
        pass


class _SingleEnvRows:
    """A cell's episodes each in its own env as :func:`run_episode` makes it (the compiled
    single-env step), for policies a :class:`RowEnv` cannot build."""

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
    reads the simulation's state (``reads_sim``, or one that a :class:`RowEnv` cannot
    build: it has no state to read), or that reports metrics of its own episodes
    (``episode_metrics()``: ``mapped_ff`` reads its env's ``sim.tissue_configs`` then,
    which a :class:`RowEnv` does not have; batching bought it nothing anyway, its map's fit
    dominates: 35 s for a cell of 5 static_cubes seeds against 6.3 s for one episode)."""
    from baselines.policies import POLICIES

    name = tasks[0].policy
    own_env = getattr(POLICIES.get(name), "reads_sim", False) or reports_episode_metrics(name)
    if not own_env:
        rows = _BatchedRows(tasks)
        try:
            return rows, [_make_policy(t, env) for t, env in zip(tasks, rows.envs, strict=True)]
        except AttributeError:  # it reads what a RowEnv does not have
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
    gives for its task (the loop of :meth:`softcontact_env.rollout.Rollout.run` per row, the
    policy's ``episode_metrics()`` after its episode included; a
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
            # (two passes: pass 2's first contact, its start; pass 1 is not scored)
            if first[i] is None and info_i["in_contact"] and info_i.get("pass", 2) != 1:
                first[i] = info_i["time"]
            settled = first[i] is not None and info_i["time"] >= first[i] + first_task.settle_s
            if k_true > 0 and settled:
                k_hat = float(mapper.stiffness(np.clip(a[:1], -1.0, 1.0))[0])
                ratios[i].append(abs(k_hat / k_true - 1.0))
            if bool(term) or bool(trunc):
                done[i] = True
    # a policy's own metrics of its episode (mapped_ff's map), as Rollout.run adds them; one
    # that raises fails its row, as it fails run_episode's episode
    extras: list[dict] = [{} for _ in range(n)]
    for i, p in enumerate(policies):
        report = getattr(p, "episode_metrics", None)
        if failed[i] or not callable(report):
            continue
        try:
            extras[i] = {str(k): float(v) for k, v in report().items()}
        except Exception as exc:
            failed[i] = _one_line(exc)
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
        rows.append(_with_policy_metrics(row, extras[i]))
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
