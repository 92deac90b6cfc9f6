"""The leaderboard's aggregation and report: the summary per policy, scenario and backend
(mean, spread, 95 % interval), the ranking by normalised score, ``LEADERBOARD.md`` and the
figures. The episodes are :mod:`leaderboard.episodes`'."""

from __future__ import annotations

import csv
import io
from pathlib import Path

import numpy as np
from scipy import stats

from leaderboard.episodes import METRICS, POLICY_METRICS, run_episode
from leaderboard.score import REFERENCE, agent_run, aggregate_scores, iqm_score
from leaderboard.suite import (
    BenchmarkConfig,
    EpisodeTask,
    load_split,
)
from leaderboard.training import read_train_json
from softcontact_env.tools.io import atomic_output, code_span

__all__ = [
    "MIN_TRAINING_SEEDS",
    "aggregate",
    "ranking",
    "robustness",
    "robustness_lines",
    "markdown",
    "figure",
    "score_figure",
    "trace_figure",
    "learning_curve_figure",
    "read_evaluations",
]


#: training seeds a learned entry needs for its intervals to count: with fewer, the table
#: marks them (a bootstrap over 2 or 3 runs says little about another set of runs)
MIN_TRAINING_SEEDS = 5


# -- aggregation --------------------------------------------------------------------------
def _entry(policy: str) -> str:
    """Agents are reported per algorithm, over their training seeds."""
    return agent_run(policy)[0]


def _ci95(values: np.ndarray) -> float:
    """Half-width of the 95 % t-interval of the mean (0 for one value)."""
    n = values.size
    if n < 2:
        return 0.0
    return float(stats.t.ppf(0.975, n - 1) * values.std(ddof=1) / np.sqrt(n))


def aggregate(rows: list[dict]) -> list[dict]:
    """Mean, standard deviation and 95 % interval of each metric per (entry, scenario,
    backend), with the number of episodes and of unsafe ones. Unsafe episodes end early; their
    force metrics still count (over the time they lasted) and ``unsafe`` says how many.

    The :data:`~leaderboard.episodes.POLICY_METRICS` some row carries are aggregated too
    (NaN where no row of the group has one), over their finite values, and ``<metric>_inf``
    counts the infinite ones (``map_edge_error_mm``: a map with fewer edges than the
    tissue); without such rows the summary has the columns it always had."""
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        groups.setdefault((_entry(r["policy"]), r["scenario"], r["backend"]), []).append(r)
    extra = [m for m in POLICY_METRICS if any(m in r for r in rows)]
    out = []
    for (entry, scenario, backend), rs in groups.items():
        g = {
            "policy": entry,
            "kind": rs[0]["kind"],
            "scenario": scenario,
            "backend": backend,
            "episodes": len(rs),
            "unsafe": int(sum(_truthy(r["unsafe"]) for r in rs)),
        }
        for m in METRICS:
            v = np.array([float(r[m]) for r in rs], dtype=float)
            v = v[np.isfinite(v)]
            g[f"{m}_mean"] = float(v.mean()) if v.size else float("nan")
            g[f"{m}_std"] = float(v.std(ddof=1)) if v.size > 1 else 0.0
            g[f"{m}_ci95"] = _ci95(v)
        for m in extra:
            v = np.array([float(r.get(m, np.nan)) for r in rs], dtype=float)
            g[f"{m}_inf"] = int(np.isinf(v).sum())
            v = v[np.isfinite(v)]
            g[f"{m}_mean"] = float(v.mean()) if v.size else float("nan")
            g[f"{m}_std"] = float(v.std(ddof=1)) if v.size > 1 else 0.0
            g[f"{m}_ci95"] = _ci95(v)
        out.append(g)
    return out


def _truthy(v) -> bool:
    return v is True or str(v).lower() in ("true", "1")


def ranking(
    summary: list[dict],
    backend: str,
    scenarios: list[str],
    rows: list[dict] | None = None,
    stress: list[str] = (),
) -> list[dict]:
    """Entries of one backend ranked by unsafe episodes (fewer first), then by the aggregate
    normalised score (higher first; :mod:`leaderboard.score`, from the episode ``rows``), or
    by the mean force RMSE over the scenarios without rows. Unsafe episodes of the
    ``stress`` scenarios are counted apart (``stress_unsafe``). Privileged entries are listed,
    not ranked."""
    by: dict[str, dict] = {}
    for g in summary:
        if g["backend"] != backend:
            continue
        e = by.setdefault(
            g["policy"],
            {
                "policy": g["policy"],
                "kind": g["kind"],
                "unsafe": 0,
                "episodes": 0,
                "stress_unsafe": 0,
                "stress_episodes": 0,
                "rmse": {},
            },
        )
        if g["scenario"] in stress:
            e["stress_unsafe"] += g["unsafe"]
            e["stress_episodes"] += g["episodes"]
            continue
        if g["scenario"] not in scenarios:
            continue
        e["unsafe"] += g["unsafe"]
        e["episodes"] += g["episodes"]
        e["rmse"][g["scenario"]] = (g["rmse_n_mean"], g["rmse_n_ci95"])
    table = []
    for e in by.values():
        vals = [e["rmse"][s][0] for s in scenarios if s in e["rmse"]]
        e["mean_rmse_n"] = float(np.mean(vals)) if vals else float("nan")
        table.append(e)
    if rows is not None:
        scored = [dict(r, entry=_entry(r["policy"])) for r in rows if r["backend"] == backend]
        agg = aggregate_scores(scored, backend, scenarios, [e["policy"] for e in table])
        for e in table:
            e["score"] = agg[e["policy"]]

    def key(e):
        s = e.get("score", {}).get("iqm", float("nan"))
        return (e["unsafe"], -s if np.isfinite(s) else np.inf, e["mean_rmse_n"])

    ranked = sorted((e for e in table if e["kind"] != "privileged"), key=key)
    for i, e in enumerate(ranked, 1):
        e["rank"] = i
    return ranked + [e for e in table if e["kind"] == "privileged"]


def robustness(
    rows: list[dict], backend: str, splits: dict[str, list[str]], entries: list[str]
) -> dict:
    """The robustness table of one backend: each split's score per entry and its drop from
    the entry's nominal score.

    A split's score is the ranking's (:func:`leaderboard.score.iqm_score`: the IQM over runs,
    the benchmark's ``score_low`` = 0 and clairvoyant = 100 from the split's own episodes, as
    the rows' ``score`` holds them) on its episodes,
    ``<scenario>@<split>``. The nominal is the same score on the split's scenarios' nominal
    episodes of the seeds the splits run here, so both see the same tissues (the splits
    share their scenarios and seeds: :class:`~leaderboard.suite.BenchmarkConfig` checks).

    Parameters
    ----------
    rows : list of dict
        Episode rows with ``policy``, ``kind``, ``scenario``, ``backend``, ``seed``,
        ``score`` and ``unsafe``: the nominal ones and the splits'.
    backend : str
    splits : dict of str to list of str
        Split name -> the scenarios it runs (``BenchmarkConfig.robustness_splits``).
    entries : list of str
        The entries, in the table's order (e.g. the ranking's); those without rows on
        ``backend`` are left out.

    Returns
    -------
    dict
        ``splits`` (the names with episodes on ``backend``), ``scenarios`` and ``seeds`` (the
        nominal's) and ``entries``: per entry its ``policy``, ``kind``, ``nominal`` score and
        ``splits``, per split its ``score``, ``drop`` (nominal - score, points: > 0 is worse
        under the split), ``unsafe`` and ``episodes``. Empty lists without split episodes.
    """
    scored = [dict(r, entry=_entry(r["policy"])) for r in rows if r["backend"] == backend]
    labels = {name: [f"{s}@{name}" for s in scenarios] for name, scenarios in splits.items()}
    ran = {name: [r for r in scored if r["scenario"] in labels[name]] for name in splits}
    ran = {name: rs for name, rs in ran.items() if rs}
    seeds = sorted({int(r["seed"]) for rs in ran.values() for r in rs})
    scenarios = list(dict.fromkeys(s for name in ran for s in splits[name]))
    nominal = [r for r in scored if r["scenario"] in scenarios and int(r["seed"]) in seeds]
    table = []
    for e in entries:
        kinds = [r["kind"] for r in scored if r["entry"] == e]
        if not (kinds and ran):
            continue
        nom = iqm_score(nominal, e, backend, scenarios)
        cells = {}
        for name, rs in ran.items():
            score = iqm_score(rs, e, backend, labels[name])
            own = [r for r in rs if r["entry"] == e]
            cells[name] = {
                "score": score,
                "drop": nom - score,
                "unsafe": int(sum(_truthy(r["unsafe"]) for r in own)),
                "episodes": len(own),
            }
        table.append({"policy": e, "kind": kinds[0], "nominal": nom, "splits": cells})
    return {"splits": list(ran), "scenarios": scenarios, "seeds": seeds, "entries": table}


def _low_short(low: str, code: bool = False) -> str:
    """The score's 0 in a few words: "fixed gains" for ``fixed`` (the default), else the
    entry's name (in backticks with ``code``, for Markdown)."""
    if low == "fixed":
        return "fixed gains"
    return f"`{low}`" if code else low


def _low_phrase(low: str) -> str:
    """What the score's 0 is, in the leaderboard's first paragraph."""
    if low == "fixed":
        return "the paper's fixed-gain controller"
    if low == REFERENCE:
        return f"the paper's adaptive controller (`{low}`)"
    return f"`{low}`"


def _points(v: float) -> str:
    """A score or drop in whole points ("–" if not finite, never "-0")."""
    if not np.isfinite(v):
        return "–"
    text = f"{v:.0f}"
    return "0" if text == "-0" else text


def _setting(value) -> str:
    """A scenario override's value as its YAML would write it (lists in flow style)."""
    if isinstance(value, list | tuple):
        return "[" + ", ".join(map(str, value)) + "]"
    return str(value)


def _overrides_lines(cfg: BenchmarkConfig) -> list[str]:
    """What the benchmark's ``scenario_overrides`` move on every episode (nothing without
    any), and what the two-pass protocol (``task.passes: 2``) scores."""
    ov = cfg.scenario_overrides
    if not ov:
        return []
    moved = ", ".join(code_span(f"{k}: {_setting(v)}") for k, v in ov.items())
    text = f"**Scenario overrides** on every episode: {moved}."
    if ov.get("task.passes") == 2:
        text += (
            " The two-pass protocol (`docs/two_pass.md`): pass 1 slides along the path and "
            "back, unscored but under the safety limits (an unsafe pass 1 ends the episode, "
            "unsafe, with no pass 2: its RMSE is F_d's, as an episode that never touches); "
            "every metric and the score are pass 2's, from its first tick."
        )
    if cfg.score_low != "fixed":
        text += (
            f" The score's 0 is `{cfg.score_low}` here (the benchmark's `score_low`; "
            "the default is fixed gains)."
        )
    return [text, ""]


def robustness_lines(cfg: BenchmarkConfig, tables: dict[str, dict]) -> list[str]:
    """LEADERBOARD.md's ``Robustness`` section: what each split moves, then per backend the
    table of :func:`robustness` (``tables``: backend -> its table); nothing without split
    episodes."""
    tables = {b: t for b, t in tables.items() if t["entries"]}
    if not tables:
        return []
    lines = [
        "## Robustness",
        "",
        "Held-out splits (the benchmark's `robustness`; the shipped ones are "
        "`configs/benchmark/robustness/<split>.yaml`, with their sources), each a scenario "
        "with some settings moved from the nominal, run by every policy and agent:",
        "",
    ]
    for entry in cfg.robustness:
        split = load_split(entry)
        moved = ", ".join(
            code_span(f"{k}: {_setting(v)}") for k, v in split.scenario_overrides.items()
        )
        lines.append(f"- `{split.name}` ({', '.join(split.scenario_labels)}): {moved or 'none'}")
    lines += [
        "",
        f"Each cell is the split's score (as above: 0 {_low_short(cfg.score_low, True)}, 100 "
        "`clairvoyant`, both from "
        "the split's own episodes; the IQM over the entry's runs, without an interval) and, in "
        "parentheses, its **drop** from the nominal, `nominal - split` in points (> 0: worse "
        "under the split). The nominal is the entry's score on the nominal episodes of the "
        "same scenarios and seeds, so both see the same tissues. Fewer seeds than the "
        "nominal tables: read a drop of a few points as noise. Unsafe episodes on a split are "
        "added to its cell when there are any.",
        "",
    ]
    for backend, table in tables.items():
        seeds = table["seeds"]
        span = f"{seeds[0]}" if len(seeds) == 1 else f"{seeds[0]}-{seeds[-1]}"
        lines += [
            f"Robustness on `{backend}` ({', '.join(table['scenarios'])}, {len(seeds)} "
            f"episode seed{'s' if len(seeds) != 1 else ''} per split: {span}):",
            "",
            "| policy | kind | nominal | " + " | ".join(f"`{n}`" for n in table["splits"]) + " |",
            "|" + "---|" * (3 + len(table["splits"])),
        ]
        for e in table["entries"]:
            cells = []
            for name in table["splits"]:
                c = e["splits"][name]
                cell = f"{_points(c['score'])} ({_points(c['drop'])})"
                if c["unsafe"]:
                    cell += f", unsafe {c['unsafe']}/{c['episodes']}"
                cells.append(cell)
            lines.append(
                f"| `{e['policy']}` | {e['kind']} | {_points(e['nominal'])} | "
                + " | ".join(cells)
                + " |"
            )
        lines.append("")
    return lines


def _budget_lines(agents: list[dict]) -> list[str]:
    """Each agent kind's budget: its training seeds, env steps per seed, and the CPU-hours of
    all its seeds' training (one torch thread per run: wall time = CPU time)."""
    from leaderboard.score import agent_run

    kinds: dict[str, list[dict]] = {}
    for a in agents:
        kinds.setdefault(agent_run(a["name"])[0], []).append(a)
    lines = [
        "Budgets per agent kind (each run on one CPU thread: its wall time is its CPU time):",
        "",
        "| agent | training seeds | env steps per seed | CPU-hours, all seeds |",
        "|---|---|---|---|",
    ]
    for kind, runs in kinds.items():
        steps = sorted({int(r["timesteps"]) for r in runs})
        cpu_h = sum(float(r["seconds"]) for r in runs) / 3600.0
        lines.append(f"| `{kind}` | {len(runs)} | {', '.join(map(str, steps))} | {cpu_h:.2f} |")
    return [*lines, ""]


def randomization_lines(ranks: dict[str, list[dict]]) -> list[str]:
    """The sim-to-sim question of domain randomisation, answered from the rankings: every
    agent ``X_dr`` beside its ``X`` (the same algorithm and budget trained without it), score
    and unsafe episodes per backend. The agents train on the reduced backend only, so the
    PyBullet arm is a transfer target neither has seen."""
    pairs = []
    for entries in ranks.values():
        names = {e["policy"] for e in entries}
        pairs += [(n[:-3], n) for n in sorted(names) if n.endswith("_dr") and n[:-3] in names]
    pairs = sorted(set(pairs))
    if not pairs:
        return []

    def cell(e: dict) -> str:
        score = _score_cell(e) if "score" in e else f"{e['mean_rmse_n']:.2f} N"
        stress = (
            f", stress unsafe {e['stress_unsafe']}/{e['stress_episodes']}"
            if e["stress_episodes"]
            else ""
        )
        return f"{score}, unsafe {e['unsafe']}/{e['episodes']}{stress}"

    lines = [
        "## Domain randomisation (sim-to-sim)",
        "",
        "Agents trained on the reduced backend with scenario overrides drawn from ranges "
        "(`domain_randomization` in `configs/training/agents.yaml`: sensor noise and bias, "
        "loop delay, robot bandwidth and damping, probe amplitude; drawn at every training "
        "reset, or once per group of rows of the batched backend with "
        "`domain_randomization_groups`) beside the same agent trained without; the PyBullet "
        "arm is unseen by both. Score [95 % interval]:",
        "",
        "| agent | " + " | ".join(f"`{b}`" for b in ranks) + " |",
        "|---|" + "---|" * len(ranks),
    ]
    for base, dr in pairs:
        for name in (base, dr):
            cells = []
            for entries in ranks.values():
                e = next((x for x in entries if x["policy"] == name), None)
                cells.append(cell(e) if e else "–")
            lines.append(f"| `{name}` | " + " | ".join(cells) + " |")
    lines.append("")
    return lines


# -- writing --------------------------------------------------------------------------------
def _csv_text(rows: list[dict], columns) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(columns), lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({c: _fmt_cell(r.get(c, "")) for c in columns})
    return buf.getvalue()


def _fmt_cell(v):
    return f"{v:.6g}" if isinstance(v, float) else v


def _pm(mean: float, ci: float) -> str:
    return "–" if not np.isfinite(mean) else f"{mean:.2f} ± {ci:.2f}"


def _finite_mean(values) -> float:
    """Mean of the finite values (NaN, without a warning, if there are none)."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    return float(v.mean()) if v.size else float("nan")


def _few_seeds(e: dict) -> bool:
    """True if ``e``'s runs are training seeds and fewer than :data:`MIN_TRAINING_SEEDS`."""
    sc = e.get("score", {})
    return sc.get("runs_are") == "training seeds" and sc.get("runs", 0) < MIN_TRAINING_SEEDS


#: the mark of an interval over fewer than MIN_TRAINING_SEEDS training seeds
FEW_SEEDS = "‡"


def _score_cell(e: dict) -> str:
    sc = e.get("score", {})
    if not np.isfinite(sc.get("iqm", float("nan"))):
        return "–"
    mark = f" {FEW_SEEDS}" if _few_seeds(e) else ""
    return f"{_points(sc['iqm'])} [{_points(sc['iqm_low'])}, {_points(sc['iqm_high'])}]{mark}"


def _p_cell(e: dict) -> str:
    sc = e.get("score", {})
    if not np.isfinite(sc.get("p_improve", float("nan"))):
        return "–"
    mark = f" {FEW_SEEDS}" if _few_seeds(e) else ""
    return f"{sc['p_improve']:.2f} [{sc['p_low']:.2f}, {sc['p_high']:.2f}]{mark}"


def _runs_cell(e: dict) -> str:
    """How many runs per scenario the entry's intervals resample, and what they are."""
    sc = e.get("score", {})
    if "runs" not in sc:
        return "–"
    n, what = sc["runs"], sc["runs_are"]
    if what == "training seeds":
        return f"{n} training seed{'s' if n != 1 else ''}"
    return f"{n} episode{'s' if n != 1 else ''}"


#: the markers of the README's generated leaderboard rows (:func:`readme_rows`)
README_BEGIN = "<!-- leaderboard:begin -->"
README_END = "<!-- leaderboard:end -->"


#: the secondary table's columns of a policy's stiffness map (its ``episode_metrics()``), in
#: order, with their headers
_MAP_HEADS = {
    "map_median_error": "map median \\|K_map/K − 1\\|",
    "map_edge_error_mm": "map edge error (mm)",
    "map_calibration": "map calibration (95 % band)",
}
_MAP_TEXT = (
    "; and for the entries that fit a stiffness map in pass 1 (`mapped_ff`), the map's median "
    "|K_map/K − 1| along the path, the mean distance (mm) from each true edge of the tissue's "
    "patches to the map's edge matched to it (over the episodes whose map found at least as "
    "many edges as there are; the others are counted in brackets) and its calibration, the "
    "share of the true stiffness inside its 95 % band (– for an entry without a map)"
)


def _map_columns(groups: list[dict]) -> list[str]:
    """The map columns (:data:`_MAP_HEADS`) some summary group of ``groups`` has a value of
    (a finite mean, or an infinite episode): none for a benchmark without a map."""
    return [
        m
        for m in _MAP_HEADS
        if any(np.isfinite(g.get(f"{m}_mean", np.nan)) or g.get(f"{m}_inf", 0) for g in groups)
    ]


def _map_cell(groups: list[dict], metric: str) -> str:
    """One entry's map column over its summary ``groups`` (one per scenario): the mean over
    scenarios of the finite per-scenario means, "–" if none; the edge error with the episodes
    whose map found too few edges (its ``_inf`` count) in brackets."""
    v = _finite_mean([g.get(f"{metric}_mean", np.nan) for g in groups])
    if metric == "map_edge_error_mm":
        text = "–" if not np.isfinite(v) else f"{v:.2f}"
        missed = sum(int(g.get(f"{metric}_inf", 0)) for g in groups)
        if missed:
            episodes = sum(int(g["episodes"]) for g in groups)
            text += f" ({missed} of {episodes} found too few edges)"
        return text
    if not np.isfinite(v):
        return "–"
    return f"{100 * v:.1f} %" if metric == "map_median_error" else f"{100 * v:.0f} %"


def readme_rows(ranks: dict[str, list[dict]], command: str) -> str:
    """The README's short leaderboard: every policy of the ranking (the first backend's
    order; privileged last), its kind, score and mean force RMSE on each backend, the cells
    as LEADERBOARD.md writes them (``softcontact-bench --readme README.md`` puts it between
    :data:`README_BEGIN` and :data:`README_END`)."""
    backends = list(ranks)
    by_backend = {b: {e["policy"]: e for e in ranks[b]} for b in backends}
    order = [e["policy"] for e in ranks[backends[0]]] if backends else []
    for b in backends[1:]:
        order += [p for p in by_backend[b] if p not in order]
    head = ["policy", "kind"]
    head += [f"score, `{b}`" for b in backends] + [f"mean RMSE (N), `{b}`" for b in backends]
    lines = [
        f"Generated by `{command}` from its `summary.json` (the same cells as LEADERBOARD.md).",
        "",
        "| " + " | ".join(head) + " |",
        "|" + "---|" * len(head),
    ]
    for policy in order:
        row = [f"`{policy}`"]
        kind = next(by_backend[b][policy]["kind"] for b in backends if policy in by_backend[b])
        row.append(kind)
        for b in backends:
            e = by_backend[b].get(policy)
            row.append(_score_cell(e) if e else "–")
        for b in backends:
            e = by_backend[b].get(policy)
            row.append(f"{e['mean_rmse_n']:.2f}" if e else "–")
        lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines)


def markdown(
    cfg: BenchmarkConfig,
    summary: list[dict],
    agents: list[dict],
    command: str,
    figure_link: str | None = None,
    digest: str = "",
    ranks: dict[str, list[dict]] | None = None,
    learning_curves: bool = True,
    robustness_tables: dict[str, dict] | None = None,
) -> str:
    """LEADERBOARD.md: the ranking per backend, the secondary metrics, the robustness
    splits, the agents' training; ``figure_link`` is the RMSE figure's path relative to the
    Markdown file (the other figures' links are beside it), ``digest`` the run's settings
    digest, ``ranks`` the rankings per backend (:func:`ranking`; computed from ``summary``
    alone if not given), ``learning_curves`` whether the learning-curve figure was drawn
    (:func:`learning_curve_figure`: not without agents; no link to it if not),
    ``robustness_tables`` the splits' tables per backend (:func:`robustness`; none: no
    Robustness section)."""
    sc = cfg.scenario_labels
    stress = cfg.stress_scenarios
    low = cfg.score_low
    if ranks is None:
        ranks = {b: ranking(summary, b, sc, stress=stress) for b in cfg.backends}
    lines = [
        "# softcontact leaderboard",
        "",
        "<!-- generated by softcontact-bench; do not edit by hand -->",
        "",
        f"Generated by {code_span(command)} (benchmark `{cfg.name}`, settings digest `{digest}`).",
        f"**Score**: per episode `100 (RMSE_{low} - RMSE) / (RMSE_{low} - RMSE_clairvoyant)` on "
        f"the same scenario, backend and seed, so 0 is {_low_phrase(low)} and 100 "
        "the privileged limit (`clairvoyant`: exact knowledge of tissue, motion and path, fed "
        "forward across the loop delay); the table gives its interquartile mean over runs x "
        "scenarios with a 95 % interval from a bootstrap of the runs stratified by scenario, "
        f"and the probability of improvement over `{REFERENCE}` with its interval (rliable, "
        "Agarwal et al. NeurIPS 2021, where a run is an independent training run). "
        "**Runs** (column `runs`, per scenario): a learned agent's run is a training seed, "
        "scored on a scenario by the mean over its episodes, so its interval covers the spread "
        "between training runs on the same episodes, and its P compares each seed's mean with "
        f"`{REFERENCE}`'s mean over those episodes. A reference policy is deterministic: its "
        "runs are its episodes, its interval covers the choice of episode seeds, and its P "
        f"compares its episodes with `{REFERENCE}`'s. {FEW_SEEDS}: fewer than "
        f"{MIN_TRAINING_SEEDS} training seeds, too few runs for the interval to meet the bar. "
        "Force RMSE in N of the true contact force against F_d = 5 N, per 1 kHz tick, from "
        f"first contact + {cfg.settle_s:g} s; mean ± 95 % t-interval over the episodes. Ranked by "
        "unsafe episodes (over-force, contact loss, divergence), then by the score. Episode "
        "seeds: "
        + ", ".join(f"{b} {s.seeds}" for b, s in cfg.backends.items())
        + " per scenario (random_tissue: its held-out test seeds). `oracle` (true stiffness) "
        "and `clairvoyant` are privileged: shown for reference, not ranked.",
        "",
    ]
    lines += _overrides_lines(cfg)
    if stress:
        lines += [
            "**Stress unsafe**: unsafe episodes on the stress setting (`configs/benchmark/"
            f"{Path(str(cfg.stress)).stem}.yaml`: random_tissue's held-out tissues with a faster "
            "heartbeat, deeper respiration and a larger pulsation than anything in training); "
            "not part of the score.",
            "",
        ]
    for backend in cfg.backends:
        rank = ranks[backend]
        lines += [f"## Backend `{backend}`", ""]
        stress_head = " stress unsafe |" if stress else ""
        head = (
            f"| rank | policy | kind | runs | score | P(better than {REFERENCE}) | "
            f"mean RMSE (N) | unsafe |{stress_head} " + " | ".join(sc) + " |"
        )
        lines += [head, "|" + "---|" * (8 + bool(stress) + len(sc))]
        for e in rank:
            cells = [_pm(*e["rmse"].get(s, (float("nan"), 0.0))) for s in sc]
            stress_cell = f" {e['stress_unsafe']}/{e['stress_episodes']} |" if stress else ""
            lines.append(
                f"| {e.get('rank', '†')} | `{e['policy']}` | {e['kind']} | {_runs_cell(e)} | "
                f"{_score_cell(e)} | {_p_cell(e)} | {e['mean_rmse_n']:.2f} | "
                f"{e['unsafe']}/{e['episodes']} |{stress_cell} " + " | ".join(cells) + " |"
            )
        lines.append("")
        few = [e["policy"] for e in rank if _few_seeds(e)]
        if few:
            lines += [
                f"{FEW_SEEDS} " + ", ".join(f"`{p}`" for p in few) + f": fewer than "
                f"{MIN_TRAINING_SEEDS} training seeds, so the interval does not meet the bar; "
                "read the rank as provisional.",
                "",
            ]
        maps = _map_columns([g for g in summary if g["backend"] == backend and g["scenario"] in sc])
        lines += [
            f"Secondary metrics on `{backend}` (mean over scenarios and episodes): time within "
            "±10 % of F_d, max overshoot (N), force ripple above 5 Hz (RMS, N: chatter of the "
            "gain schedule on top of the probe's own 20 Hz ripple), median |K_hat/K − 1| of the "
            "selected stiffness" + (_MAP_TEXT if maps else "") + ".",
            "",
            "| policy | time in band | max overshoot (N) | ripple > 5 Hz (N) | K_hat error |"
            + "".join(f" {_MAP_HEADS[m]} |" for m in maps),
            "|---|---|---|---|---|" + "---|" * len(maps),
        ]
        for e in rank:
            gs = [
                g
                for g in summary
                if g["backend"] == backend and g["policy"] == e["policy"] and g["scenario"] in sc
            ]
            band = _finite_mean([g["time_in_band_mean"] for g in gs])
            over = _finite_mean([g["max_overshoot_n_mean"] for g in gs])
            kerr = [g["k_hat_error_mean"] for g in gs if np.isfinite(g["k_hat_error_mean"])]
            k = f"{100 * np.mean(kerr):.0f} %" if kerr else "–"
            ripple = _finite_mean([g["ripple_n_mean"] for g in gs])
            lines.append(
                f"| `{e['policy']}` | {band:.2f} | {over:.2f} | {ripple:.3f} | {k} |"
                + "".join(f" {_map_cell(gs, m)} |" for m in maps)
            )
        lines.append("")
    lines += robustness_lines(cfg, robustness_tables or {})
    if agents:
        lines += [
            "## Learned agents",
            "",
            "Trained by `softcontact-train` on the batched reduced backend over `random_tissue`'s "
            "train seeds (hyperparameters and budgets: `configs/training/agents.yaml`); "
            "evaluated deterministically. Final evaluation return: the mean return of the "
            "agent's episodes on the fixed validation seeds after training (reduced backend; "
            "the seeds are in the run folder's `train.json`, plain SB3 `evaluate_policy` on them "
            "gives the same number; the periodic evaluations with the leaderboard's RMSE are in "
            "`evaluations.npz` and the learning-curve figure).",
            "",
            "| agent | timesteps | training wall time (s, this machine) | final evaluation return |",
            "|---|---|---|---|",
        ]
        for a in agents:
            lines.append(
                f"| `{a['name']}` | {a['timesteps']} | {a['seconds']:.0f} | "
                f"{a['final_eval_return']:.1f} |"
            )
        lines.append("")
        lines += _budget_lines(agents)
    lines += randomization_lines(ranks)
    lines += [
        "## What this is not",
        "",
        "A simulation benchmark: the tissue is an analytic contact law over a stiffness field "
        "(its depth law calibrated against axisymmetric finite elements, docs/tissue.md), not "
        "FEM at run time, and the arm is PyBullet's iiwa model with rough inertias "
        "(docs/physics.md). The score's 100 is a privileged controller, not a bound "
        "any causal policy can reach: it knows the tissue ahead of the tool. The agents' budgets are small (minutes on two CPU cores); their "
        "ranks say what such a budget buys against the classical reference, not what RL can "
        "reach. A few seeds per cell: read the intervals before the ranks.",
        "",
    ]
    if figure_link:
        traces = str(Path(figure_link).with_name("traces.png"))
        score = str(Path(figure_link).with_name("score.png"))
        curves = str(Path(figure_link).with_name("learning_curves.png"))
        lines += [f"![normalised score per policy with 95 % intervals]({score})", ""]
        if learning_curves:
            lines += [
                f"![learning curves: validation force RMSE against environment steps]({curves})",
                "",
            ]
        best = "the best agent" + (" and reference" if _trace_reference(cfg, summary) else "")
        lines += [
            f"![force RMSE per scenario and policy]({figure_link})",
            "",
            f"![force traces of {best}, the paper's method and fixed gains]({traces})",
            "",
        ]
    return "\n".join(lines)


def score_figure(cfg: BenchmarkConfig, ranks: dict[str, list[dict]], path: Path) -> None:
    """The aggregate normalised score of every entry with its 95 % interval, one panel per
    backend (0: the benchmark's ``score_low``, fixed gains by default; 100: clairvoyant); a
    learned entry labelled with its number of
    training seeds (and :data:`FEW_SEEDS` below :data:`MIN_TRAINING_SEEDS`)."""
    import matplotlib.pyplot as plt

    backends = list(cfg.backends)
    fig, axes = plt.subplots(
        1,
        len(backends),
        figsize=(5.5 * len(backends), 0.35 * len(ranks[backends[0]]) + 1.4),
        squeeze=False,
    )
    for ax, backend in zip(axes[0], backends, strict=True):
        rank = [e for e in ranks[backend] if np.isfinite(e.get("score", {}).get("iqm", np.nan))]
        y = np.arange(len(rank))[::-1]
        for yi, e in zip(y, rank, strict=True):
            sc = e["score"]
            color = (
                "0.55" if e["kind"] == "privileged" else ("C1" if e["kind"] == "learned" else "C0")
            )
            ax.errorbar(
                sc["iqm"],
                yi,
                xerr=[[sc["iqm"] - sc["iqm_low"]], [sc["iqm_high"] - sc["iqm"]]],
                fmt="o",
                color=color,
                capsize=3,
            )
        ax.set_yticks(y, [_figure_label(e) for e in rank])
        ax.axvline(0, color="k", lw=0.6, ls=":")
        ax.axvline(100, color="k", lw=0.6, ls=":")
        ax.set_xlabel(
            f"normalised score (IQM, 95 % CI): 0 {_low_short(cfg.score_low)}, 100 clairvoyant"
        )
        ax.set_title(f"backend: {backend}")
        ax.grid(axis="x", alpha=0.3)
    fig.tight_layout()
    with atomic_output(path) as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)


def _figure_label(e: dict) -> str:
    """An entry's name in the score figure: a learned one with its training seeds."""
    sc = e["score"]
    if sc.get("runs_are") != "training seeds":
        return e["policy"]
    mark = f" {FEW_SEEDS}" if _few_seeds(e) else ""
    n = sc["runs"]
    return f"{e['policy']} ({n} seed{'s' if n != 1 else ''}){mark}"


def figure(cfg: BenchmarkConfig, summary: list[dict], path: Path) -> None:
    """Grouped bars: force RMSE per scenario and policy, one panel per backend."""
    import matplotlib.pyplot as plt

    backends = list(cfg.backends)
    labels = cfg.scenario_labels
    entries = [e["policy"] for e in ranking(summary, backends[0], labels)]
    fig, axes = plt.subplots(1, len(backends), figsize=(6.5 * len(backends), 4), squeeze=False)
    width = 0.8 / max(len(entries), 1)
    for ax, backend in zip(axes[0], backends, strict=True):
        for j, entry in enumerate(entries):
            m, ci = [], []
            for s in labels:
                g = next(
                    (
                        g
                        for g in summary
                        if (g["policy"], g["scenario"], g["backend"]) == (entry, s, backend)
                    ),
                    None,
                )
                m.append(g["rmse_n_mean"] if g else np.nan)
                ci.append(g["rmse_n_ci95"] if g else 0.0)
            x = np.arange(len(labels)) + (j - (len(entries) - 1) / 2) * width
            ax.bar(x, m, width, yerr=ci, label=entry, capsize=2)
        ax.set_xticks(np.arange(len(labels)), labels, rotation=15)
        ax.set_ylabel("force RMSE (N)")
        ax.set_title(f"backend: {backend}")
        ax.grid(axis="y", alpha=0.3)
    axes[0][-1].legend(fontsize=7, ncol=2)
    fig.tight_layout()
    with atomic_output(path) as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)


#: the references the trace figure always draws, when the benchmark runs them
_TRACED = ("clairvoyant", "predictive_ff", "adaptive_rls", "fixed")


def _trace_backend(cfg: BenchmarkConfig) -> str:
    """The trace figure's backend: the most faithful one run (PyBullet if present)."""
    return "pybullet" if "pybullet" in cfg.backends else next(iter(cfg.backends))


def _trace_reference(cfg: BenchmarkConfig, summary: list[dict]) -> list[str]:
    """The best-ranked reference on the trace figure's backend when it is not one of
    :data:`_TRACED` (``mapped_ff`` on the two-pass track), else nothing."""
    rank = ranking(summary, _trace_backend(cfg), cfg.scenario_labels)
    best = [e["policy"] for e in rank if e["kind"] == "reference"][:1]
    return [p for p in best if p not in _TRACED]


def _force_trace(task: EpisodeTask) -> np.ndarray:
    """The true contact force of ``task``'s episode at every tick, N (a worker's task)."""
    return run_episode(task, with_trace=True)[1]


def trace_figure(
    cfg: BenchmarkConfig, summary: list[dict], agents_dir: Path, path: Path, jobs: int = 1
) -> None:
    """Force against time on each scenario (first episode seed) for the best-ranked learned
    entry, the best-ranked reference (when it is not drawn anyway), the paper's method and
    the fixed-gain baseline, on the most faithful backend run (PyBullet if present); the
    episodes run in ``jobs`` processes (:func:`softcontact_env.tools.parallel.parallel_map`)."""
    import matplotlib.pyplot as plt

    from leaderboard.suite import episode_seeds

    backend = _trace_backend(cfg)
    rank = ranking(summary, backend, cfg.scenario_labels)
    learned = [e["policy"] for e in rank if e["kind"] == "learned"][:1]
    shown = learned + _trace_reference(cfg, summary) + [p for p in _TRACED if p in cfg.policies]
    # an agent entry is drawn with its first training seed
    runs = {a: f"{a}-seed{s}" for a, s in reversed(cfg.agent_runs)}
    tasks = []
    for scenario in cfg.scenarios:
        seed = episode_seeds(scenario, 1)[0]
        for entry in shown:
            name = runs.get(entry, entry)
            agent = str(agents_dir / name) if entry in runs else None
            overrides = tuple(sorted(cfg.scenario_overrides.items()))
            tasks.append(EpisodeTask(name, scenario, backend, seed, agent, overrides, cfg.settle_s))
    from softcontact_env.tools.parallel import parallel_map

    traces = parallel_map(_force_trace, [(t,) for t in tasks], jobs, desc="traces", progress=False)
    n = len(cfg.scenarios)
    fig, axes = plt.subplots(n, 1, figsize=(9, 2.3 * n), sharex=True, squeeze=False)
    dt = 1e-3
    for i, (scenario, label) in enumerate(zip(cfg.scenarios, cfg.scenario_labels, strict=True)):
        ax = axes[i][0]
        for j, entry in enumerate(shown):
            f = traces[i * len(shown) + j]
            ax.plot(np.arange(f.size) * dt, f, lw=0.7, label=entry)
        ax.axhline(5.0, color="k", lw=0.6, ls="--")
        ax.set_ylabel("force (N)")
        ax.set_title(f"{label} ({backend}, seed {episode_seeds(scenario, 1)[0]})", fontsize=9)
        ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize=7, loc="upper right")
    axes[-1][0].set_xlabel("time (s)")
    fig.tight_layout()
    with atomic_output(path) as tmp:
        fig.savefig(tmp, dpi=100)
    plt.close(fig)


def learning_curve_figure(cfg: BenchmarkConfig, agents_dir: Path, path: Path) -> bool:
    """Per algorithm: the leaderboard's metric (force RMSE after first contact + settle,
    mean over the fixed validation episodes) against environment steps, the mean over training
    seeds with their min/max band, from each run's ``evaluations.npz``; unsafe validation
    episodes count as missing. Nothing is drawn without agents. Returns whether it drew."""
    import matplotlib.pyplot as plt

    curves: dict[str, list[tuple[np.ndarray, np.ndarray]]] = {}
    for algo, seed in cfg.agent_runs:
        d = read_evaluations(agents_dir / f"{algo}-seed{seed}")
        if d is None:
            continue
        rmse = np.where(d["unsafe"], np.nan, d["rmse_n"])
        curves.setdefault(algo, []).append((d["timesteps"], _nanmean(rmse, 1)))
    if not curves:
        return False
    fig, axes = plt.subplots(1, len(curves), figsize=(4.2 * len(curves), 3.3), squeeze=False)
    for ax, (algo, runs) in zip(axes[0], sorted(curves.items()), strict=True):
        n = min(len(t) for t, _ in runs)
        steps = runs[0][0][:n]
        y = np.array([r[:n] for _, r in runs])
        # fmin/fmax ignore NaN (an evaluation with every episode unsafe)
        low, high = np.fmin.reduce(y, axis=0), np.fmax.reduce(y, axis=0)
        ax.fill_between(steps, low, high, alpha=0.25, color="C1", label="min/max over seeds")
        ax.plot(steps, _nanmean(y, 0), color="C1", label=f"mean of {len(runs)} seed(s)")
        ax.set_title(algo)
        ax.set_xlabel("environment steps")
        ax.set_ylabel("validation force RMSE (N)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    with atomic_output(path) as tmp:
        fig.savefig(tmp, dpi=100)
    plt.close(fig)
    return True


def read_evaluations(run_dir: str | Path) -> dict[str, np.ndarray] | None:
    """The periodic evaluations of the run folder ``run_dir`` (``evaluations.npz``: the
    arrays ``timesteps`` (env steps), ``rmse_n`` (N) and ``unsafe``, one row per
    evaluation), or None when the file is missing or holds no RMSE.

    Parameters
    ----------
    run_dir : str or Path
        An agent's run folder.

    Returns
    -------
    dict or None
        ``timesteps`` (n,), ``rmse_n`` (n, episodes) and ``unsafe`` (n, episodes).

    Raises
    ------
    ValueError
        Naming the file, when it is not a readable npz or its arrays do not fit together.
    """
    import zipfile

    path = Path(run_dir) / "evaluations.npz"
    if not path.is_file():
        return None
    try:
        with np.load(path, allow_pickle=False) as d:
            if "rmse_n" not in d.files:
                return None
            out = {k: np.asarray(d[k]) for k in ("timesteps", "rmse_n", "unsafe") if k in d}
    except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile) as exc:
        raise ValueError(
            f"{path}: not a readable npz ({type(exc).__name__}: {exc}); delete the run "
            "folder or pass --retrain"
        ) from None
    if out["rmse_n"].size == 0:
        return None
    missing = [k for k in ("timesteps", "unsafe") if k not in out]
    if missing:
        raise ValueError(f"{path}: has no {missing[0]!r} array")
    n = out["timesteps"].shape[0] if out["timesteps"].ndim == 1 else -1
    if out["rmse_n"].ndim != 2 or out["rmse_n"].shape[0] != n:
        raise ValueError(
            f"{path}: rmse_n has shape {out['rmse_n'].shape}, expected ({n}, episodes) for "
            f"its {n} timesteps"
        )
    if out["unsafe"].shape != out["rmse_n"].shape:
        raise ValueError(
            f"{path}: unsafe has shape {out['unsafe'].shape}, expected {out['rmse_n'].shape}"
        )
    return out


def _nanmean(a: np.ndarray, axis: int) -> np.ndarray:
    """Mean over the finite entries along ``axis`` (NaN where there is none), silently."""
    ok = np.isfinite(a)
    return np.where(
        ok.any(axis), np.where(ok, a, 0.0).sum(axis) / np.maximum(ok.sum(axis), 1), np.nan
    )


def _agent_digests(cfg: BenchmarkConfig, agents_dir: Path) -> list[str]:
    return [
        read_train_json(agents_dir / f"{a}-seed{s}")["hyperparams_digest"]
        for a, s in cfg.agent_runs
    ]


def _agent_table(cfg: BenchmarkConfig, agents_dir: Path) -> list[dict]:
    out = []
    for algo, seed in cfg.agent_runs:
        info = read_train_json(agents_dir / f"{algo}-seed{seed}")
        out.append({"name": f"{algo}-seed{seed}", **info})
    return out
