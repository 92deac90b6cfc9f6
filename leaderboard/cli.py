"""The leaderboard (``softcontact-bench``, ``make benchmark``).

Every policy x scenario x seed on both backends: the classical reference policies of
:mod:`baselines.policies` and the learned gain-scheduling agents of :mod:`agents` (trained
first by ``softcontact-train`` when their run folder is missing). One episode is one task;
tasks run in parallel processes (``--jobs``). Writes into ``--out`` (``results/leaderboard``)::

    episodes.csv     one row per episode (the raw results)
    summary.csv      mean, spread and 95 % interval per policy/scenario/backend
    summary.json     the same, with the ranking, the robustness splits' table and the
                     run's settings
    LEADERBOARD.md   the tables (``--markdown PATH`` writes a copy there too)
    figures/*.png    the figures (``--figures DIR`` draws them there instead)

and nothing outside it unless told: ``make benchmark`` passes ``--markdown LEADERBOARD.md
--figures docs/leaderboard``, the committed tables and figures. A Markdown file's figure links
are relative to its own folder (``figures/score.png`` in ``--out``).

Every file is written atomically (temporary file, then rename), so an interrupted run never
leaves a half-written table. While it runs, each episode is appended to the journal
``episodes.partial.csv`` (:mod:`leaderboard.store`), flushed and fsynced as it finishes, so a
killed run loses only the episodes in flight, and ``--resume`` reuses the rows of both files
run under the same settings (floats are written exactly: the resumed tables equal an
uninterrupted run's).

An episode that fails (the policy raises or returns a non-finite action, an agent's files do
not load) is recorded with its error in the ``failed`` column and counted as unsafe; the run
goes on and exits 1 at the end with one line per failure on stderr. Before any episode, a
preflight checks that every output can be written (the folders writable, no folder where a
file goes), that every input file the report reads parses (each agent's ``train.json`` and
``evaluations.npz``) and that every policy and agent builds on each backend's env (exit 2
with one line per problem). An ``OSError`` later (a full disk) is one line saying how many
episodes are on disk and that ``--resume`` continues from them (exit 1). SIGTERM and SIGINT
end the workers and print the same line (exit 143 and 130); a worker dies with its run.

The command line is here; an episode is :mod:`leaderboard.episodes`', a cell's seeds stepped
together :mod:`leaderboard.cells`', the agents' training :mod:`leaderboard.training`'s, the
tables and figures are written by :mod:`leaderboard.report` (all re-exported here).
"""

from __future__ import annotations

import importlib.util
import json
import os
import sys
import time
from pathlib import Path

# the names this module always had, re-exported from the modules that hold them now
from leaderboard.cells import run_tasks
from leaderboard.episodes import (  # noqa: F401 (re-exported)
    COLUMN_TYPES,
    COLUMNS,
    METRICS,
    _action_mode,
    _kind,
    _make_env,
    _make_policy,
    _one_line,
    episode_columns,
    implausible,
    preflight,
    run_episode,
)
from leaderboard.report import (  # noqa: F401 (re-exported)
    README_BEGIN,
    README_END,
    _agent_digests,
    _agent_table,
    _csv_text,
    aggregate,
    figure,
    learning_curve_figure,
    markdown,
    ranking,
    read_evaluations,
    readme_rows,
    robustness,
    score_figure,
    trace_figure,
)
from leaderboard.score import HIGH, REFERENCE, episode_scores
from leaderboard.store import EpisodeStore
from leaderboard.suite import (
    BACKENDS,
    BenchmarkConfig,
    EpisodeTask,
    load_benchmark,
)
from leaderboard.training import (  # noqa: F401 (re-exported)
    TRAIN_JSON,
    _train_command,
    _train_missing,
    agent_is_stale,
    read_train_json,
)
from softcontact_env.config import parse_set, to_dict
from softcontact_env.tools.io import (
    folder_problem,
    hold_folder,
    shell_join,
    write_marked_block,
    write_text_atomic,
)
from softcontact_env.tools.parallel import (  # noqa: F401 (parallel_map re-exported)
    Terminated,
    parallel_map,
    sigterm_interrupts,
)

__all__ = [
    "run_episode",
    "run_tasks",
    "parallel_map",
    "aggregate",
    "ranking",
    "markdown",
    "read_train_json",
    "with_cli_entries",
    "main",
]


def _writable(folder: Path) -> str | None:
    """None if files can be created in ``folder`` (made if missing), else why not."""
    return folder_problem(folder)


#: the files a run writes into --out (each replaced atomically at the end)
_OUT_FILES = (
    "episodes.csv",
    "episodes.partial.csv",
    "summary.csv",
    "summary.json",
    "LEADERBOARD.md",
)

#: the figures a run draws into --figures
_FIGURES = ("rmse.png", "score.png", "traces.png", "learning_curves.png")


def _not_a_file_path(opt: str, path: Path) -> str | None:
    """Why a file cannot be written at ``path`` (an existing folder there), else None."""
    if path.is_dir():
        return f"{opt} {path}: is a folder, not a file"
    return None


def _preflight_outputs(args) -> list[str]:
    """One line per output that cannot be written: every folder writable (made if missing),
    no folder where a file goes (``--markdown``, the files in ``--out`` and ``--figures``),
    before any episode runs."""
    out = Path(args.out)
    folders = [("--out", out)]
    files = [("--out", out / name) for name in _OUT_FILES]
    if args.markdown:
        folders.append(("--markdown", Path(args.markdown).parent))
        files.append(("--markdown", Path(args.markdown)))
    if args.readme:
        readme = Path(args.readme)
        if not readme.is_file():
            return [f"--readme {args.readme}: no such file"]
        if README_BEGIN not in readme.read_text(errors="replace"):
            return [f"--readme {args.readme}: has no {README_BEGIN} ... {README_END} block"]
        files.append(("--readme", readme))
    if args.figures:
        if Path(args.figures).is_file():
            return [f"--figures {args.figures}: is a file, not a folder"]
        folders.append(("--figures", Path(args.figures)))
        files += [("--figures", Path(args.figures) / name) for name in _FIGURES]
    problems = [why for opt, path in files if (why := _not_a_file_path(opt, path))]
    problems += [f"{opt} {why}" for opt, folder in folders if (why := _writable(folder))]
    return problems


def _preflight_inputs(cfg: BenchmarkConfig, agents_dir: Path) -> list[str]:
    """One line per input file the report reads that does not parse (each agent's
    ``train.json`` and ``evaluations.npz``), before any episode runs."""
    problems = []
    for algo, seed in cfg.agent_runs:
        run = agents_dir / f"{algo}-seed{seed}"
        for read in (read_train_json, read_evaluations):
            try:
                read(run)
            except ValueError as exc:
                problems.append(str(exc))
    return problems


def _kept(store: EpisodeStore) -> tuple[int, Path]:
    """How many episodes are on disk for ``--resume``, and in which file (the journal while
    the run goes on, ``episodes.csv`` once it is written)."""
    path = store.journal if store.journal.exists() else store.path
    try:
        rows = store.read_journal()[0] if path == store.journal else store.read()[0]
    except OSError:
        return 0, path
    return len(rows), path


#: the options that change only how the results are computed or where they are written, not
#: what they are (each takes a value)
_NOT_RESULT_OPTIONS = ("--jobs", "--ray", "--out", "--markdown", "--readme", "--figures")


def _result_command(argv: list[str]) -> str:
    """The command line that reproduces the results: without the options that change only
    how they are computed (``--jobs``, ``--ray``, ``--resume``, ``--no-progress``,
    ``--no-batch``) or where they are written (``--out``, ``--markdown``, ``--figures``)."""
    keep, skip = [], False
    for a in argv:
        if skip:
            skip = False
        elif a in _NOT_RESULT_OPTIONS:
            skip = True
        elif a.startswith(tuple(f"{o}=" for o in _NOT_RESULT_OPTIONS)) or a in (
            "--resume",
            "--no-progress",
            "--no-batch",
        ):
            continue
        else:
            keep.append(a)
    return shell_join(["softcontact-bench", *keep])


def with_cli_entries(
    cfg: BenchmarkConfig,
    scenarios: list[str],
    policies: list[str],
    backends: list[str] | None = None,
) -> BenchmarkConfig:
    """``cfg`` with the command line's entries: without ``scenarios``, ``policies`` are added
    to the config's; with ``scenarios`` (shipped names or YAML paths), those replace the
    config's and the entries ranked are ``policies`` (the config's policies if none) plus
    the score's anchors (the config's ``score_low``, :data:`~leaderboard.score.HIGH`) and the
    paper's method (``REFERENCE``), without agents, the stress setting and the robustness
    splits.
    ``backends`` keeps only those of the config's (their seeds)."""
    from dataclasses import fields

    settings = {f.name: getattr(cfg, f.name) for f in fields(cfg)}  # not its caches
    if scenarios:
        chosen = policies or cfg.policies
        anchors = [p for p in dict.fromkeys((cfg.score_low, REFERENCE, HIGH)) if p not in chosen]
        settings.update(
            scenarios=list(dict.fromkeys(scenarios)),
            policies=list(dict.fromkeys([*anchors, *chosen])),
            agents={},
            stress=None,
            robustness=[],
            name=f"{cfg.name}+scenarios",
        )
    elif policies:
        settings["policies"] = list(dict.fromkeys([*cfg.policies, *policies]))
    if backends:
        missing = [b for b in backends if b not in cfg.backends]
        if missing:
            raise ValueError(
                f"--backend {missing[0]}: not in the config's backends {sorted(cfg.backends)}"
            )
        settings["backends"] = {b: cfg.backends[b] for b in dict.fromkeys(backends)}
    return BenchmarkConfig(**settings)


def _interrupt_code(exc: KeyboardInterrupt) -> int:
    """The exit code of a run stopped by ``exc``: 128 + the signal's number (130 for
    SIGINT, 143 for SIGTERM), as a shell reports a process its signal ended."""
    return 128 + (exc.signum if isinstance(exc, Terminated) else 2)


def main(argv: list[str] | None = None) -> int:
    """``softcontact-bench`` (see the module docstring); the exit code.

    SIGTERM ends a run as Ctrl-C does: the workers end, the episodes kept are counted and
    the line says how to resume (exit 143; 130 for SIGINT)."""
    with sigterm_interrupts():
        try:
            return _main(argv)
        except KeyboardInterrupt as exc:  # outside the episodes (e.g. training agents)
            print("softcontact-bench: interrupted", file=sys.stderr)
            return _interrupt_code(exc)


def _main(argv: list[str] | None = None) -> int:
    from leaderboard.suite import shipped_benchmarks
    from softcontact_env.tools.helptext import parser_for

    parser = parser_for("softcontact-bench", __doc__)
    parser.add_argument(
        "--config",
        default="default",
        help=f"a shipped benchmark ({', '.join(shipped_benchmarks())}) or a YAML file",
    )
    parser.add_argument(
        "--out",
        default="results/leaderboard",
        metavar="DIR",
        help="the run's folder: episodes.csv, summary.csv, summary.json, LEADERBOARD.md and "
        "(by default) figures/ (default: %(default)s)",
    )
    parser.add_argument(
        "--agents-dir",
        default="results/agents",
        metavar="DIR",
        help="the agents' run folders, trained there when missing (default: %(default)s)",
    )
    parser.add_argument(
        "--markdown",
        default=None,
        metavar="PATH",
        help="the tables as Markdown, their figure links relative to PATH's folder (default: "
        "DIR/LEADERBOARD.md, always written; PATH adds a copy there, '' adds none)",
    )
    parser.add_argument(
        "--readme",
        default="",
        metavar="PATH",
        help="also write the short leaderboard (every policy's score and mean RMSE on each "
        "backend) between the <!-- leaderboard:begin/end --> markers of PATH ('' none; "
        "make benchmark: README.md)",
    )
    parser.add_argument(
        "--figures",
        default=None,
        metavar="FOLDER",
        help="the figures' folder (default: DIR/figures; '' to skip them)",
    )
    parser.add_argument(
        "--jobs",
        type=int,
        default=min(2, os.cpu_count() or 1),
        help="parallel processes (default: the smaller of 2 and the CPU count, %(default)s)",
    )
    parser.add_argument(
        "--policy",
        action="append",
        default=[],
        metavar="NAME|MODULE:CLASS",
        help="add a policy to the run (repeatable; with --scenario: the entries to rank)",
    )
    parser.add_argument(
        "--scenario",
        action="append",
        default=[],
        metavar="NAME|FILE.yaml",
        help="rank on these scenarios instead of the config's (repeatable; no agents, no "
        "stress setting, no robustness splits; the score's anchors and the paper's method are "
        "always run)",
    )
    parser.add_argument(
        "--backend",
        action="append",
        default=[],
        choices=BACKENDS,
        help="only these of the config's backends (repeatable)",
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
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument(
        "--no-batch",
        action="store_true",
        help="run every episode on its own (default: a reduced cell's seeds together, their "
        "estimators and agents batched; the same rows)",
    )
    args = parser.parse_args(argv)
    # the outputs stay in --out unless told otherwise
    if args.markdown is None:
        args.markdown = str(Path(args.out) / "LEADERBOARD.md")
    if args.figures is None:
        args.figures = str(Path(args.out) / "figures")
    command = _result_command(argv if argv is not None else sys.argv[1:])
    try:
        if args.jobs < 1:
            raise ValueError(f"--jobs={args.jobs}: must be >= 1")
        if args.ray is not None and importlib.util.find_spec("ray") is None:
            raise ValueError("--ray: ray is not installed (pip install 'softcontact[ray]')")
        cfg = with_cli_entries(
            load_benchmark(args.config, **parse_set(args.set)),
            args.scenario,
            args.policy,
            args.backend,
        )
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
            problems += _preflight_inputs(cfg, agents_dir)
            # rows are reusable only under the same settings, columns and agents
            columns = episode_columns(cfg.policies)
            digest = cfg.digest(columns + tuple(_agent_digests(cfg, agents_dir)))
        except ValueError as exc:
            problems = [str(exc)]
    if problems:
        for p in problems:
            print(f"softcontact-bench: {p}", file=sys.stderr)
        return 2
    # one run per output folder: a second run into it exits here, naming the first
    try:
        lock = hold_folder(out, "softcontact-bench", command)
    except ValueError as exc:
        print(f"softcontact-bench: {exc}", file=sys.stderr)
        return 2
    store = EpisodeStore(out / "episodes.csv", columns, COLUMN_TYPES)
    try:
        return _run(args, cfg, tasks, store, digest, command, t0)
    except OSError as exc:  # a full disk, a folder gone: the episodes on disk are kept
        store.close()
        kept, path = _kept(store)
        where = f"{exc.filename}: " if exc.filename else ""
        print(
            f"softcontact-bench: {where}{exc.strerror or exc}; {kept} of {len(tasks)} "
            f"episodes are in {path} (--resume continues from them)",
            file=sys.stderr,
        )
        return 1
    finally:
        lock.release()


def _run(args, cfg: BenchmarkConfig, tasks, store: EpisodeStore, digest: str, command, t0):
    """The episodes not reused, then the tables and figures; the exit code."""
    out, agents_dir = Path(args.out), Path(args.agents_dir)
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
                why = implausible(r)
                if why is not None:  # a row that parses but cannot be true
                    print(f"note: dropped the reused row of {key}: {why}; it runs again")
                    continue
                done.setdefault(key, r)
    todo = [t for t in tasks if t.key not in done]
    print(
        f"{len(tasks)} episodes ({len(tasks) - len(todo)} reused), {args.jobs} job(s)",
        flush=True,
    )
    fresh: dict[tuple, dict] = {}

    # a policy metric (episodes.POLICY_METRICS) is NaN in the rows of the policies without it
    unreported = {c: float("nan") for c in store.columns if c not in COLUMNS}

    def save(task: EpisodeTask, row: dict) -> None:
        # exactly what a resumed run will read back; durable before the next episode lands
        row = store.roundtrip({**unreported, **row, "config": digest})
        store.append(row)
        fresh[task.key] = row

    store.start([done[t.key] for t in tasks if t.key in done])
    try:
        run_tasks(
            todo,
            args.jobs,
            not args.no_progress,
            args.ray,
            on_result=save,
            batch=not args.no_batch,
        )
    except KeyboardInterrupt as exc:
        store.close()
        kept = len(store.read_journal()[0])  # what is on disk, wherever the signal landed
        print(
            f"softcontact-bench: interrupted; {kept} of {len(tasks)} episodes "
            f"are in {store.journal} (--resume continues from them)",
            file=sys.stderr,
        )
        return _interrupt_code(exc)
    finally:
        store.close()
    rows = [fresh[t.key] if t.key in fresh else done[t.key] for t in tasks]
    for r, score in zip(rows, episode_scores(rows, low=cfg.score_low), strict=True):
        r["score"] = score
    # the rows as the file holds them, whether they were run now or reused
    rows = [store.roundtrip(r) for r in rows]
    store.finish(rows)
    summary = aggregate(rows)
    cols = list(summary[0])
    write_text_atomic(out / "summary.csv", _csv_text(summary, cols))
    agents = _agent_table(cfg, agents_dir)
    ranks = {
        b: ranking(summary, b, cfg.scenario_labels, rows, cfg.stress_scenarios)
        for b in cfg.backends
    }
    splits = cfg.robustness_splits
    robust = {b: robustness(rows, b, splits, [e["policy"] for e in ranks[b]]) for b in cfg.backends}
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
            "robustness": cfg.robustness,
            "score": {"low": cfg.score_low, "high": HIGH, "reference": REFERENCE},
        },
        "ranking": ranks,
        "robustness": robust,
        "summary": summary,
        "agents": agents,
    }
    write_text_atomic(out / "summary.json", json.dumps(result, indent=2, default=float))
    fig = Path(args.figures) / "rmse.png" if args.figures else None
    curves = False  # whether the learning curves were drawn (not without agents)
    late: list[str] = []  # what went wrong after the episodes, with the tables still written
    if fig is not None:
        import matplotlib

        matplotlib.use("Agg")  # the CLI draws to files (never in library functions)
        figure(cfg, summary, fig)
        score_figure(cfg, ranks, fig.with_name("score.png"))
        trace_figure(cfg, summary, agents_dir, fig.with_name("traces.png"), args.jobs)
        try:
            curves = learning_curve_figure(cfg, agents_dir, fig.with_name("learning_curves.png"))
        except ValueError as exc:  # an agent's evaluations.npz changed since the preflight
            late.append(f"learning curves not drawn: {exc}")
    paths = [out / "LEADERBOARD.md"] + ([Path(args.markdown)] if args.markdown else [])
    # each file once (the default --markdown is DIR/LEADERBOARD.md)
    paths = list({os.path.abspath(p): p for p in paths}.values())
    for path in paths:
        # the figures' links are relative to the folder of the Markdown file that holds them
        link = os.path.relpath(fig, path.parent) if fig is not None else None
        md = markdown(cfg, summary, agents, command, link, digest, ranks, curves, robust)
        write_text_atomic(path, md + "\n")
    if args.readme:
        write_marked_block(args.readme, README_BEGIN, README_END, readme_rows(ranks, command))
    print(md)
    print(f"wrote {out}/ in {time.perf_counter() - t0:.0f} s")
    failures = [r for r in rows if r["failed"]]
    for r in failures:
        print(
            f"softcontact-bench: episode failed: {r['policy']} on {r['scenario']} "
            f"({r['backend']}, seed {r['seed']}): {r['failed']}",
            file=sys.stderr,
        )
    for line in late:
        print(f"softcontact-bench: {line}", file=sys.stderr)
    return 1 if failures or late else 0


if __name__ == "__main__":
    sys.exit(main())
