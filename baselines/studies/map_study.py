"""The stiffness map (:mod:`baselines.mapping`) on real estimator samples: one episode of a
reference policy recorded (:func:`record_samples`), the map built from its estimator's
samples, and the map's three metrics against the true probe stiffness along the path
(:func:`evaluate`; the table of several seeds, :func:`study`)::

    python -m baselines.studies.map_study --scenario static_cubes --seeds 0,1,2

prints, per scenario and seed, the map's median ``|K_map / K - 1|`` along the path, its edge
position error (mm; the true edges from the tissue's geometry, :func:`true_edges_m`), its
calibration (the fraction of the true stiffness inside the 95 % band) and the number of
edges found, and their medians over the seeds (issue 26's "done when": median error
<= 5 %, edge error <= 1 mm, calibration in 90-99 %).
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from baselines.mapping import (
    SampleRecorder,
    StiffnessMap,
    calibration,
    edge_position_error_mm,
    median_relative_error,
    path_coordinate,
)

__all__ = ["POLICIES", "record_samples", "true_edges_m", "evaluate", "study", "main"]

#: the reference policies whose estimator the study reads, and the window (s) each
#: estimate rests on: the lock-in's own (``window_s``, 0.05-0.4 s), or twice the RLS's
#: memory (its default preset's ``g J`` sets ~0.1 s, ``estimator_bench.MEMORY_S``): the
#: boxcar whose mean age is the exponential memory's
POLICIES = {"adaptive_lockin": None, "adaptive_rls": 0.2}


def true_edges_m(tissue_config, start_m, end_m, margin_m: float = 5e-4) -> np.ndarray:
    """The edges the straight path from ``start_m`` to ``end_m`` ((x, y), m) crosses, as
    distances along it (m): where it crosses the nominal boundary of a rectangle or ellipse
    patch (the middle of its smoothstep) and the tissue's modulus differs by more than 5 %
    on either side (``edge_width / 2 + margin_m`` away), at least that far inside the path.
    Gaussian patches have no edge."""
    from softcontact_env.physics.tissue import Tissue

    p0 = np.asarray(start_m, dtype=float)
    d = np.asarray(end_m, dtype=float) - p0
    length = float(np.hypot(*d))
    s = np.linspace(0.0, length, int(length / 1e-6) + 1)
    x, y = p0[0] + d[0] / length * s, p0[1] + d[1] / length * s
    tissue = Tissue([tissue_config])
    edges = []
    for patch in tissue_config.patches:
        if patch.shape == "gaussian":
            continue
        dx, dy = x - patch.center_m[0], y - patch.center_m[1]
        hx, hy = patch.size_m[0] / 2, patch.size_m[1] / 2
        if patch.shape == "rectangle":
            inside = (np.abs(dx) < hx) & (np.abs(dy) < hy)
        else:
            inside = (dx / hx) ** 2 + (dy / hy) ** 2 < 1.0
        reach = patch.edge_width_m / 2 + margin_m
        for i in np.flatnonzero(np.diff(inside.astype(int))):
            b = 0.5 * (s[i] + s[i + 1])
            if not (reach <= b <= length - reach):
                continue
            side = b + np.array([-reach, reach])
            e = tissue.field(
                (p0[0] + d[0] / length * side)[None], (p0[1] + d[1] / length * side)[None]
            ).modulus_pa[0]
            if abs(e[1] / e[0] - 1.0) > 0.05:
                edges.append(b)
    # two patches that touch share an edge
    found = np.sort(edges)
    return found[np.concatenate([[True], np.diff(found) > 1e-5])] if found.size else found


def record_samples(
    scenario: str,
    policy: str = "adaptive_lockin",
    seed: int = 0,
    backend: str = "reduced",
    min_window_s: float | None = None,
    overrides: dict | None = None,
) -> dict:
    """One episode of ``policy`` (:data:`POLICIES`) on ``scenario``; its estimator's samples
    placed on the path (:func:`baselines.mapping.place_samples`) and the truth.

    Per step in contact: the estimate ``K_hat`` (N/m, the probe's inertia added, as the
    policy uses it) and its ``variance`` ((N/m)^2), kept where its window is at least
    ``min_window_s`` (s: the lock-in's first period after a restart is biased with a
    variance of nearly 0, and until its window is full the loop's transient after an edge
    biases it by up to 30 %; None: the full window, the lock-in's 0.4 s) and lies
    wholly after first contact. ``overrides``: dotted scenario keys (e.g. a slower
    ``task.slide_speed_m_s`` with a longer ``task.duration_s``). Returns ``s_m``,
    ``window_m``, ``k_n_per_m``, ``variance``, ``time_s`` (when each was read, s); the true probe stiffness ``truth_s_m``,
    ``truth_k_n_per_m`` along the slide (every 10th tick, in contact); ``true_edges_m``
    (:func:`true_edges_m`) and ``path_length_m``.
    """
    from baselines.policies import make_policy
    from softcontact_env.envs import SoftContactEnv
    from softcontact_env.rollout import rollout

    if policy not in POLICIES:
        raise ValueError(f"policy={policy!r}: must be one of {sorted(POLICIES)}")
    env = SoftContactEnv(scenario, backend=backend, overrides=overrides)
    try:
        pol = make_policy(policy, env)
        est = pol.estimator  # type: ignore[attr-defined]
        full_s = POLICIES[policy] or est.window * est.dt
        min_window_s = full_s if min_window_s is None else min_window_s
        sc = env.scenario
        # the band-pass's group delay tau_f = (numtaps - 1) / 2 ticks
        delay_s = (sc.filters.probe_numtaps - 1) / 2 * sc.task.dt_s
        recorder = SampleRecorder()
        ticks: dict[str, list] = {"k": []}

        def before(obs, info, action):
            est = pol.estimator
            window = POLICIES[policy]
            recorder.add(
                info["time"],
                float(est.stiffness) + pol.inertia_n_per_m,
                est.stiffness_variance,
                float(est.window_s) if window is None else window,
                info["in_contact"],
            )

        def after(action, obs, reward, info):
            recorder.add_path(info["time"], info["lateral_position"])
            ticks["k"].append(np.asarray(info["stiffness_probe_true_ticks"], float))

        rollout(env, pol, seed, before_step=before, after_step=after)
        tissue = env.tissue_config
        task = sc.task
        dt = task.dt_s
    finally:
        env.close()
    samples = recorder.samples(delay_s, min_window_s)
    time_s, path_m = recorder.path
    # the truth per tick: tick k of a step ending at T is at T - (ticks - 1 - k) dt
    k_true = np.concatenate(ticks["k"])
    n_ticks = ticks["k"][0].size if ticks["k"] else 0
    tick_t = np.concatenate([end - dt * np.arange(n_ticks - 1, -1, -1) for end in time_s[1:]])
    tick_s = np.interp(tick_t, time_s, path_m)
    moving = np.flatnonzero((np.diff(tick_s, prepend=0.0) > 0) & (k_true > 0))[::10]
    start, end = task.path_start_m, task.path_end_m
    return {
        **samples,
        "truth_s_m": tick_s[moving],
        "truth_k_n_per_m": k_true[moving],
        "true_edges_m": true_edges_m(tissue, start, end),
        "path_length_m": float(path_coordinate([end[0]], [end[1]], start, end)[0]),
    }


def evaluate(record: dict, **map_kwargs) -> dict:
    """The map of one :func:`record_samples` record and its metrics: ``median_error``,
    ``edge_error_mm``, ``calibration``, over the truth within the samples' span (the map
    does not extrapolate); ``edges`` (found) and ``true_edges`` (counts)."""
    smap = StiffnessMap(
        record["s_m"],
        record["k_n_per_m"],
        variance=record["variance"],
        window_m=record["window_m"],
        time_s=record["time_s"],
        **map_kwargs,
    )
    s, k = record["truth_s_m"], record["truth_k_n_per_m"]
    inside = (s >= record["s_m"].min()) & (s <= record["s_m"].max())
    return {
        "map": smap,
        "median_error": median_relative_error(smap, s[inside], k[inside]),
        "edge_error_mm": edge_position_error_mm(smap, record["true_edges_m"]),
        "calibration": calibration(smap, s[inside], k[inside]),
        "edges": len(smap.edges()),
        "true_edges": int(record["true_edges_m"].size),
    }


def study(scenarios, seeds, policy: str = "adaptive_lockin") -> list[dict]:
    """:func:`evaluate` of :func:`record_samples` for each scenario and seed (rows without
    the map)."""
    rows = []
    for scenario in scenarios:
        for seed in seeds:
            out = evaluate(record_samples(scenario, policy, seed))
            out.pop("map")
            rows.append({"scenario": scenario, "seed": seed, **out})
    return rows


def markdown(rows: list[dict]) -> str:
    """The table of :func:`study`, with each scenario's medians over its seeds."""
    lines = [
        "| scenario | seed | median abs(K_map/K - 1) | edge error (mm) | calibration (95 % band) | edges found / true |",
        "|---|---|---|---|---|---|",
    ]

    def line(r, seed):
        return (
            f"| {r['scenario']} | {seed} | {100 * r['median_error']:.1f} % | "
            f"{r['edge_error_mm']:.2f} | {100 * r['calibration']:.1f} % | "
            f"{r['edges']} / {r['true_edges']} |"
        )

    for scenario in dict.fromkeys(r["scenario"] for r in rows):
        mine = [r for r in rows if r["scenario"] == scenario]
        lines += [line(r, r["seed"]) for r in mine]
        med: dict[str, float | str] = {
            key: float(np.median([r[key] for r in mine]))
            for key in ("median_error", "edge_error_mm", "calibration", "edges", "true_edges")
        }
        med["edges"], med["true_edges"] = f"{med['edges']:g}", f"{med['true_edges']:g}"
        lines.append(line({"scenario": f"**{scenario}**", **med}, "median"))
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m baselines.studies.map_study", description=__doc__.splitlines()[0]
    )
    parser.add_argument(
        "--scenario",
        default="static_cubes,pulsating_membrane",
        help="comma-separated scenario names",
    )
    parser.add_argument("--seeds", default="0,1,2", help="comma-separated seeds")
    parser.add_argument("--policy", default="adaptive_lockin", choices=sorted(POLICIES))
    args = parser.parse_args(argv)
    try:
        seeds = [int(s) for s in args.seeds.split(",")]
    except ValueError:
        print(
            f"map_study: --seeds={args.seeds!r}: must be comma-separated integers", file=sys.stderr
        )
        return 2
    print(markdown(study(args.scenario.split(","), seeds, args.policy)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
