"""How fast and how well each estimator follows the probe's true stiffness on recorded
channels (the bench's default mode): the metrics of one estimate (:func:`evaluate`) against
the least-squares bound (:func:`least_squares_bound`), their medians over trials and
conditions (:func:`bench`), the table (:func:`markdown`) and the figure (:func:`figure`)."""

from __future__ import annotations

import numpy as np

from baselines.studies.estimator_bench.records import (
    ESTIMATOR_SET,
    _edges,
    record_episode,
    run_estimator,
)

__all__ = [
    "MEMORY_S",
    "CONDITIONS",
    "least_squares_bound",
    "evaluate",
    "bench",
    "markdown",
    "figure",
]

#: each estimator's memory, s: the data its estimate rests on, where the bound is evaluated
#: (rls: the default preset's g J sets ~0.1 s; rls_exp: 1 / (1 - lambda) = 200 ticks; kf: its
#: q / r balance, ~0.2 s; lockin: its window, 8 periods of 20 Hz)
MEMORY_S = {"rls": 0.1, "rls_exp": 0.2, "kf": 0.2, "lockin": 0.4, "batch": 0.5}
CONDITIONS = {
    "nominal": {},
    "noise x3": {"sensor.noise_std_n": 0.03},
    "amplitude / 2": {"probe.amplitude_m": 0.025e-3},
}


def least_squares_bound(sigma_n: float, k_n_per_m: float, amplitude_m: float, n: int) -> float:
    """Relative spread bound of a stiffness fitted to ``n`` samples of a sinusoidal
    displacement of amplitude ``amplitude_m`` under white force noise ``sigma_n``:
    ``sigma / (K A sqrt(n / 2))`` (least squares is efficient here: the Cramer-Rao bound)."""
    return float(sigma_n / (k_n_per_m * amplitude_m * np.sqrt(n / 2.0)))


def evaluate(k_hat: np.ndarray, rec: dict, memory_s: float = 0.2) -> dict[str, float]:
    """The bench's metrics of one estimate on one record (see the module docstring);
    ``memory_s``: the data the estimate rests on, for the bound."""
    dt, k, contact = rec["dt"], rec["k_true"], rec["in_contact"]
    rel = k_hat / np.where(k > 0, k, np.nan) - 1.0
    edges = _edges(k, contact)
    hold = int(round(0.2 / dt))
    t5, edge_err = [], []
    for e in edges:
        stop = min(e + int(round(1.5 / dt)), k.size)
        inside = np.abs(rel[e:stop]) <= 0.05
        t = np.nan
        for j in range(0, stop - e - hold):
            if inside[j : j + hold].all():
                t = j * dt
                break
        t5.append(t)
        a, b = e + int(round(0.3 / dt)), e + int(round(0.5 / dt))
        if b <= k.size:
            edge_err.append(abs(np.median(k_hat[a:b]) / np.median(k[a:b]) - 1.0))
    # the flats: between edges (or contact start/end), from 0.6 s after the edge to 0.1 s before the next
    first = int(np.argmax(contact)) + int(round(0.6 / dt))
    bounds = [first] + [e + int(round(0.6 / dt)) for e in edges]
    ends = [e - int(round(0.1 / dt)) for e in edges] + [k.size]
    flat_err, flat_spread, flat_k = [], [], []
    for a, b in zip(bounds, ends, strict=True):
        if b - a > int(round(0.2 / dt)):
            r = rel[a:b]
            flat_err.append(float(np.median(np.abs(r))))
            flat_spread.append(float(np.std(k_hat[a:b]) / np.mean(k[a:b])))
            flat_k.append(float(np.mean(k[a:b])))
    med_t5 = float(np.nanmedian(t5)) if np.any(np.isfinite(t5)) else float("nan")
    out = {
        "t_5pct_s": med_t5,
        "edges_converged": int(np.sum(np.isfinite(t5))),
        "edges": int(len(edges)),
        "edge_err": float(max(edge_err)) if edge_err else float("nan"),
        "flat_err": float(max(flat_err)) if flat_err else float("nan"),
        "flat_spread": float(max(flat_spread)) if flat_spread else float("nan"),
        "moving_err": float(np.nanmedian(np.abs(rel[contact]))) if contact.any() else float("nan"),
    }
    if flat_k and rec["amplitude"] > 0 and rec["sigma"] > 0:
        # on the softest cube, over the estimator's memory: sigma / (K A sqrt(N / 2))
        soft = int(np.argmin(flat_k))
        n = int(round(memory_s / dt))
        out["bound"] = least_squares_bound(rec["sigma"], flat_k[soft], rec["amplitude"], n)
        out["efficiency"] = (
            out["bound"] / flat_spread[soft] if flat_spread[soft] > 0 else float("nan")
        )
        # the data the bound needs for 5 % at one sigma on the softest cube: N = 2 (sigma / (0.05 K A))^2
        out["bound_time_s"] = (
            2.0 * (rec["sigma"] / (0.05 * flat_k[soft] * rec["amplitude"])) ** 2 * dt
        )
    else:
        out["bound"] = out["efficiency"] = out["bound_time_s"] = float("nan")
    return out


def bench(
    backends: tuple[str, ...] = ("reduced", "pybullet"),
    trials: int = 5,
    estimators: tuple[str, ...] = ESTIMATOR_SET,
    conditions: dict[str, dict] | None = None,
    duration_s: float | None = None,
) -> list[dict]:
    """Rows of (backend, condition, scenario, estimator, source) with the metrics, medians
    over ``trials`` seeds (``edges_converged`` summed)."""
    conditions = CONDITIONS if conditions is None else conditions
    rows = []
    for backend in backends:
        for cname, cov in conditions.items():
            for scenario in ("static_cubes", "pulsating_membrane"):
                ov = dict(cov)
                if duration_s is not None:
                    ov["task.duration_s"] = duration_s
                recs = [record_episode(scenario, backend, s, ov) for s in range(trials)]
                sources = ("obs", "record") if cname == "nominal" else ("obs",)
                for name in estimators:
                    for source in sources:
                        mem = MEMORY_S.get(name, 0.2)
                        ms = [evaluate(run_estimator(name, r, source), r, mem) for r in recs]
                        row = {
                            "backend": backend,
                            "condition": cname,
                            "scenario": scenario,
                            "estimator": name,
                            "source": source,
                            "trials": trials,
                        }
                        for key in ms[0]:
                            vals = np.array([m[key] for m in ms], dtype=float)
                            if key in ("edges_converged", "edges"):
                                row[key] = int(np.nansum(vals))
                            elif key in ("edge_err", "flat_err"):
                                row[f"{key}_max"] = (
                                    float(np.nanmax(vals))
                                    if np.isfinite(vals).any()
                                    else float("nan")
                                )
                                row[key] = (
                                    float(np.nanmedian(vals))
                                    if np.isfinite(vals).any()
                                    else float("nan")
                                )
                            else:
                                row[key] = (
                                    float(np.nanmedian(vals))
                                    if np.isfinite(vals).any()
                                    else float("nan")
                                )
                        rows.append(row)
    return rows


def markdown(rows: list[dict]) -> str:
    """The sharp-edge table (static_cubes) and the moving-surface column, per backend."""

    def pct(v):
        return "–" if not np.isfinite(v) else f"{100 * v:.1f} %"

    def sec(v):
        return "–" if not np.isfinite(v) else f"{v:.2f} s"

    lines = [
        "| backend | condition | estimator | input | re-converged (5 %) | edges | K_hat 0.3-0.5 s after edge (median / worst trial) | flat error (worst cube) | flat spread | bound | efficiency | pulsating_membrane median error |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    moving = {
        (r["backend"], r["condition"], r["estimator"], r["source"]): r["moving_err"]
        for r in rows
        if r["scenario"] == "pulsating_membrane"
    }
    for r in rows:
        if r["scenario"] != "static_cubes":
            continue
        key = (r["backend"], r["condition"], r["estimator"], r["source"])
        eff = "–" if not np.isfinite(r["efficiency"]) else f"{r['efficiency']:.2f}"
        lines.append(
            f"| {r['backend']} | {r['condition']} | `{r['estimator']}` | {r['source']} | "
            f"{sec(r['t_5pct_s'])} | {r['edges_converged']}/{r['edges']} | "
            f"{pct(r['edge_err'])} / {pct(r['edge_err_max'])} | "
            f"{pct(r['flat_err'])} | {pct(r['flat_spread'])} | {pct(r['bound'])} | {eff} | "
            f"{pct(moving.get(key, float('nan')))} |"
        )
    return "\n".join(lines)


def figure(rec: dict, estimators: tuple[str, ...], path: str) -> None:
    """True probe stiffness and every estimator's ``K_hat`` along one static_cubes record."""
    from matplotlib.figure import Figure

    from softcontact_env.tools.io import atomic_output

    fig = Figure(figsize=(9, 3.6))
    ax = fig.add_subplot()
    t = np.arange(rec["k_true"].size) * rec["dt"]
    for name in estimators:
        ax.plot(t, run_estimator(name, rec), lw=0.8, label=name)
    ax.plot(t, rec["k_true"], "k", lw=1.2, label="true (probe)")
    top = 2.0 * float(np.max(rec["k_true"]))
    ax.set_ylim(0, top)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("probe stiffness (N/m)")
    ax.set_title("static_cubes: the estimators on the same record (fixed gains)", fontsize=9)
    ax.legend(fontsize=7, ncol=3, loc="upper left")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    with atomic_output(path) as tmp:
        fig.savefig(tmp, dpi=110)
