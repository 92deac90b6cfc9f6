"""``softcontact-eval``: one policy on one scenario -- a metrics table, the episodes as CSV and
JSON, a force/stiffness trace figure and, with ``--video``, the episode on the PyBullet arm.

.. code-block:: console

    softcontact-eval --policy adaptive_rls --scenario pulsating_membrane --backend reduced \\
        --seeds 5 --out results/eval/rls
    softcontact-eval --policy results/agents/sac-seed0 --scenario my_tissue.yaml \\
        --video sac.mp4
    softcontact-eval --policy mypkg.module:MyPolicy --scenario cardiac --duration-s 3

The policy is a reference policy's name (:mod:`baselines.policies`), a ``softcontact-train``
run folder, or ``module:Class`` (called with the env, it returns an object with
``reset(info)`` and ``act(obs, info)``). The scenario is a shipped name or a YAML file.
``--seeds N`` plays the leaderboard's N evaluation seeds (0..N-1, or a procedural scenario's
held-out test seeds); ``--seeds 3,7`` plays those. Every episode is one
:func:`softcontact_env.rollout.rollout`, so the numbers equal the leaderboard's for the same
policy, scenario, backend, seed and overrides. Writes to ``--out``::

    episodes.csv   one row per seed (the metrics of softcontact_env.rollout)
    summary.json   the settings, every episode, the mean and sample standard deviation (ddof=1) over seeds
    trace.png      force and stiffness against time, first seed
"""

from __future__ import annotations

import csv
import io
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from leaderboard.entries import PolicyEntry, resolve_policy
from leaderboard.episodes import METRICS, _one_line
from softcontact_env.tools.io import (
    atomic_output,
    file_problem,
    folder_problem,
    hold_folder,
    shell_join,
    write_text_atomic,
)

__all__ = ["EVAL_COLUMNS", "evaluate", "trace_figure", "main"]

#: the metrics of one episode, in the order of the table and episodes.csv: the leaderboard's
#: (without its cross-policy ``score``), then the episode's facts
EVAL_COLUMNS = (
    *(m for m in METRICS if m != "score"),
    "first_contact_s",
    "steps",
    "unsafe",
    "unsafe_cause",
)
#: the files a run writes into --out
OUT_FILES = ("episodes.csv", "summary.json", "trace.png")

#: the numeric columns averaged over seeds
MEAN_COLUMNS = EVAL_COLUMNS[:8]


def _extra_columns(rows: list[dict]) -> list[str]:
    """The metrics a policy reported of its episodes beyond :data:`EVAL_COLUMNS` (its
    ``episode_metrics()``, e.g. ``mapped_ff``'s ``map_median_error``): the keys every row
    has, in the first row's order."""
    # (rmse_all_n: the episode's own metric the table leaves out)
    known = {"seed", "kind", "rmse_all_n", *EVAL_COLUMNS}
    return [k for k in rows[0] if k not in known and all(k in r for r in rows)] if rows else []


def evaluate(
    entry: PolicyEntry,
    scenario: str,
    backend: str,
    seeds: list[int],
    overrides: dict[str, Any] | None = None,
    settle_s: float = 1.0,
    progress: bool = False,
) -> tuple[list[dict], Any]:
    """One episode per seed of ``entry`` on ``scenario``/``backend`` (a fresh env and policy
    each, like the leaderboard); returns one metrics row per seed (with ``seed`` and
    ``kind``) and the first seed's :class:`~softcontact_env.rollout.RolloutResult` with its
    per-step trace. ``ValueError`` if the env cannot be built, and naming the entry, the
    seed and the error when the policy cannot be built or fails in its episode (raises in
    ``reset``/``act``, returns a non-finite action)."""
    from tqdm import tqdm

    from softcontact_env.envs import SoftContactEnv
    from softcontact_env.rollout import rollout

    mode = entry.action_mode()
    rows, first = [], None
    for i, seed in enumerate(tqdm(seeds, desc="episodes", disable=not progress, leave=False)):
        # a reference that reads a sensing channel gets it at its defaults if the scenario
        # has none
        ov = {**entry.channel_overrides(scenario, overrides), **dict(overrides or {})}
        env = SoftContactEnv(scenario, backend=backend, action_mode=mode, overrides=ov)
        try:
            policy, kind = entry.build(env)
            result = rollout(env, policy, seed, settle_s=settle_s, trace=i == 0)
        except Exception as exc:  # whatever the user's code raises: one line, not a traceback
            raise ValueError(
                f"policy {entry.label} on {scenario} ({backend}, seed {seed}) failed: "
                f"{_one_line(exc)}"
            ) from exc
        finally:
            env.close()
        if i == 0:
            first = result
        rows.append({"seed": seed, "kind": kind, **result.metrics})
    return rows, first


def _stats(rows: list[dict]) -> tuple[dict, dict]:
    """Mean and sample standard deviation (``ddof=1``: the seeds are a sample) over the rows
    of each numeric column (NaN entries -- no contact -- left out; a NaN mean if none is
    finite, a NaN deviation below two)."""
    mean, std = {}, {}
    for c in [*MEAN_COLUMNS, *_extra_columns(rows)]:
        v = np.array([r[c] for r in rows], dtype=float)
        v = v[np.isfinite(v)]
        mean[c] = float(np.mean(v)) if v.size else float("nan")
        std[c] = float(np.std(v, ddof=1)) if v.size > 1 else float("nan")
    mean["unsafe"] = int(sum(bool(r["unsafe"]) for r in rows))
    return mean, std


def _decimals(values: list) -> int:
    """One precision for a column of floats: 4 significant digits of its largest finite
    magnitude (at most 6 decimals, none above 1000)."""
    finite = [abs(v) for v in values if isinstance(v, float) and np.isfinite(v)]
    top = max(finite, default=0.0)
    if top == 0.0:
        return 3
    return int(min(6, max(0, 3 - np.floor(np.log10(top)))))


def _fmt(v, decimals: int = 3) -> str:
    if isinstance(v, bool) or isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, float):
        return "-" if not np.isfinite(v) else f"{v:.{decimals}f}"
    return str(v) or "-"


def table(rows: list[dict]) -> str:
    """The metrics table: one line per seed, then the mean and the sample standard deviation
    (``-`` for one seed); one precision per column."""
    names = [*EVAL_COLUMNS, *_extra_columns(rows)]
    cols = ["seed", *names]
    mean, std = _stats(rows)
    cells = [[r[c] for c in cols] for r in rows]
    cells.append(["mean", *[mean.get(c, "") for c in names]])
    cells.append(["std", *[std.get(c, "") for c in names]])
    places = [_decimals([line[j] for line in cells]) for j in range(len(cols))]
    lines = [[_fmt(x, d) for x, d in zip(line, places, strict=True)] for line in cells]
    width = [max(len(c), *(len(line[j]) for line in lines)) for j, c in enumerate(cols)]
    head = "  ".join(c.rjust(w) for c, w in zip(cols, width, strict=True))
    body = ["  ".join(x.rjust(w) for x, w in zip(line, width, strict=True)) for line in lines]
    return "\n".join([head, *body])


def trace_figure(result, title: str, force_desired_n: float, path: str | Path) -> None:
    """Force (N) and stiffness (N/m) against time for one episode: the true contact force per
    tick against ``F_d``; the true probe stiffness per tick against ``K_hat``, the stiffness
    the policy's action selects per step. A matplotlib ``Figure`` without pyplot (nothing
    changes in the caller's matplotlib state)."""
    from matplotlib.figure import Figure

    # (a two-pass episode's force is pass 2's, from its start on)
    t0 = result.force_start_s
    t_ticks = t0 + (np.arange(result.force_n.size) + 1) * result.dt_s
    fig = Figure(figsize=(8, 4.6))
    ax_f, ax_k = fig.subplots(2, 1, sharex=True)
    ax_f.plot(t_ticks, result.force_n, lw=0.7, color="C0", label="contact force (true)")
    ax_f.axhline(force_desired_n, color="k", lw=0.7, ls="--", label="desired $F_d$")
    ax_f.set_ylabel("force (N)")
    ax_f.set_title(title, fontsize=9)
    ax_f.legend(fontsize=7, loc="upper right")
    ax_f.grid(alpha=0.3)
    ax_k.plot(
        t_ticks, result.stiffness_probe_n_per_m, lw=0.7, color="C2", label="probe stiffness (true)"
    )
    tr = result.trace
    shown = tr["time_s"] > t0
    ax_k.step(tr["time_s"][shown], tr["k_hat_n_per_m"][shown], where="post", lw=0.9, color="C3",
              label=r"$\hat K$ (selected by the action)")  # fmt: skip
    ax_k.set_ylabel("stiffness (N/m)")
    ax_k.set_xlabel("time (s)")
    ax_k.legend(fontsize=7, loc="upper right")
    ax_k.grid(alpha=0.3)
    fig.tight_layout()
    with atomic_output(path) as tmp:
        fig.savefig(tmp, dpi=100)


def _csv(rows: list[dict]) -> str:
    buf = io.StringIO()
    cols = ["seed", "kind", *EVAL_COLUMNS, *_extra_columns(rows)]
    w = csv.DictWriter(buf, fieldnames=cols, lineterminator="\n", extrasaction="ignore")
    w.writeheader()
    # floats written exactly (repr) so the file reads back to the same numbers
    w.writerows({c: repr(r[c]) if isinstance(r[c], float) else r[c] for c in cols} for r in rows)
    return buf.getvalue()


def _seeds(text: str, scenario: str) -> list[int]:
    from leaderboard.suite import MAX_EPISODE_SEEDS, episode_seeds

    if len(text) > 20 * MAX_EPISODE_SEEDS:
        raise ValueError(f"--seeds: {len(text)} characters, more than {MAX_EPISODE_SEEDS} seeds")
    try:
        if "," in text:
            seeds = [int(s) for s in text.split(",")]
            if any(not 0 <= s < 2**32 for s in seeds):
                raise ValueError
            if len(seeds) > MAX_EPISODE_SEEDS:
                raise ValueError(f"--seeds: {len(seeds)} seeds, at most {MAX_EPISODE_SEEDS}")
            return seeds
        n = int(text)
    except ValueError as exc:
        if str(exc).startswith("--seeds"):
            raise
        raise ValueError(
            f"--seeds={text[:40]!r}: a count (5) or a comma-separated list of seeds in "
            "[0, 2**32) (0,3,7)"
        ) from None
    if n < 1:
        raise ValueError(f"--seeds={text!r}: the count must be >= 1")
    if n > MAX_EPISODE_SEEDS:
        raise ValueError(f"--seeds={text!r}: the count must be <= {MAX_EPISODE_SEEDS}")
    return episode_seeds(scenario, n)


def main(argv: list[str] | None = None) -> int:
    from softcontact_env.tools.helptext import parser_for

    parser = parser_for("softcontact-eval", __doc__)
    parser.add_argument(
        "--policy", required=True, help="reference name, module:Class, or a training run folder"
    )
    parser.add_argument("--scenario", default="pulsating_membrane", help="name or YAML path")
    parser.add_argument("--backend", default="reduced", choices=("reduced", "pybullet"))
    parser.add_argument("--seeds", default="1", help="a count (5) or a list (0,3,7)")
    parser.add_argument("--duration-s", type=float, default=None, help="episode length, s")
    parser.add_argument(
        "--settle-s", type=float, default=1.0, help="settling time after first contact, s"
    )
    parser.add_argument("--out", default=None, help="default results/eval/<policy>_<scenario>")
    parser.add_argument("--video", default=None, metavar="FILE.mp4|gif",
                        help="record the first seed's episode on the PyBullet arm")  # fmt: skip
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override one scenario field, a dotted key with a YAML value (repeatable; "
        "sensor.noise_std_n=0.03, 'sensor.imaging={latency_s: 0.05}')",
    )
    parser.add_argument("--no-progress", action="store_true")
    args = parser.parse_args(argv)
    command = shell_join(["softcontact-eval", *(argv if argv is not None else sys.argv[1:])])
    t0 = time.perf_counter()
    try:
        from softcontact_env.config import load_scenario

        if args.video is not None and not args.video.endswith((".mp4", ".gif")):
            raise ValueError(f"--video={args.video!r}: must end in .mp4 or .gif")
        if args.duration_s is not None and not (
            np.isfinite(args.duration_s) and args.duration_s > 0
        ):
            raise ValueError(f"--duration-s={args.duration_s!r}: must be a number of seconds > 0")
        if not (np.isfinite(args.settle_s) and args.settle_s >= 0):
            raise ValueError(f"--settle-s={args.settle_s!r}: must be a number of seconds >= 0")
        entry = resolve_policy(args.policy)
        from softcontact_env.config import parse_set

        overrides = parse_set(args.set)
        if args.duration_s is not None:
            overrides["task.duration_s"] = args.duration_s
        sc = load_scenario(args.scenario, **overrides)  # ValueError naming a bad file or field
        seeds = _seeds(args.seeds, args.scenario)
        name = Path(args.scenario).stem
        out = Path(args.out or f"results/eval/{entry.label}_{name}")
        # every output checked before any episode runs
        if out.is_file():
            raise ValueError(f"--out {out}: is a file, not a folder")
        for opt, why in [
            ("--out", folder_problem(out)),
            *[("--out", file_problem(out / f)) for f in OUT_FILES],
            ("--video", file_problem(args.video) if args.video is not None else None),
        ]:
            if why is not None:
                raise ValueError(f"{opt} {why}")
        # one run per output folder: a second run into it exits here, naming the first
        lock = hold_folder(out, "softcontact-eval", command)
    except ValueError as exc:
        print(f"softcontact-eval: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    try:
        return _run_held(args, entry, name, out, seeds, overrides, sc, command, t0)
    except OSError as exc:  # a full disk, a folder removed while it ran
        where = f"{exc.filename}: " if exc.filename else ""
        print(
            f"softcontact-eval: {where}{exc.strerror or exc}; the outputs in {out}/ are the "
            "ones written before it (run again to write them all)",
            file=sys.stderr,
        )
        return 1
    finally:
        lock.release()


def _run_held(args, entry, name, out, seeds, overrides, sc, command, t0) -> int:
    """The episodes, the tables and the figure of a ``softcontact-eval`` run that holds
    ``out``."""
    try:
        rows, first = evaluate(
            entry,
            args.scenario,
            args.backend,
            seeds,
            overrides,
            args.settle_s,
            progress=not args.no_progress and len(seeds) > 1,
        )
    except ValueError as exc:
        print(f"softcontact-eval: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    print(f"{entry.label} on {name} ({args.backend}), {len(seeds)} episode(s)")
    print(table(rows))
    mean, std = _stats(rows)
    summary = {
        "command": command,
        "policy": entry.label,
        "policy_spec": args.policy,
        "kind": rows[0]["kind"],
        "scenario": name,
        "scenario_spec": args.scenario,
        "backend": args.backend,
        "seeds": seeds,
        "scenario_overrides": overrides,
        "settle_s": args.settle_s,
        "episodes": rows,
        "mean": mean,
        "std": std,
    }
    write_text_atomic(out / "summary.json", json.dumps(summary, indent=2, default=float) + "\n")
    write_text_atomic(out / "episodes.csv", _csv(rows))
    title = f"{entry.label} on {name} ({args.backend}, seed {seeds[0]})"
    trace_figure(first, title, sc.task.force_desired_n, out / "trace.png")
    print(f"wrote {out}/ (episodes.csv, summary.json, trace.png)")
    if args.video is not None:
        from softcontact_env.tools.render import record_episode

        try:
            n = record_episode(
                args.scenario,
                args.video,
                seeds[0],
                policy=lambda env: entry.build(env)[0],
                action_mode=entry.action_mode(),
                overrides=overrides,
            )
        except ValueError as exc:
            print(f"softcontact-eval: --video: {' '.join(str(exc).split())}", file=sys.stderr)
            return 2
        print(f"wrote {n} frames of the PyBullet arm to {args.video}")
    print(f"done in {time.perf_counter() - t0:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
