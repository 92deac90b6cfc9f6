"""Where the depth law's bound ``E_min <= E_eff <= E_max`` binds (``docs/tissue.md``).

The depth law adds compliance steps, ``1 / E_eff = 1 / E_s + sum_q (1 / E_q - 1 / E_s) W_q``
with the weights ``W_q = s_q G_q V_q`` in ``[0, 1)`` (every term against the surface: one
layer and the nodules). While ``sum_q W_q <= 1`` the right-hand side is a weighted mean of
``1 / E_s`` and the ``1 / E_q`` (weights ``1 - sum W``, ``W_q``), so ``E_eff`` already lies
between the softest and the stiffest modulus present and the bound cannot bind, whatever the
moduli; it binds only where overlapping terms make ``sum W > 1`` (several nodules under the
indentor). :class:`~softcontact_env.physics.tissue.Tissue` applies it in every path.

::

    python -m softcontact_env.physics.tissue_bound nodules     # 1, 3, 9 overlapping stiff / soft nodules
    python -m softcontact_env.physics.tissue_bound scenarios   # the shipped scenarios, every seed
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from softcontact_env.config import NoduleConfig, TissueConfig, load_scenario, replace
from softcontact_env.physics.tissue import Tissue

__all__ = [
    "overlapping_nodules",
    "effective_moduli",
    "scan_scenario",
    "random_tissue_corner",
    "sphere_weights_max",
    "main",
]

#: the shipped scenarios (``configs/scenarios/*.yaml``)
SCENARIOS = ("static_cubes", "pulsating_membrane", "cardiac", "random_tissue")


def overlapping_nodules(
    n: int, contact_law: str = "linear", soft: bool = False, scenario: str = "static_cubes"
) -> TissueConfig:
    """``scenario``'s tissue (default ``static_cubes``: 50 kPa under the path's start) with
    ``n`` nodules of radius 12 mm whose tops are 2 mm deep, their centres 1 mm apart along the
    path from (5, 0) mm: stiff ones of 200 + 7.5 i kPa (200-260 kPa for nine), or ``soft``
    ones of 25 - 1.5 i kPa (25-13 kPa)."""
    nodules = tuple(
        NoduleConfig(
            center_m=(0.005 + 0.001 * i, 0.0),
            radius_m=0.012,
            depth_m=0.002,
            youngs_modulus_pa=(25e3 - 1.5e3 * i) if soft else (200e3 + 7.5e3 * i),
            edge_width_m=0.003,
        )
        for i in range(n)
    )
    return replace(load_scenario(scenario).tissue, contact_law=contact_law, nodules=nodules)


def effective_moduli(
    tissue: Tissue, x_m: float, y_m: float, depth_m: np.ndarray, radius_m: float
) -> dict[str, np.ndarray]:
    """The law's ``E_eff`` without and with the bound, and the bounds, Pa, for environments'
    indentors of radius ``radius_m`` (m) at indentations ``depth_m`` (m; shape (K, N)) at
    ``(x, y)`` (m): keys ``unbounded``, ``bounded``, ``e_min``, ``e_max``, ``e_s``."""
    x = np.full(tissue.n_envs, x_m)
    sample = tissue.field(x, np.full(tissue.n_envs, y_m))
    if sample.depth_gain_pa.shape[-1] == 0:
        e = np.broadcast_to(sample.modulus_pa, np.shape(depth_m))
        return {"unbounded": e, "bounded": e, "e_min": e, "e_max": e, "e_s": e}
    _, e_lo, e_hi = tissue._compliance_steps(sample.modulus_pa, sample.depth_gain_pa)
    free, _ = tissue._effective(sample, depth_m, radius_m, bounded=False)
    bound, _ = tissue.modulus(sample, depth_m, radius_m)
    shape = np.shape(free)
    return {
        "unbounded": free,
        "bounded": bound,
        "e_min": np.broadcast_to(e_lo, shape),
        "e_max": np.broadcast_to(e_hi, shape),
        "e_s": np.broadcast_to(sample.modulus_pa, shape),
    }


def _closeness(m: dict[str, np.ndarray]) -> np.ndarray:
    """How far the unbounded law goes towards the bound on its side: ``S / (1 / E_max -
    1 / E_s)`` for a stiffening compliance sum ``S = 1 / E_eff - 1 / E_s < 0``, ``S / (1 /
    E_min - 1 / E_s)`` for a softening one; the bound binds where it exceeds 1."""
    with np.errstate(divide="ignore", invalid="ignore"):
        inv_s = 1.0 / m["e_s"]
        s = 1.0 / m["unbounded"] - inv_s
        r_stiff = np.where(s < 0.0, s / (1.0 / m["e_max"] - inv_s), 0.0)
        r_soft = np.where(s > 0.0, s / (1.0 / m["e_min"] - inv_s), 0.0)
    return np.nan_to_num(np.maximum(r_stiff, r_soft), nan=0.0, posinf=np.inf)


def _tissues(name: str, train: int | None) -> tuple[list[TissueConfig], str]:
    """The scenario's tissue(s): its own, or random_tissue's of every train and test seed
    (the first episode of each seed, as ``env.reset(seed=s)`` draws it)."""
    from gymnasium.utils import seeding

    from softcontact_env.physics.scenarios import draw_tissue

    sc = load_scenario(name)
    rt = sc.random_tissue
    if rt is None:
        return [sc.tissue], "its tissue"
    (a0, a1), (b0, b1) = rt.train_seeds, rt.test_seeds
    a1 = a1 if train is None else min(a1, a0 + train)
    seeds = [*range(a0, a1), *range(b0, b1)]
    cfgs = [draw_tissue(sc, seeding.np_random(s)[0])[0] for s in seeds]
    return cfgs, f"train seeds {a0}..{a1 - 1}, test seeds {b0}..{b1 - 1}"


def scan_scenario(name: str, train: int | None = None, batch: int = 500) -> dict:
    """The bound against the unbounded law over a scenario's tissues: tool and probe, lateral
    positions along the path (every 0.25 mm from 2 mm before its start to 2 mm past its end,
    at y = -2..2 mm every 1 mm), indentations of 0.1-30 mm (the sphere laws; the flat
    punch's ``E_eff`` does not depend on it). Returns the counts and the largest closeness."""
    sc = load_scenario(name)
    cfgs, label = _tissues(name, train)
    start, end = np.asarray(sc.task.path_start_m), np.asarray(sc.task.path_end_m)
    length = float(np.hypot(*(end - start)))
    along = np.arange(-0.002, length + 0.002 + 1e-12, 0.00025) / length
    ys = (-0.002, -0.001, 0.0, 0.001, 0.002)
    depths = np.geomspace(1e-4, 0.03, 12)
    if sc.tissue.contact_law == "linear":
        depths = depths[:1]
    out = {"scenario": name, "tissues": label, "points": 0, "binds": 0, "closeness": 0.0}
    for lo in range(0, len(cfgs), batch):
        tissue = Tissue(cfgs[lo : lo + batch])
        d = np.broadcast_to(depths[:, None], (depths.size, tissue.n_envs))
        for radius in (sc.tool.radius_m, sc.probe.radius_m):
            for u in along:
                x, y0 = start + u * (end - start)
                for dy in ys:
                    m = effective_moduli(tissue, float(x), float(y0 + dy), d, radius)
                    out["points"] += m["bounded"].size
                    out["binds"] += int(np.count_nonzero(m["bounded"] != m["unbounded"]))
                    out["closeness"] = max(out["closeness"], float(_closeness(m).max()))
    return out


def random_tissue_corner() -> tuple[float, float]:
    """The largest ``sum_q W_q`` that random_tissue's draw allows, tool and probe (its flat
    punch): the weights grow as the terms get shallower and the nodule wider, so the corner of
    ``scenarios.draw_tissue``'s ranges is the layer at its shallowest, 6 mm, the nodule's top
    at half that, 3 mm, its radius the largest, 8 mm, centred under the indentor."""
    from softcontact_env.config import LayerConfig

    sc = load_scenario("random_tissue")
    cfg = replace(
        sc.tissue,
        layers=(LayerConfig(depth_m=0.006, youngs_modulus_pa=150e3),),
        nodules=(
            NoduleConfig(
                center_m=(0.0, 0.0),
                radius_m=0.008,
                depth_m=0.003,
                youngs_modulus_pa=150e3,
                edge_width_m=0.004,
            ),
        ),
    )
    tissue = Tissue([cfg])
    return tuple(
        float(tissue._punch_weights(r, (1,)).sum()) for r in (sc.tool.radius_m, sc.probe.radius_m)
    )


def sphere_weights_max(name: str = "cardiac", depth_m: float = 0.03) -> tuple[float, float]:
    """The largest ``sum_q W_q`` of a sphere-law scenario's own tissue over indentations of
    0.01 mm to ``depth_m`` (m), tool and probe (weights at the contact radius
    ``a = sqrt(R d)``, the nodule's footprint 1)."""
    sc = load_scenario(name)
    tissue = Tissue([sc.tissue])
    d = np.geomspace(1e-5, depth_m, 400)
    return tuple(
        float(tissue._punch_weights(np.sqrt(r * d)[:, None], (d.size, 1)).sum(-1).max())
        for r in (sc.tool.radius_m, sc.probe.radius_m)
    )


def _print_nodules() -> None:
    print(
        "n  law    kind   E_min kPa  E_max kPa  E_eff kPa: law alone  bounded"
        "   F_tool N: law alone  bounded"
    )
    for soft in (False, True):
        for n in (1, 3, 9):
            for law in ("linear", "hertz"):
                tissue = Tissue([overlapping_nodules(n, law, soft=soft)])
                d = np.array([1e-3])
                m = effective_moduli(tissue, 0.005, 0.0, d[:, None], 6e-3)
                free, bound = m["unbounded"][0], m["bounded"][0]
                f_free = tissue.law(d, np.zeros(1), 6e-3, free)[0][0]
                f_bound = tissue.law(d, np.zeros(1), 6e-3, bound)[0][0]
                kind = "soft" if soft else "stiff"
                print(
                    f"{n}  {law:6s} {kind:5s}  {m['e_min'][0, 0] / 1e3:9.1f}  "
                    f"{m['e_max'][0, 0] / 1e3:9.1f}  {free[0] / 1e3:20.1f}  {bound[0] / 1e3:7.1f}"
                    f"  {f_free:19.3f}  {f_bound:7.3f}"
                )
    print(
        "(static_cubes' 50 kPa cube, tool R = 6 mm at (5, 0) mm, d = 1 mm, at rest; "
        "softcontact_env.physics.tissue_bound.overlapping_nodules)"
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m softcontact_env.physics.tissue_bound", description=__doc__.splitlines()[0]
    )
    parser.add_argument("what", choices=("nodules", "scenarios"))
    parser.add_argument(
        "--train",
        type=int,
        default=None,
        help="random_tissue: only the first TRAIN train seeds (default all)",
    )
    args = parser.parse_args(argv)
    if args.train is not None and args.train < 0:
        print(f"--train={args.train}: must be >= 0", file=sys.stderr)
        return 2
    if args.what == "nodules":
        _print_nodules()
        return 0
    print("largest sum of weights W_q (the bound cannot bind while <= 1), tool / probe:")
    rows = (
        ("random_tissue's draw, worst corner", random_tissue_corner()),
        ("cardiac, d = 0.01 .. 30 mm", sphere_weights_max()),
        ("cardiac, d = 0.01 mm .. 1 m", sphere_weights_max(depth_m=1.0)),
    )
    for label, (tool, probe) in rows:
        print(f"  {label + ':':37s} {tool:.4f} / {probe:.4f}")
    for name in SCENARIOS:
        r = scan_scenario(name, train=args.train)
        print(
            f"{name}: {r['tissues']}: {r['points']} points, bound binds at {r['binds']}, "
            f"largest closeness {r['closeness']:.4f} (binds above 1)"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
