"""Mutation testing of the modules whose numbers reach the leaderboard (issue 29, item 10).

Each mutant is one of cosmic-ray's mutations (a changed operator, comparison, number or
keyword, a removed decorator, a loop run zero times, ...) of one module, restricted to the
functions that compute numbers. The mutant is written into a private copy of the tree (the
worktree's files are never touched, so an interrupted run leaves nothing mutated), and the
module's own fast test subset runs against it under ``nice``:

* **killed**: the tests fail (pytest's exit code is not 0);
* **survived**: they pass;
* **timeout**: they run longer than ``TIMEOUT_FACTOR`` times the unmutated run (plus
  ``TIMEOUT_SLACK_S``); counted as killed in the kill rate, as cosmic-ray does;
* **incompetent**: the mutated file does not import (e.g. a removed decorator the code
  needs); also a kill.

Usage (from the repository root)::

    nice -n 10 .venv/bin/python .ci/mutation.py --list
    nice -n 10 .venv/bin/python .ci/mutation.py --sample 40 --seed 0 --out mutation.json
    nice -n 10 .venv/bin/python .ci/mutation.py --module score --survivors
    nice -n 10 .venv/bin/python .ci/mutation.py --rerun mutation.json --out after.json

``--sample N`` runs ``N`` mutants per module drawn with ``--seed`` (the same sample each
time); without it every mutant runs. The table printed at the end gives, per module, the
mutants in scope, the ones run, killed, survived, timeout and the kill rate
``(killed + timeout + incompetent) / run``. ``--out`` writes every mutant's outcome and the
survivors' diffs as JSON.
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import difflib
import json
import os
import random
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: a mutant's tests may take this many times the unmutated run's wall time (plus the slack)
TIMEOUT_FACTOR = 3.0
TIMEOUT_SLACK_S = 10.0

#: cosmic-ray operators left out: they take arguments (the variable ones) or only rename
#: exceptions (no numbers)
SKIPPED_OPERATORS = ("core/VariableReplacer", "core/VariableInserter", "core/ExceptionReplacer")


@dataclasses.dataclass(frozen=True)
class Target:
    """One module under mutation.

    Parameters
    ----------
    name : str
        The short name the CLI and the table use.
    source : str
        The module's file, relative to the repository root.
    functions : tuple of str
        The qualified names (``Class.method`` or ``function``) whose bodies are mutated; the
        functions that compute the numbers. Empty: the whole file.
    tests : tuple of str
        pytest's arguments: the files (relative to the root) that cover them and a ``-k``
        selection, a fast subset of a few seconds to a few tens of seconds.
    """

    name: str
    source: str
    functions: tuple[str, ...]
    tests: tuple[str, ...]


TARGETS = (
    Target(
        "tissue",
        "softcontact_env/physics/tissue.py",
        (
            "smoothstep",
            "depth_weight",
            "_combine",
            "Tissue._build",
            "Tissue._depth_terms",
            "Tissue._write",
            "Tissue.field",
            "Tissue._compliance_steps",
            "Tissue._punch_weights",
            "Tissue._effective",
            "Tissue.modulus",
            "Tissue.modulus_at",
            "Tissue.force",
            "Tissue.law",
        ),
        (
            "tests/physics/test_tissue.py",
            "tests/physics/test_tissue_bound.py",
            # the FEM tables (read, not solved: the solver's tests are deselected)
            "tests/physics/test_fem.py",
            # the float path (modulus_at) against the batched one on many terms and the bound
            "tests/backends/test_fast_paths.py::test_fast_paths_sum_many_depth_terms_in_numpys_order",
            "tests/backends/test_fast_paths.py::test_fast_paths_agree_where_overlapping_stiff_nodules_hit_the_bound",
            "tests/leaderboard/test_reference_numbers.py",
            "-k",
            "table or not fem",
        ),
    ),
    Target(
        "task",
        "softcontact_env/task.py",
        ("ForceTrackingTask.scored_ticks", "ForceTrackingTask.reward_terms"),
        (
            "tests/env/test_reward_alignment.py",
            "tests/env/test_envs_reduced.py",
            # the batched loop (task.reward_terms) against the single env's float path
            "tests/backends/test_fast_paths.py",
            "tests/leaderboard/test_reference_numbers.py",
            "-k",
            "(reward or overshoot or contact_loss or rmse or single_reduced or other_step_lengths)"
            " and not (rmse and static_cubes)",
        ),
    ),
    Target(
        "rls",
        "baselines/estimators/rls.py",
        (
            "balanced_j",
            "_RLSBase._regress",
            "_RLSBase._gain_step",
            "_RLSBase.update_ticks",
            "_RLSBase.usable",
            "_RLSBase.theta",
            "_RLSBase.stiffness_variance",
            "RLSAdaptiveForgetting.update",
            "RLSExponentialForgetting.update",
        ),
        (
            "tests/baselines/test_baselines.py",
            "tests/leaderboard/test_reference_numbers.py",
            "-k",
            "rls or converges or balanced or excitation or estimate or batch or stiffness_variance"
            " or leaderboards",
        ),
    ),
    Target(
        "adaptive",
        "baselines/policies/adaptive.py",
        ("FixedGains.act", "AdaptiveStiffness.update_estimate", "AdaptiveStiffness.act"),
        (
            "tests/baselines/test_baselines.py",
            "tests/leaderboard/test_reference_numbers.py",
            "-k",
            "adaptive or fixed or every_policy or stiffness or leaderboards",
        ),
    ),
    Target(
        "feedforward",
        "baselines/policies/feedforward.py",
        (
            "ReferenceTracker.update",
            "ReferenceTracker.tool_height",
            "PredictiveFeedForward._probe_offset",
            "PredictiveFeedForward.act_after",
            "PredictiveFeedForward.act",
        ),
        (
            "tests/baselines/test_motion_replay.py",
            "tests/baselines/test_compensation.py",
            "tests/leaderboard/test_reference_numbers.py",
            "-k",
            "not ripple_on_the_arm and not error_budget",
        ),
    ),
    Target(
        "motion",
        "baselines/motion.py",
        (
            "_inverse_1x1",
            "_stacked_lstsq",
            "FourierMotionEKF._process_noise",
            "FourierMotionEKF._hx",
            "FourierMotionEKF._jacobian",
            "FourierMotionEKF._designs",
            "FourierMotionEKF._acquire",
            "FourierMotionEKF.update",
            "FourierMotionEKF._model",
            "FourierMotionEKF.predict",
            "FourierMotionEKF.periodic_part",
            "FourierMotionEKF.trend",
        ),
        (
            "tests/baselines/test_motion_replay.py",
            "tests/baselines/test_compensation.py",
            "tests/leaderboard/test_reference_numbers.py",
            "-k",
            "motion or acquisition or feed_forward_episode or inverse or lstsq or leaderboards",
        ),
    ),
    Target(
        "score",
        "leaderboard/score.py",
        (
            "episode_scores",
            "seed_score_matrix",
            "score_matrix",
            "aggregate_scores",
            "probability_of_improvement",
        ),
        (
            "tests/leaderboard/test_seed_runs.py",
            "tests/baselines/test_compensation.py",
            "tests/leaderboard/test_reference_numbers.py",
            "-k",
            "seed or score or probability or report",
        ),
    ),
)


@dataclasses.dataclass(frozen=True)
class Mutant:
    """One mutation: cosmic-ray's operator, its occurrence in the file and where it is."""

    target: str
    operator: str
    occurrence: int
    line: int
    function: str


def function_spans(source: str, names: tuple[str, ...]) -> dict[str, tuple[int, int]]:
    """The first and last line (1-based, inclusive) of each named function of ``source``.

    Raises
    ------
    ValueError
        If a name is not a function of the file (the config went stale).
    """
    spans: dict[str, tuple[int, int]] = {}

    def visit(node: ast.AST, prefix: str) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.ClassDef):
                visit(child, f"{prefix}{child.name}.")
            elif isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef):
                spans[f"{prefix}{child.name}"] = (child.lineno, child.end_lineno or child.lineno)

    visit(ast.parse(source), "")
    missing = [n for n in names if n not in spans]
    if missing:
        raise ValueError(f"functions={missing!r}: not defined in the file")
    return {n: spans[n] for n in names} if names else {"<module>": (1, 10**9)}


def docstring_lines(source: str) -> set[int]:
    """The lines of every docstring (mutating their text changes no number)."""
    lines: set[int] = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Module | ast.ClassDef | ast.FunctionDef | ast.AsyncFunctionDef):
            body = node.body
            if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant):
                first = body[0]
                lines.update(range(first.lineno, (first.end_lineno or first.lineno) + 1))
    return lines


def annotation_spans(source: str) -> list[tuple[tuple[int, int], tuple[int, int]]]:
    """Where the type annotations are, ``((line, col), (end_line, end_col))``: the modules
    say ``from __future__ import annotations``, so a mutated annotation is never evaluated
    (an equivalent mutant)."""
    spans = []
    for node in ast.walk(ast.parse(source)):
        found = []
        if isinstance(node, ast.arg | ast.AnnAssign):
            found.append(node.annotation)
        elif isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
            found.append(node.returns)
        for a in found:
            if a is not None:
                spans.append(((a.lineno, a.col_offset), (a.end_lineno, a.end_col_offset)))
    return spans


def enumerate_mutants(target: Target) -> list[Mutant]:
    """Every cosmic-ray mutation of ``target`` inside its functions, docstrings and
    annotations left out."""
    import cosmic_ray.plugins
    from cosmic_ray.ast import ast_nodes, get_ast

    text = (ROOT / target.source).read_text(encoding="utf-8")
    spans = function_spans(text, target.functions)
    docs = docstring_lines(text)
    annotations = annotation_spans(text)
    module_ast = get_ast(text)
    out = []
    for name in sorted(cosmic_ray.plugins.operator_names()):
        if name in SKIPPED_OPERATORS:
            continue
        operator = cosmic_ray.plugins.get_operator(name)()
        positions = (
            start
            for node in ast_nodes(module_ast)
            for start, _ in operator.mutation_positions(node)
        )
        for occurrence, (line, col) in enumerate(positions):
            if line in docs or any(a <= (line, col) < b for a, b in annotations):
                continue
            where = next((f for f, (a, b) in spans.items() if a <= line <= b), None)
            if where is not None:
                out.append(Mutant(target.name, name, occurrence, line, where))
    return out


def mutated_text(text: str, mutant: Mutant) -> str | None:
    """The file's text with ``mutant`` applied; None if cosmic-ray makes no change."""
    import cosmic_ray.plugins
    from cosmic_ray.mutating import mutate_code

    operator = cosmic_ray.plugins.get_operator(mutant.operator)()
    code = mutate_code(text, operator, mutant.occurrence)
    return None if code is None or code == text else code


def run_tests(tree: Path, tests: tuple[str, ...], timeout_s: float | None) -> tuple[str, float]:
    """Run ``tests`` in ``tree`` under ``nice -n 10``, one process, stopping at the first
    failure: ``("passed" | "failed" | "timeout", wall time in s)``."""
    env = dict(os.environ, PYTHONPATH=str(tree), PYTHONDONTWRITEBYTECODE="1")
    cmd = ["nice", "-n", "10", sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider"]
    cmd += ["-p", "no:randomly", "-m", "not slow", *tests]
    start = time.perf_counter()
    proc = subprocess.Popen(
        cmd,
        cwd=tree,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    try:
        rc = proc.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
        return "timeout", time.perf_counter() - start
    except BaseException:  # an interrupt: no test run outlives the driver
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
        raise
    return ("passed" if rc == 0 else "failed"), time.perf_counter() - start


def copy_tree(dest: Path) -> Path:
    """A private copy of the repository (no ``.git``, no virtualenv) to mutate in."""
    ignore = shutil.ignore_patterns(".git", ".venv", "site", "mutants", "*.egg-info", "runs")
    shutil.copytree(ROOT, dest, ignore=ignore, symlinks=True)
    return dest


def run_target(
    target: Target, tree: Path, sample: int | None, seed: int, log, previous: dict | None = None
) -> dict:
    """Run ``target``'s mutants (all, or ``sample`` of them) in ``tree``; its results.

    With ``previous`` (this target's results of an earlier run), only that run's survivors
    run again; its other rows are kept as they were (tests only added kill what they
    killed before: each mutant's run stops at its first failure).
    """
    path = tree / target.source
    original = path.read_text(encoding="utf-8")
    mutants = enumerate_mutants(target)
    chosen = mutants
    kept: list[dict] = []
    if previous is not None:
        fields = [f.name for f in dataclasses.fields(Mutant)]
        scope = set(mutants)
        rows = [r for r in previous["rows"] if Mutant(**{f: r[f] for f in fields}) in scope]
        chosen = [Mutant(**{f: r[f] for f in fields}) for r in rows if r["outcome"] == "survived"]
        kept = [r for r in rows if r["outcome"] != "survived"]
        if len(rows) < len(previous["rows"]):
            log(f"{target.name}: {len(previous['rows']) - len(rows)} earlier mutants out of scope")
    elif sample is not None and sample < len(mutants):
        chosen = sorted(
            random.Random(f"{seed}:{target.name}").sample(mutants, sample),
            key=lambda m: (m.line, m.operator, m.occurrence),
        )
    outcome, base_s = run_tests(tree, target.tests, None)
    if outcome != "passed":
        raise RuntimeError(f"{target.name}: the unmutated tests fail in {tree}")
    timeout_s = TIMEOUT_FACTOR * base_s + TIMEOUT_SLACK_S
    log(f"{target.name}: {len(chosen)} of {len(mutants)} mutants, tests {base_s:.1f} s")
    results = list(kept)
    try:
        for k, mutant in enumerate(chosen):
            code = mutated_text(original, mutant)
            if code is None:
                results.append({**dataclasses.asdict(mutant), "outcome": "no-change"})
                continue
            path.write_text(code, encoding="utf-8")
            try:
                compile(code, str(path), "exec")
                status, wall = run_tests(tree, target.tests, timeout_s)
            except SyntaxError:
                status, wall = "incompetent", 0.0
            finally:
                path.write_text(original, encoding="utf-8")
            outcome = {"failed": "killed", "passed": "survived"}.get(status, status)
            row = {**dataclasses.asdict(mutant), "outcome": outcome, "wall_s": round(wall, 1)}
            if outcome == "survived":
                row["diff"] = "".join(
                    difflib.unified_diff(
                        original.splitlines(True),
                        code.splitlines(True),
                        target.source,
                        target.source,
                        n=0,
                    )
                )
            results.append(row)
            log(f"  [{k + 1}/{len(chosen)}] {outcome:9s} {mutant.operator} line {mutant.line}")
    finally:
        path.write_text(original, encoding="utf-8")
    return {
        "target": target.name,
        "source": target.source,
        "in_scope": len(mutants),
        "rows": results,
    }


def summary(result: dict) -> dict:
    """Counts and the kill rate of one target's results."""
    rows = [r for r in result["rows"] if r["outcome"] != "no-change"]
    count = {k: sum(r["outcome"] == k for r in rows) for k in ("killed", "survived", "timeout")}
    count["incompetent"] = sum(r["outcome"] == "incompetent" for r in rows)
    run = len(rows)
    dead = run - count["survived"]
    return {
        "module": result["target"],
        "source": result["source"],
        "in_scope": result["in_scope"],
        "run": run,
        **count,
        "kill_rate": dead / run if run else float("nan"),
    }


def table(summaries: list[dict]) -> str:
    """The Markdown table of :func:`summary` rows."""
    head = "| module | file | mutants in scope | run | killed | survived | timeout | kill rate |"
    lines = [head, "|---|---|---:|---:|---:|---:|---:|---:|"]
    for s in summaries:
        lines.append(
            f"| {s['module']} | `{s['source']}` | {s['in_scope']} | {s['run']} | "
            f"{s['killed'] + s['incompetent']} | {s['survived']} | {s['timeout']} | "
            f"{100 * s['kill_rate']:.0f} % |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--module", action="append", choices=[t.name for t in TARGETS])
    parser.add_argument("--sample", type=int, help="mutants per module (default: all)")
    parser.add_argument("--seed", type=int, default=0, help="the sample's seed")
    parser.add_argument("--list", action="store_true", help="count the mutants, run nothing")
    parser.add_argument("--survivors", action="store_true", help="print the survivors' diffs")
    parser.add_argument("--out", type=Path, help="write every outcome as JSON")
    parser.add_argument(
        "--rerun", type=Path, help="an earlier --out: run only its survivors again, keep the rest"
    )
    args = parser.parse_args(argv)
    if args.sample is not None and args.sample < 1:
        parser.error(f"--sample={args.sample}: must be at least 1")
    targets = [t for t in TARGETS if not args.module or t.name in args.module]
    previous = {}
    if args.rerun:
        previous = {r["target"]: r for r in json.loads(args.rerun.read_text(encoding="utf-8"))}
        targets = [t for t in targets if t.name in previous]
    if args.list:
        for t in targets:
            mutants = enumerate_mutants(t)
            print(f"{t.name}: {len(mutants)} mutants in {len(t.functions) or 'all'} functions")
        return 0

    # SIGTERM unwinds as Ctrl-C does: the test run is killed, the private tree removed
    signal.signal(signal.SIGTERM, signal.default_int_handler)
    signal.signal(signal.SIGINT, signal.default_int_handler)

    def log(msg: str) -> None:
        print(msg, file=sys.stderr, flush=True)

    results = []
    with tempfile.TemporaryDirectory(prefix="softcontact-mutation-") as tmp:
        tree = copy_tree(Path(tmp) / "tree")
        for t in targets:
            results.append(run_target(t, tree, args.sample, args.seed, log, previous.get(t.name)))
            if args.out:
                args.out.write_text(json.dumps(results, indent=1) + "\n", encoding="utf-8")
    summaries = [summary(r) for r in results]
    print(table(summaries))
    if args.survivors:
        for r in results:
            for row in r["rows"]:
                if row["outcome"] == "survived":
                    print(f"\n# {r['target']} {row['operator']} ({row['function']})\n{row['diff']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
