"""Error budget: how much of a policy's force RMSE each cause accounts for, measured.

``python -m baselines.studies.error_budget`` runs a policy (default the paper's ``adaptive_rls``) on
each moving scenario with each cause switched off by a scenario override, through the
leaderboard's own episode loop (:func:`baselines.studies.episodes.reference_episode`), and prints one table
per backend:

================== ======================================================================
ablation           overrides
================== ======================================================================
surface motion     ``motion.kind: static``
stiffness change   ``tissue.patches/layers/nodules: ()`` (the background modulus only)
command latency    ``robot.total_delay_s: 0.051`` (the 50 ms command latency down to one
                   tick; the control low-pass's 50 ms group delay stays)
loop delay         ``robot.total_delay_s: 0.001``, ``filters.control_numtaps: 3`` (latency and
                   low-pass both gone; the PI is re-tuned for the shorter delay, as the
                   policies tune themselves; on the PyBullet arm the unfiltered wrist sensor,
                   which feels the tool's inertia, then destabilises the loop)
sensor noise       ``sensor.noise_std_n: 0``, ``sensor.resolution_n: 0``
================== ======================================================================

For each cause: the RMSE without it, and its *share* ``sqrt(max(RMSE_full^2 -
RMSE_without^2, 0))`` (N; independent error sources add in quadrature, so the shares of
independent causes make up the full RMSE; causes that interact -- the delay makes the motion
and the stiffness changes hurt -- have shares that overlap). A large share is what a better
policy must attack. An ablation with unsafe episodes has no share (the loop went unstable).
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np

__all__ = ["ABLATIONS", "error_budget", "main"]

#: cause -> the dotted scenario overrides that switch it off
ABLATIONS: dict[str, dict[str, object]] = {
    "surface motion": {"motion.kind": "static"},
    "stiffness change": {"tissue.patches": (), "tissue.layers": (), "tissue.nodules": ()},
    "command latency": {"robot.total_delay_s": 0.051},
    "loop delay": {"robot.total_delay_s": 0.001, "filters.control_numtaps": 3},
    "sensor noise": {"sensor.noise_std_n": 0.0, "sensor.resolution_n": 0.0},
}


def error_budget(
    policy: str = "adaptive_rls",
    scenarios: tuple[str, ...] = ("pulsating_membrane", "cardiac"),
    backend: str = "reduced",
    seeds: int = 3,
    overrides: dict | None = None,
    settle_s: float = 1.0,
    jobs: int = 1,
    progress: bool = False,
) -> list[dict]:
    """One row per (scenario, ablation): ``rmse_n`` (mean over ``seeds``), ``share_n`` and
    the ``overrides`` used (``overrides`` are applied to every run first, e.g. a shorter
    ``task.duration_s``)."""
    from baselines.studies.episodes import reference_episode
    from softcontact_env.tools.parallel import parallel_map

    base = dict(overrides or {})
    cases = [("full", {})] + list(ABLATIONS.items())
    tasks, index = [], []
    for scenario in scenarios:
        for name, ov in cases:
            merged = tuple(sorted({**base, **ov}.items()))
            for seed in range(seeds):
                tasks.append((policy, scenario, backend, seed, merged, settle_s))
                index.append((scenario, name))
    results = parallel_map(reference_episode, tasks, jobs, None, "episodes", progress)
    rmse: dict[tuple[str, str], list[float]] = {}
    unsafe: dict[tuple[str, str], int] = {}
    for key, row in zip(index, results, strict=True):
        rmse.setdefault(key, []).append(float(row["rmse_n"]))
        unsafe[key] = unsafe.get(key, 0) + int(bool(row["unsafe"]))
    out = []
    for scenario in scenarios:
        full = float(np.mean(rmse[(scenario, "full")]))
        for name, ov in cases:
            r = float(np.mean(rmse[(scenario, name)]))
            # independent sources add in quadrature: share = sqrt(full^2 - without^2)
            share = float(np.sqrt(max(full**2 - r**2, 0.0))) if name != "full" else full
            out.append(
                {
                    "scenario": scenario,
                    "backend": backend,
                    "policy": policy,
                    "ablation": name,
                    "rmse_n": r,
                    "share_n": share,
                    "unsafe": unsafe[(scenario, name)],
                    "episodes": seeds,
                    "overrides": {k: list(v) if isinstance(v, tuple) else v for k, v in ov.items()},
                }
            )
    return out


def markdown(rows: list[dict]) -> str:
    """The budget as Markdown tables, one per (backend, scenario)."""
    lines = []
    for backend, scenario, policy in dict.fromkeys(
        (r["backend"], r["scenario"], r["policy"]) for r in rows
    ):
        lines += [
            f"**{scenario}** (`{policy}`, backend `{backend}`)",
            "",
            "| switched off | RMSE without it (N) | share (N) | unsafe |",
            "|---|---|---|---|",
        ]
        for r in rows:
            if (r["backend"], r["scenario"], r["policy"]) != (backend, scenario, policy):
                continue
            name = "nothing (full)" if r["ablation"] == "full" else r["ablation"]
            share = "unstable" if r["unsafe"] else f"{r['share_n']:.3f}"
            lines.append(
                f"| {name} | {r['rmse_n']:.3f} | {share} | {r['unsafe']}/{r['episodes']} |"
            )
        lines.append("")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m baselines.studies.error_budget", description=__doc__.splitlines()[0]
    )
    parser.add_argument("--policy", default="adaptive_rls")
    parser.add_argument("--scenarios", default="pulsating_membrane,cardiac")
    parser.add_argument("--backend", default="reduced,pybullet", help="comma-separated")
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--jobs", type=int, default=1)
    parser.add_argument("--out", default=None, help="write the rows as JSON here")
    args = parser.parse_args(argv)
    try:
        if args.seeds < 1:
            raise ValueError(f"--seeds={args.seeds}: must be >= 1")
        from baselines.policies import POLICIES

        if args.policy not in POLICIES:
            raise ValueError(f"--policy={args.policy!r}: must be one of {sorted(POLICIES)}")
        rows = []
        for backend in args.backend.split(","):
            rows += error_budget(
                args.policy, tuple(args.scenarios.split(",")), backend, args.seeds, jobs=args.jobs
            )
    except ValueError as exc:
        print(f"error_budget: {exc}", file=sys.stderr)
        return 2
    print(markdown(rows))
    if args.out:
        from softcontact_env.tools.io import write_text_atomic

        write_text_atomic(args.out, json.dumps(rows, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
