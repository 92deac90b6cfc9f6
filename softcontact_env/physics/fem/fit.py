"""``python -m softcontact_env.physics.fem.fit [DIR]``: fit the depth law's constants to the FEM tables.

``python -m softcontact_env.physics.fem.fit --ratio`` prints the tool-to-probe stiffness ratio of the
shipped law on layered tissue against the paper's ``c = R / r`` (:func:`ratio_table`).

``python -m softcontact_env.physics.fem.fit --offaxis [DIR]`` prints the law's in-plane footprint of a
nodule against the 3-D table ``fem_offaxis.csv`` (:func:`offaxis_table`).

Reads ``fem_layer.csv`` and ``fem_nodule.csv`` (default: the shipped
``softcontact_env/assets``), fits ``(c1, c2)`` of ``V(chi) = u / (1 + u)``, ``u = chi / c1 + (chi / c2)^2``
per indenter to the layer table and the nodule's size factor and cut-off to the nodule table
(least squares on the relative errors), and
prints the constants to copy into :data:`softcontact_env.physics.tissue.LAYER_FIT` and
:data:`softcontact_env.physics.tissue.NODULE_FIT` with the largest errors of the fitted law. Needs
only numpy and scipy (no FEM).

The law (see :mod:`softcontact_env.physics.tissue`) as a factor on the surface modulus ``E``:
``E_eff / E = 1 / (1 + (1 / ratio - 1) V)`` -- for the punch the stiffness factor, for
the sphere the force factor ``F / F_Hertz(E)``, whose stiffness factor is ``g + chi g' / 3``.
"""

from __future__ import annotations

import sys
from importlib import resources
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares

from softcontact_env.physics.fem.tables import read_csv


def layer_weight(chi, c1, c2, m):
    """``V = u / (1 + u)``, ``u = chi / c1 + (chi / c2)^m``, and ``chi dV/dchi``."""
    chi = np.asarray(chi)
    lin, pw = chi / c1, (chi / c2) ** m
    u = lin + pw
    return u / (1.0 + u), (lin + m * pw) / (1.0 + u) ** 2


def law_factor(chi, ratio, c1, c2, m=2.0):
    """``E_eff / E`` of one layer: ``1 / (1 + (1 / ratio - 1) V(chi))``."""
    v, _ = layer_weight(chi, c1, c2, m)
    return 1.0 / (1.0 + (1.0 / np.asarray(ratio) - 1.0) * v)


def law_stiffness_factor(chi, ratio, c1, c2, indenter, m=2.0):
    """``(dF/dd) / (dF_hom/dd)`` of the law: the factor for the punch; ``g + chi g' / 3``
    (exact derivative) for the sphere."""
    g = law_factor(chi, ratio, c1, c2, m)
    if indenter == "punch":
        return g
    _, xv = layer_weight(chi, c1, c2, m)
    # g = 1 / (1 + b V)  ->  chi g' = -b g^2 chi V'
    b = 1.0 / np.asarray(ratio) - 1.0
    return g - b * g * g * xv / 3.0


def _table_dir(argv: list[str]) -> Path:
    if argv:
        return Path(argv[0])
    return Path(str(resources.files("softcontact_env") / "assets"))


def fit_layer(rows: list[dict], indenter: str) -> tuple[tuple[float, ...], float, float]:
    """``(c1, c2)`` (exponent fixed at 2, see :data:`softcontact_env.physics.tissue.LAYER_FIT`) fitted
    to the force factors (and, half-weighted, the sphere's stiffness factors); and the largest
    relative errors of force and stiffness."""
    sel = [r for r in rows if r["indenter"] == indenter]
    chi = np.array([r["chi"] for r in sel])
    q = np.array([r["ratio"] for r in sel])
    g = np.array([r["force_factor"] for r in sel])
    k = np.array([r["stiffness_factor"] for r in sel])

    def errors(p):
        return (
            law_factor(chi, q, *p) / g - 1.0,
            law_stiffness_factor(chi, q, *p, indenter) / k - 1.0,
        )

    def resid(p):
        ef, ek = errors(p)
        return np.concatenate([ef, 0.5 * ek])

    res = least_squares(resid, x0=[1.0, 0.6], bounds=([1e-2, 1e-2], [10.0, 10.0]))
    ef, ek = errors(res.x)
    return tuple(float(v) for v in res.x), float(np.abs(ef).max()), float(np.abs(ek).max())


def nodule_factor(at, rt, q, layer_fit, k, p, kappa):
    """Force factor ``E_eff / E`` of the nodule term: ``V = s G V_layer(a / t)``,
    ``s = (rho/t)^p / (k + (rho/t)^p)``, ``G = 1 / (1 + kappa (a / rho)^2)``."""
    c1, c2 = layer_fit
    m = 2.0
    chi = np.asarray(at)
    u = chi / c1 + (chi / c2) ** m
    size = np.asarray(rt) ** p
    s = size / (k + size)
    # (a / rho)^2 = (a/t)^2 / (rho/t)^2
    g = 1.0 / (1.0 + kappa * (chi / np.asarray(rt)) ** 2)
    return 1.0 / (1.0 + (1.0 / np.asarray(q) - 1.0) * s * g * u / (1.0 + u))


def fit_nodule(rows: list[dict], indenter: str, layer_fit):
    """``(k, p, kappa)`` of the nodule term given the layer's ``(c1, c2)``; the largest
    relative force error; and the largest error of ``F / F_hom - 1`` over its largest value."""
    sel = [r for r in rows if r["indenter"] == indenter]
    at = np.array([r["a_over_t"] for r in sel])
    rt = np.array([r["rho_over_t"] for r in sel])
    q = np.array([r["ratio"] for r in sel])
    g = np.array([r["force_factor"] for r in sel])

    def resid(p):
        return nodule_factor(at, rt, q, layer_fit, *p) / g - 1.0

    res = least_squares(resid, x0=[1.0, 1.0, 0.3], bounds=([1e-3, 0.1, 0.0], [100.0, 6.0, 50.0]))
    law = nodule_factor(at, rt, q, layer_fit, *res.x)
    # the error of the nodule's effect F / F_hom - 1, relative to the largest effect
    effect = float(np.abs(law - g).max() / np.abs(g - 1.0).max())
    return tuple(float(v) for v in res.x), float(np.abs(resid(res.x)).max()), effect


def ratio_table(
    ratios=(3.0, 10.0), depths_m=(0.004, 0.008, 0.012), indentations_m=(0.5e-3, 1e-3, 2e-3, 3e-3)
) -> str:
    """Markdown: the tool-to-probe stiffness ratio ``K_tool / K_probe`` of the shipped law
    (tool R = 6 mm, probe r = 2 mm, both at the same indentation d) on a 50 kPa layer of
    thickness h over a ``ratio`` x stiffer substrate, as a multiple of the paper's
    ``c = R / r = 3``."""
    from softcontact_env.config import LayerConfig, TissueConfig
    from softcontact_env.physics.tissue import Tissue

    big, small, e = 6e-3, 2e-3, 50e3
    lines = [
        "| law | E_sub/E | h (mm) | "
        + " | ".join(f"d = {d * 1e3:g} mm" for d in indentations_m)
        + " |",
        "|---|---|---|" + "---|" * len(indentations_m),
    ]
    for law in ("linear", "hertz"):
        for q in ratios:
            for h in depths_m:
                t = Tissue(
                    [
                        TissueConfig(
                            background_youngs_modulus_pa=e,
                            contact_law=law,
                            layers=(LayerConfig(depth_m=h, youngs_modulus_pa=q * e),),
                        )
                    ]
                )
                s = t.field(np.zeros(1), np.zeros(1))
                cells = []
                for d in indentations_m:
                    k = [t.force(np.array([d]), np.zeros(1), a, s)[1][0] for a in (big, small)]
                    cells.append(f"{k[0] / k[1] / (big / small):.2f}")
                lines.append(f"| {law} | {q:g} | {h * 1e3:g} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def offaxis_law(
    rows: list[dict], radius_m: float = 6e-3, edge_width_over_a: float = 0.0
) -> list[dict]:
    """The shipped law (flat punch, ``Tissue.force``) beside the 3-D table's ``fine`` nodule
    rows: per offset the FEM's and the law's ``F / F_hom`` and their footprints, the nodule's
    effect ``F / F_hom - 1`` over its on-axis value (1 on the axis, 0 far away). The punch has
    radius ``radius_m`` (m) and the nodule an in-plane edge of ``edge_width_over_a`` punch
    radii (``NoduleConfig.edge_width_m``; 0, the default, is a sharp edge)."""
    from softcontact_env.config import NoduleConfig, TissueConfig
    from softcontact_env.physics.tissue import Tissue

    e_pa = 50e3
    sel = sorted(
        (r for r in rows if r["case"] == "nodule" and r["mesh"] == "fine"),
        key=lambda r: r["offset_over_a"],
    )
    plain = Tissue([TissueConfig(background_youngs_modulus_pa=e_pa, contact_law="linear")])
    depth = np.array([1e-3])
    f_plain = plain.force(depth, np.zeros(1), radius_m, plain.field(np.zeros(1), np.zeros(1)))
    out = []
    for r in sel:
        t = radius_m / r["a_over_t"]
        nodule = NoduleConfig(
            center_m=(r["offset_over_a"] * radius_m, 0.0),
            radius_m=r["rho_over_t"] * t,
            depth_m=t,
            youngs_modulus_pa=e_pa * r["ratio"],
            edge_width_m=edge_width_over_a * radius_m,
        )
        tissue = Tissue(
            [
                TissueConfig(
                    background_youngs_modulus_pa=e_pa, contact_law="linear", nodules=(nodule,)
                )
            ]
        )
        s = tissue.field(np.zeros(1), np.zeros(1))
        law = float(tissue.force(depth, np.zeros(1), radius_m, s)[0][0] / f_plain[0][0])
        out.append(dict(offset_over_a=r["offset_over_a"], fem=r["force_factor"], law=law))
    fem0 = out[0]["fem"] - 1.0
    law0 = out[0]["law"] - 1.0
    for o in out:
        o["fem_footprint"] = (o["fem"] - 1.0) / fem0
        o["law_footprint"] = (o["law"] - 1.0) / law0
        o["error"] = o["law"] / o["fem"] - 1.0
    return out


def best_edge_width(rows: list[dict], radius_m: float = 6e-3) -> tuple[float, float]:
    """The nodule edge width (in punch radii) whose footprint fits the 3-D table best (least
    squares on the force factors), and the largest relative force error with it."""
    from scipy.optimize import minimize_scalar

    def cost(w):
        return sum(o["error"] ** 2 for o in offaxis_law(rows, radius_m, w))

    res = minimize_scalar(cost, bounds=(0.0, 8.0), method="bounded")
    worst = max(abs(o["error"]) for o in offaxis_law(rows, radius_m, res.x))
    return float(res.x), float(worst)


def offaxis_table(folder: Path) -> str:
    """Markdown: the shipped law's nodule footprint against ``fem_offaxis.csv``."""
    rows = read_csv(folder / "fem_offaxis.csv")
    nod = next(r for r in rows if r["case"] == "nodule")
    w, worst = best_edge_width(rows)
    lines = [
        f"nodule a/t = {nod['a_over_t']:g}, rho/t = {nod['rho_over_t']:g} "
        f"(rho = {nod['rho_over_t'] / nod['a_over_t']:g} a), E_inc/E = {nod['ratio']:g}, flat punch",
        "",
        "| offset / a | FEM F/F_hom | law F/F_hom | law / FEM - 1 | FEM footprint | law footprint "
        f"| law, edge {w:.2f} a |",
        "|---|---|---|---|---|---|---|",
    ]
    fitted = offaxis_law(rows, edge_width_over_a=w)
    for o, f in zip(offaxis_law(rows), fitted, strict=True):
        lines.append(
            f"| {o['offset_over_a']:g} | {o['fem']:.4f} | {o['law']:.4f} | {o['error']:+.1%} "
            f"| {round(o['fem_footprint'], 2) + 0.0:.2f} | {round(o['law_footprint'], 2) + 0.0:.2f} "
            f"| {f['error']:+.1%} |"
        )
    lines.append("")
    lines.append(f"best edge width {w:.2f} a (least squares on F/F_hom): largest error {worst:.1%}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["--ratio"]:
        print(ratio_table())
        return 0
    if argv[:1] == ["--offaxis"]:
        try:
            print(offaxis_table(_table_dir(argv[1:])))
        except OSError as exc:
            print(f"tables: {exc}", file=sys.stderr)
            return 2
        return 0
    folder = _table_dir(argv)
    try:
        layer = read_csv(folder / "fem_layer.csv")
        nodule = read_csv(folder / "fem_nodule.csv")
    except OSError as exc:
        print(f"tables: {exc}", file=sys.stderr)
        return 2
    for indenter in ("punch", "sphere"):
        fit, ef, ek = fit_layer(layer, indenter)
        print(
            f"LAYER_FIT[{indenter!r}] = ({', '.join(f'{v:.4g}' for v in fit)})  "
            f"max |error|: force {ef:.1%}, stiffness {ek:.1%}"
        )
        p, e, effect = fit_nodule(nodule, indenter, fit)
        print(
            f"NODULE_FIT[{indenter!r}] = ({', '.join(f'{v:.4g}' for v in p)})  "
            f"max |error|: force {e:.1%} ({effect:.0%} of the largest effect F/F_hom - 1)"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
