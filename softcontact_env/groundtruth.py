"""Ground truth of a scenario's tissue along its path, from the model itself.

Used to tune the paper's fixed-gain controller for "the stiffest part" of the surface (as its
authors did by hand) and as the model's exact stiffness in the paper's validation experiment.
"""

from __future__ import annotations

import numpy as np

from softcontact_env.config import ScenarioConfig, TissueConfig
from softcontact_env.tissue import Tissue

__all__ = ["operating_stiffness"]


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
