"""``python -m baselines.studies.estimator_bench``: the command line of the three studies
(the bench, ``--diagnose``, ``--loop``; see the package's docstring)."""

from __future__ import annotations

import argparse
import json
import sys

from baselines.studies.estimator_bench.loop import loop_bench, loop_markdown
from baselines.studies.estimator_bench.records import ESTIMATOR_SET, record_episode
from baselines.studies.estimator_bench.sensor import diagnose_markdown
from baselines.studies.estimator_bench.tracking import CONDITIONS, bench, figure, markdown

__all__ = ["main"]


def main(argv: list[str] | None = None) -> int:
    import baselines.studies.estimator_bench as package

    parser = argparse.ArgumentParser(
        prog="python -m baselines.studies.estimator_bench",
        description=package.__doc__.splitlines()[0],
    )
    parser.add_argument("--backend", default="reduced,pybullet", help="comma-separated")
    parser.add_argument("--trials", type=int, default=5)
    parser.add_argument("--estimators", default=",".join(ESTIMATOR_SET))
    parser.add_argument(
        "--conditions",
        default=",".join(CONDITIONS),
        help=f"comma-separated, of {', '.join(CONDITIONS)}",
    )
    parser.add_argument(
        "--out",
        default=None,
        help="write the rows as JSON here (with edge_err_max, flat_err_max: the worst trial)",
    )
    parser.add_argument("--figure", default=None, help="write the estimators figure here")
    parser.add_argument(
        "--diagnose",
        action="store_true",
        help="only the sensor diagnostic: what biases the wrist's probe response (static_cubes)",
    )
    parser.add_argument(
        "--loop",
        action="store_true",
        help="only predictive_ff with each estimator on pulsating_membrane and cardiac, seeds 0-3",
    )
    args = parser.parse_args(argv)
    try:
        from baselines.estimators import ESTIMATORS

        names = tuple(args.estimators.split(","))
        for n in names:
            if n not in ESTIMATORS:
                raise ValueError(f"--estimators: {n!r} is not one of {sorted(ESTIMATORS)}")
        if args.trials < 1:
            raise ValueError(f"--trials={args.trials}: must be >= 1")
        conditions = {}
        for c in args.conditions.split(","):
            if c not in CONDITIONS:
                raise ValueError(f"--conditions: {c!r} is not one of {sorted(CONDITIONS)}")
            conditions[c] = CONDITIONS[c]
        backends = tuple(args.backend.split(","))
        for b in backends:
            if b not in ("reduced", "pybullet"):
                raise ValueError(f"--backend: {b!r} is not 'reduced' or 'pybullet'")
    except ValueError as exc:
        print(f"estimator_bench: {exc}", file=sys.stderr)
        return 2
    if args.diagnose:
        print(diagnose_markdown(backends, args.trials))
        return 0
    if args.loop:
        rows = loop_bench(backends, estimators=names)
        print(loop_markdown(rows))
        if args.out:
            from softcontact_env.tools.io import write_text_atomic

            write_text_atomic(args.out, json.dumps(rows, indent=2))
        return 0
    rows = bench(backends, args.trials, names, conditions)
    print(markdown(rows))
    if args.out:
        from softcontact_env.tools.io import write_text_atomic

        write_text_atomic(args.out, json.dumps(rows, indent=2))
    if args.figure:
        figure(record_episode("static_cubes", backends[-1], 0), names, args.figure)
    return 0
