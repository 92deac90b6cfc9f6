"""One leaderboard episode: an episode task's env and policy, the episode itself (one
:func:`softcontact_env.rollout.rollout`, its row of ``episodes.csv``: :data:`COLUMNS`), and the
preflight that builds every entry on its backends' envs before any episode runs. A cell's
seeds stepped together are :mod:`leaderboard.cells`', the agents' training
:mod:`leaderboard.training`'s, the tables and figures :mod:`leaderboard.report`'s, the command
line :mod:`leaderboard.cli`'s."""

from __future__ import annotations

import time

import numpy as np

from leaderboard.entries import PolicyEntry
from leaderboard.suite import EpisodeTask, policy_label

__all__ = [
    "implausible",
    "METRICS",
    "COLUMNS",
    "COLUMN_TYPES",
    "POLICY_METRICS",
    "episode_columns",
    "reports_episode_metrics",
    "run_episode",
    "preflight",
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
#: the metrics a policy reports of its own episodes (its ``episode_metrics()``, which
#: :func:`softcontact_env.rollout.rollout` adds to the episode's): ``mapped_ff``'s stiffness
#: map (``map_median_error``, the median ``|K_map / K - 1|`` along the path;
#: ``map_edge_error_mm``, mm, infinite when it found fewer edges than the tissue has;
#: ``map_calibration``, the truth's share inside its 95 % band; ``map_edges``, the edges it
#: found). A row carries those its policy reported; keys not named here are not kept
POLICY_METRICS = ("map_median_error", "map_edge_error_mm", "map_calibration", "map_edges")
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


def reports_episode_metrics(policy: str) -> bool:
    """True if the policy entry ``policy`` (a reference's name or ``module:Class``) is a class
    with an ``episode_metrics()`` method (its rows may carry :data:`POLICY_METRICS`); False
    for an agent's run or a factory, which cannot be told without building it."""
    from baselines.policies import POLICIES

    if policy in POLICIES:
        cls = POLICIES[policy]
    elif ":" in policy:
        from leaderboard.suite import load_user_policy

        cls = load_user_policy(policy)
    else:
        return False
    return isinstance(cls, type) and callable(getattr(cls, "episode_metrics", None))


def episode_columns(policies) -> tuple[str, ...]:
    """The columns of episodes.csv for a run of the policy entries ``policies``:
    :data:`COLUMNS`, and :data:`POLICY_METRICS` after them when one of the entries
    :func:`reports_episode_metrics` (NaN in the other entries' rows), so a run without such a
    policy writes the file (and its settings digest) it always did."""
    if any(reports_episode_metrics(p) for p in policies):
        return (*COLUMNS, *POLICY_METRICS)
    return COLUMNS


def _with_policy_metrics(row: dict, metrics: dict) -> dict:
    """``row`` with the :data:`POLICY_METRICS` that ``metrics`` (an episode's) carries, as
    floats, after its columns."""
    row.update({k: float(metrics[k]) for k in POLICY_METRICS if k in metrics})
    return row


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

    overrides = dict(task.scenario_overrides)
    # a reference that reads a sensing channel gets it at its defaults if the scenario has none
    overrides = {**_policy_entry(task).channel_overrides(task.scenario, overrides), **overrides}
    return SoftContactEnv(
        task.scenario,
        backend=task.backend,
        action_mode=_action_mode(task),
        overrides=overrides,
    )


def run_episode(task: EpisodeTask, with_trace: bool = False):
    """One episode; returns its row of ``episodes.csv`` (see :data:`COLUMNS`, and the
    :data:`POLICY_METRICS` its policy reported), and with ``with_trace`` also the per-tick
    true force (N).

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
    metrics = row
    row = {c: row.get(c, "" if COLUMN_TYPES.get(c, float) is str else nan) for c in COLUMNS}
    del row["config"]
    _with_policy_metrics(row, metrics)
    trace = result.force_n if result is not None else np.zeros(0)
    return (row, trace) if with_trace else row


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
                # the env the task's episodes run on: its sensing channels included
                channels = _policy_entry(t).channel_overrides(t.scenario, t.scenario_overrides)
                key = (
                    t.backend,
                    _action_mode(t),
                    t.scenario,
                    repr(t.scenario_overrides),
                    repr(sorted(channels)),
                )
                if key not in envs:
                    envs[key] = _make_env(t)
                _make_policy(t, envs[key])
            except Exception as exc:  # whatever the user's code raises
                problems.append(f"{policy_label(t.policy)} on {t.backend}: {_one_line(exc)}")
    finally:
        for env in envs.values():
            env.close()
    return problems


def implausible(row: dict) -> str | None:
    """Why a finished, non-failed episode row cannot be true (``None``: it can): a force
    error that is negative or not finite, a fraction outside [0, 1], a step count below 1, a
    negative time or overshoot, a negative policy metric (:data:`POLICY_METRICS`). ``--resume`` drops such a row and runs its episode again."""
    import math

    def num(key: str) -> float:
        try:
            return float(row[key])
        except (KeyError, TypeError, ValueError):
            return float("nan")

    # must be finite and >= 0: the errors (an episode without contact scores F_d), the
    # overshoot, the episode's wall time
    for key in ("rmse_n", "mae_n", "max_overshoot_n", "wall_s"):
        v = num(key)
        if not (math.isfinite(v) and v >= 0):
            return f"{key}={row.get(key)!r} is not a finite number >= 0"
    v = num("time_in_band")
    if not 0.0 <= v <= 1.0:
        return f"time_in_band={row.get('time_in_band')!r} is not a fraction in [0, 1]"
    # NaN or >= 0: undefined for a short window / no contact
    for key in ("ripple_n", "k_hat_error", "first_contact_s"):
        v = num(key)
        if v < 0 or v == math.inf:
            return f"{key}={row.get(key)!r} is negative or infinite"
    # a policy's own metrics: NaN (not reported) or >= 0; only an edge error may be infinite
    for key in POLICY_METRICS:
        v = num(key) if key in row else float("nan")
        if v < 0 or (v == math.inf and key != "map_edge_error_mm"):
            return f"{key}={row.get(key)!r} is negative or infinite"
    if not math.isfinite(num("return")):
        return f"return={row.get('return')!r} is not finite"
    steps = row.get("steps")
    if not isinstance(steps, int) or isinstance(steps, bool) or steps < 1:
        return f"steps={steps!r} is not a step count >= 1"
    return None
