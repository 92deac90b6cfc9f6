"""Ground truth of a scenario's tissue along its path, from the model itself.

Used to tune the paper's fixed-gain controller for "the stiffest part" of the surface (as its
authors did by hand) and as the model's exact stiffness in the paper's validation experiment.
"""

from __future__ import annotations

import numpy as np

from softcontact_env.config import ScenarioConfig, TissueConfig
from softcontact_env.physics.tissue import Tissue

__all__ = ["operating_stiffness", "target_trajectory"]


def operating_stiffness(
    scenario: ScenarioConfig, tissue: TissueConfig | None = None, points: int = 400
) -> dict[str, np.ndarray]:
    """Local stiffness of tool and probe along the scenario's path at the indentation where
    the static contact force (tool + probe, rest surface, probe at its mean protrusion) equals
    ``F_d``.

    Returns arrays of shape (points,): ``distance_m`` along the path, ``depth_m`` of the tool
    face, ``stiffness_tool_n_per_m``, ``stiffness_probe_n_per_m`` (N/m).
    """
    t = scenario.task
    start = np.asarray(t.path_start_m, dtype=float)
    end = np.asarray(t.path_end_m, dtype=float)
    s = np.linspace(0.0, 1.0, points)
    xy = start[None, :] + s[:, None] * (end - start)[None, :]
    model = Tissue([tissue if tissue is not None else scenario.tissue])
    sample = model.field(xy[None, :, 0], xy[None, :, 1])
    p0 = scenario.probe.protrusion_m
    radii = (scenario.tool.radius_m, scenario.probe.radius_m)
    zero = np.zeros((1, points))

    def total(depth):
        f_t, _ = model.force(depth, zero, radii[0], sample)
        f_p, _ = model.force(depth + p0, zero, radii[1], sample)
        return f_t + f_p

    lo = np.full((1, points), -p0)
    hi = np.full((1, points), 0.05)
    for _ in range(60):  # bisection on the tool depth: F(d) is increasing
        mid = 0.5 * (lo + hi)
        low = total(mid) < t.force_desired_n
        lo = np.where(low, mid, lo)
        hi = np.where(low, hi, mid)
    depth = 0.5 * (lo + hi)
    _, k_t = model.force(depth, zero, radii[0], sample)
    _, k_p = model.force(depth + p0, zero, radii[1], sample)
    return {
        "distance_m": s * float(np.hypot(*(end - start))),
        "depth_m": depth[0],
        "stiffness_tool_n_per_m": k_t[0],
        "stiffness_probe_n_per_m": k_p[0],
    }


def target_trajectory(
    sim, i: int, times_s: np.ndarray, points: int = 2000
) -> dict[str, np.ndarray]:
    """PRIVILEGED ground truth: the tool-face height that gives ``F_d`` at each of ``times_s``.

    ``z*(t) = z_s(t) - d*(s(t))``: the surface height ``z_s`` of environment ``i`` of backend
    ``sim`` (its drawn motion, phases included) minus the static operating depth ``d*`` (the
    tool-face indentation at which tool + probe, probe at its mean protrusion, press with
    ``F_d``; :func:`operating_stiffness`) at the distance ``s(t)`` travelled along the path
    (the backend's own path law, which is still until the slide has started; both passes of
    a two-pass episode). SI units.

    Returns ``target_m``, ``surface_m``, ``depth_m``, ``distance_m`` (each shaped like
    ``times_s``) and ``stiffness_tool_n_per_m``, ``stiffness_probe_n_per_m`` at ``d*``.
    """
    times = np.asarray(times_s, dtype=float)
    op = operating_stiffness(sim.scenario, sim.tissue_configs[i], points)
    # s(t): the backend's path law (Backend.lateral_distance; one pass: min(v max(t - t_slide,
    # 0), L_path)), for environment i
    s = sim.lateral_distance_env(i, times)
    # z_s = phi(x, y) sum_m A_m sin(w_m t + phi_m) at the tool's position along the path
    x, y = (sim._path_start[k] + sim._path_dir[k] * s for k in (0, 1))
    surface, _ = sim.physics.motion.evaluate_env(i, times, x, y)
    depth = np.interp(s, op["distance_m"], op["depth_m"])
    return {
        "target_m": surface - depth,
        "surface_m": surface,
        "depth_m": depth,
        "distance_m": s,
        "stiffness_tool_n_per_m": np.interp(s, op["distance_m"], op["stiffness_tool_n_per_m"]),
        "stiffness_probe_n_per_m": np.interp(s, op["distance_m"], op["stiffness_probe_n_per_m"]),
    }
