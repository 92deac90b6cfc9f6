"""Reproduce the paper's experiments in simulation (``softcontact-repro``).

Writes ``results/paper/`` (or ``--out``):

1. **Stiffness validation** on ``static_cubes`` (paper Sec. V-A, Fig. 7): ``--trials`` runs of
   the adaptive controller sliding across the four cubes; per cube the ground truth (batch
   least squares on a simulated cyclic 0.1 mm indentation, as the paper did with an
   INSTRON, and the model's exact local stiffness), the mean estimate over the cube's second
   half, its error, and the convergence time after each transition (until the estimate,
   averaged over the trailing 0.2 s, stays within 10 % of the model's value);
   ``stiffness.png``.
2. **Force tracking on the static slider** at 5 N (Sec. V-B, Fig. 8): ``fixed`` vs
   ``adaptive_rls``; ``force_static.png`` and RMSE / overshoot per policy.
3. **Force tracking on the pulsating membrane** (0.5 Hz, Sec. V-C, Fig. 9), plus
   ``adaptive_rls_ff`` (feed-forward of the estimated surface motion, the paper's future
   work); ``force_pulsating.png``.
4. **Stability analysis** (Sec. IV-A, Fig. 4): margins vs ``K_hat/K``, ``bode.png``.

``summary.json`` holds every number of ``summary.md``'s tables; ``--update-docs`` replaces
the block between ``<!-- repro:begin -->`` and ``<!-- repro:end -->`` in docs/paper.md with it
and copies the figures to ``docs/paper/`` (``--update-readme``: the earlier name of the flag).
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import time
from pathlib import Path

import numpy as np

from baselines.estimators import BatchLeastSquares
from baselines.policies import POLICIES, make_policy
from baselines.stability import LoopModel, analysis, bode_figure
from softcontact_env.config import load_scenario
from softcontact_env.envs import SoftContactEnv
from softcontact_env.groundtruth import operating_stiffness
from softcontact_env.physics.tissue import Tissue
from softcontact_env.rollout import rollout
from softcontact_env.tools.io import write_marked_block, write_text_atomic

__all__ = ["main", "run_episode", "cyclic_indentation_ground_truth"]


def run_episode(scenario: str, policy: str, seed: int, backend: str) -> dict:
    """One episode; returns per-tick force, per-step estimate/truth/position, and metrics."""
    env = SoftContactEnv(scenario, backend=backend, action_mode=POLICIES[policy].action_mode)
    pol = make_policy(policy, env)
    steps = []

    def record(action, obs, reward, info):
        est = getattr(pol, "estimator", None)
        steps.append(
            (
                info["time"],
                info["lateral_position"],
                info["stiffness_probe_true"],
                # the estimator's K plus the probe's known inertia m w^2 (see policies)
                float(est.stiffness) + pol.inertia_n_per_m if est is not None else np.nan,
                getattr(pol, "k_hat", np.nan),
            )
        )

    try:
        result = rollout(env, pol, seed, after_step=record)
    finally:
        env.close()
    steps = np.array(steps, dtype=float)
    return {
        "force": result.force_n,
        "steps": steps,
        "metrics": result.metrics,
        "dt": env.scenario.task.dt_s,
    }


def cyclic_indentation_ground_truth(
    scenario,
    x_m: float,
    depth_m: float,
    amplitude_m: float = 1e-4,
    freq_hz: float = 2.0,
    seconds: float = 2.0,
) -> dict:
    """The paper's ground truth: cyclic indentation of +/-0.1 mm about ``depth_m`` with the
    probe tip at lateral position ``x_m``, and least squares on the record (model forces)."""
    tissue = Tissue([scenario.tissue])
    dt = scenario.task.dt_s
    t = np.arange(0.0, seconds, dt)
    d = depth_m + amplitude_m * np.sin(2 * np.pi * freq_hz * t)
    rate = amplitude_m * 2 * np.pi * freq_hz * np.cos(2 * np.pi * freq_hz * t)
    y0 = scenario.task.path_start_m[1]
    sample = tissue.field(np.full((1, t.size), x_m), np.full((1, t.size), y0))
    f, _ = tissue.force(d[None], rate[None], scenario.probe.radius_m, sample)
    fit = BatchLeastSquares.fit(d - d.mean(), f[0] - f[0].mean(), dt)
    return {"stiffness": fit["stiffness"], "damping": fit["damping"]}


def stiffness_validation(trials: int, backend: str, out: Path) -> dict:
    scen = load_scenario("static_cubes")
    start = scen.task.path_start_m[0]
    op = operating_stiffness(scen, points=2000)
    cubes = []
    for p in scen.tissue.patches:
        lo = p.center_m[0] - p.size_m[0] / 2 - start
        hi = p.center_m[0] + p.size_m[0] / 2 - start
        lo_c, hi_c = max(lo, 0.0), min(hi, op["distance_m"][-1])
        mid = 0.5 * (lo_c + hi_c)
        i = int(np.argmin(np.abs(op["distance_m"] - mid)))
        depth_probe = op["depth_m"][i] + scen.probe.protrusion_m
        gt = cyclic_indentation_ground_truth(scen, start + mid, depth_probe)
        cubes.append(
            {
                "name": p.name,
                "from_m": lo_c,
                "to_m": hi_c,
                "ground_truth_ls_n_per_m": gt["stiffness"],
                "model_exact_n_per_m": float(op["stiffness_probe_n_per_m"][i]),
            }
        )
    runs = [run_episode("static_cubes", "adaptive_rls", seed, backend) for seed in range(trials)]
    for c in cubes:
        means, convs = [], []
        for r in runs:
            s = r["steps"]
            x = s[:, 1]
            # the estimate averaged over 0.2 s (10 steps, trailing), as a display would show it
            est = np.convolve(s[:, 3], np.ones(10) / 10)[: s.shape[0]]
            half = (x >= c["from_m"] + 0.5 * (c["to_m"] - c["from_m"])) & (x <= c["to_m"])
            means.append(float(np.mean(est[half])))
            inside = np.flatnonzero((x > c["from_m"]) & (x <= c["to_m"]))
            truth = c["model_exact_n_per_m"]
            if inside.size:
                off = np.flatnonzero(np.abs(est[inside] / truth - 1) > 0.1)
                # first moment from which the estimate stays within 10 % until the cube ends
                k = (
                    inside[off[-1] + 1]
                    if off.size and off[-1] + 1 < inside.size
                    else (inside[0] if not off.size else None)
                )
                entered = s[inside[0], 0] if c["from_m"] > 0 else np.nan
                convs.append(float(s[k, 0] - entered) if k is not None else np.inf)
        c["estimate_mean_n_per_m"] = float(np.mean(means))
        c["estimate_std_n_per_m"] = float(np.std(means))
        c["error_pct"] = 100.0 * (c["estimate_mean_n_per_m"] / c["model_exact_n_per_m"] - 1.0)
        conv = [v for v in convs if np.isfinite(v)]
        c["convergence_s"] = float(np.mean(conv)) if conv and c["from_m"] > 0 else None
        c["converged_trials"] = len(conv)
    _plot_stiffness(runs, cubes, out / "stiffness.png")
    return {"trials": trials, "backend": backend, "cubes": cubes}


def force_tracking(
    scenario: str, policies: list[str], trials: int, backend: str, path: Path
) -> dict:
    results, traces = {}, {}
    for name in policies:
        runs = [run_episode(scenario, name, seed, backend) for seed in range(trials)]
        traces[name] = runs[0]
        ms = [r["metrics"] for r in runs]
        results[name] = {
            key: {
                "mean": float(np.mean([m[key] for m in ms])),
                "std": float(np.std([m[key] for m in ms])),
            }
            for key in ("rmse_n", "mae_n", "max_overshoot_n", "time_in_band")
        }
        results[name]["unsafe_episodes"] = int(sum(m["unsafe"] for m in ms))
    _plot_forces(traces, path, scenario)
    return {"scenario": scenario, "trials": trials, "backend": backend, "policies": results}


def _plot_stiffness(runs, cubes, path):
    # a Figure without pyplot: no backend switch, nothing left in the caller's process
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7, 3.5))
    ax = fig.subplots()
    for i, r in enumerate(runs):
        s = r["steps"]
        ax.plot(
            1e3 * s[:, 1],
            s[:, 3],
            color="tab:red",
            lw=0.8,
            alpha=0.5,
            label=f"raw RLS estimate ({len(runs)} trials)" if i == 0 else None,
        )
    s = runs[0]["steps"]
    ax.plot(
        1e3 * s[:, 1],
        s[:, 4],
        color="tab:green",
        lw=1.2,
        label="K_hat used by the controller (trial 1)",
    )
    ax.plot(1e3 * s[:, 1], s[:, 2], color="tab:blue", lw=1.5, label="model exact")
    for c in cubes:
        ax.hlines(
            c["ground_truth_ls_n_per_m"],
            1e3 * c["from_m"],
            1e3 * c["to_m"],
            colors="k",
            linestyles="--",
            lw=1,
            label="cyclic-indentation LS" if c is cubes[0] else None,
        )
    ax.set_ylim(0, 1.6 * max(c["model_exact_n_per_m"] for c in cubes))
    ax.set_xlabel("distance along the path (mm)")
    ax.set_ylabel("probe stiffness (N/m)")
    ax.set_title("Stiffness validation on the static cube slider (paper Fig. 7)", fontsize=9)
    ax.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def _plot_forces(traces, path, scenario):
    # a Figure without pyplot: no backend switch, nothing left in the caller's process
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7, 3.5))
    ax = fig.subplots()
    for name, r in traces.items():
        t = r["dt"] * np.arange(1, r["force"].size + 1)
        ax.plot(t, r["force"], lw=0.8, label=name)
    ax.axhline(5.0, color="k", lw=0.8, ls="--", label="F_d")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("true normal force (N)")
    ax.set_title(f"Force tracking on {scenario}", fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def _pm(d: dict, key: str, fmt: str = "{:.2f}") -> str:
    return f"{fmt.format(d[key]['mean'])} ± {fmt.format(d[key]['std'])}"


def summary_markdown(summary: dict) -> str:
    v = summary["stiffness_validation"]
    lines = [
        f"Simulated with `softcontact-repro` (backend `{v['backend']}`, {v['trials']} trials, "
        f"seeds 0–{v['trials'] - 1}); every number below is in `results/paper/summary.json`.",
        "",
        "**1. Stiffness validation** (static cubes, `adaptive_rls`; probe stiffness, N/m; the "
        "estimate is the RLS output plus the probe's known inertia `m (2 pi f)^2`)",
        "",
        "| cube | cyclic-indentation LS | model exact | estimate (mean ± std) | error | convergence after the edge |",
        "|---|---|---|---|---|---|",
    ]
    for c in v["cubes"]:
        if c["from_m"] <= 0:
            conv = "(first cube)"
        elif c["convergence_s"] is None:
            conv = f"not within 10 % by the end (0/{v['trials']})"
        else:
            conv = f"{c['convergence_s']:.2f} s ({c['converged_trials']}/{v['trials']} trials)"
        lines.append(
            f"| {c['name']} | {c['ground_truth_ls_n_per_m']:.0f} | {c['model_exact_n_per_m']:.0f} | "
            f"{c['estimate_mean_n_per_m']:.0f} ± {c['estimate_std_n_per_m']:.0f} | "
            f"{c['error_pct']:+.1f} % | {conv} |"
        )
    for key, title in (
        ("force_static", "2. Force tracking on the static slider"),
        ("force_pulsating", "3. Force tracking on the pulsating membrane (0.5 Hz)"),
    ):
        f = summary[key]
        lines += [
            "",
            f"**{title}** (F_d = 5 N; true force; RMSE from 1 s after first contact)",
            "",
            "| policy | RMSE (N) | MAE (N) | max overshoot (N) | time within ±10 % | unsafe |",
            "|---|---|---|---|---|---|",
        ]
        for name, m in f["policies"].items():
            lines.append(
                f"| `{name}` | {_pm(m, 'rmse_n')} | {_pm(m, 'mae_n')} | "
                f"{_pm(m, 'max_overshoot_n')} | {_pm(m, 'time_in_band')} | "
                f"{m['unsafe_episodes']}/{f['trials']} |"
            )
    s = summary["stability"]
    lines += [
        "",
        "**4. Stability** (python-control, Padé-2 delay "
        f"{s['model']['delay_s']} s, ω = {s['model']['omega_rad_s']:.0f} rad/s, "
        f"ζ = {s['model']['zeta']})",
        "",
        f"Critically damped PI for `K_hat = K`: K_P = {s['gains']['kp']:.3g}, "
        f"K_I = {s['gains']['ki_per_s']:.3g} 1/s (step rise time {s['step_rise_time_s']:.2f} s). "
        f"The loop is unstable for `K_hat / K < {s['critical_ratio']:.3f}`, i.e. once the true "
        f"stiffness exceeds the estimate by {1 / s['critical_ratio']:.1f}×; over-estimation is "
        "always stable (it only slows the loop).",
        "",
    ]
    return "\n".join(lines)


#: the page whose repro block ``--update-docs`` rewrites
DOCS_PAGE = Path("docs") / "paper.md"


def update_docs(page: Path, block: str) -> None:
    """Write ``block`` between the page's repro markers."""
    write_marked_block(page, "<!-- repro:begin -->", "<!-- repro:end -->", block)


def main(argv: list[str] | None = None) -> int:
    from softcontact_env.tools.helptext import parser_for

    parser = parser_for("softcontact-repro", __doc__)
    parser.add_argument("--out", default="results/paper")
    parser.add_argument("--backend", default="pybullet", choices=["pybullet", "reduced"])
    parser.add_argument("--trials", type=int, default=5)
    parser.add_argument(
        "--quick",
        action="store_true",
        help="reduced backend, 2 trials: a fast check that everything runs",
    )
    parser.add_argument(
        "--update-docs",
        action="store_true",
        help=f"write the tables into {DOCS_PAGE} between the repro markers",
    )
    # the earlier name of --update-docs (the tables were in README.md)
    parser.add_argument(
        "--update-readme", dest="update_docs", action="store_true", help=argparse.SUPPRESS
    )
    args = parser.parse_args(argv)
    if args.trials < 1:
        print(f"softcontact-repro: --trials={args.trials}: must be >= 1", file=sys.stderr)
        return 2
    if args.quick:
        args.backend, args.trials = "reduced", min(args.trials, 2)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    summary = {
        "command": " ".join(["softcontact-repro", *(argv if argv is not None else sys.argv[1:])])
    }
    print(f"[1/4] stiffness validation ({args.trials} trials, {args.backend})", flush=True)
    summary["stiffness_validation"] = stiffness_validation(args.trials, args.backend, out)
    print("[2/4] force tracking, static slider", flush=True)
    summary["force_static"] = force_tracking(
        "static_cubes",
        ["fixed", "adaptive_rls"],
        args.trials,
        args.backend,
        out / "force_static.png",
    )
    print("[3/4] force tracking, pulsating membrane", flush=True)
    summary["force_pulsating"] = force_tracking(
        "pulsating_membrane",
        ["fixed", "adaptive_rls", "adaptive_rls_ff"],
        args.trials,
        args.backend,
        out / "force_pulsating.png",
    )
    print("[4/4] stability analysis", flush=True)
    model = LoopModel.from_scenario(load_scenario("static_cubes"))
    stab = analysis(model)
    bode_figure(
        stab["gains"]["kp"],
        stab["gains"]["ki_per_s"],
        (0.5 * stab["critical_ratio"], 1.0, 4.0),
        model,
        out / "bode.png",
    )
    summary["stability"] = stab
    summary["seconds"] = time.perf_counter() - t0
    write_text_atomic(out / "summary.json", json.dumps(summary, indent=2))
    md = summary_markdown(summary)
    write_text_atomic(out / "summary.md", md + "\n")
    print(md)
    if args.update_docs:
        # docs/paper.md shows the figures: keep a copy next to it in docs/paper/
        docs = Path("docs") / "paper"
        docs.mkdir(parents=True, exist_ok=True)
        for name in ("stiffness.png", "force_static.png", "force_pulsating.png", "bode.png"):
            shutil.copyfile(out / name, docs / name)
        update_docs(DOCS_PAGE, md)
    print(f"wrote {out}/ in {summary['seconds']:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
