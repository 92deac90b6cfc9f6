"""The FEM cases behind the shipped tables (``softcontact_env/assets/fem_*.csv``).

Lengths in units of the contact radius ``a`` = 1 (flat punch: its radius; paraboloid: Hertz's
``sqrt(R d)`` with ``R = 100``, ``d = 0.01``); surface modulus 1; nu = 0.5. Columns:

``fem_homogeneous.csv``
    ``indenter`` (punch | sphere), ``spacing`` (element size near the contact, in a),
    ``elements``, ``fem_over_closed_form``: FEM force over Sneddon's ``2 a E d / (1 - nu^2)``
    or Hertz's ``4 sqrt(R) E d^1.5 / (3 (1 - nu^2))``; ``contact_radius`` (sphere, in a).
``fem_layer.csv``
    ``indenter``, ``chi`` = ``a / h`` (h: layer thickness), ``ratio`` = ``E_sub / E_layer``,
    ``force_factor`` = ``F / F_hom`` (F_hom: the FEM on the same kind of mesh, homogeneous
    layer material, so the discretisation error cancels), ``stiffness_factor`` = ``(dF/dd) /
    (dF_hom/dd)``: equal to the force factor for the punch; ``g + chi g' / 3`` for the sphere
    (F_hom ~ d^1.5, chi ~ d^0.5), with ``g'`` from the table by finite differences in chi.
``fem_nodule.csv``
    ``indenter``, ``a_over_t`` (t: depth of the inclusion's top), ``rho_over_t`` (rho: its
    radius), ``ratio`` = ``E_inc / E``, ``force_factor`` = ``F / F_hom``.

The sphere's stiffness factor on the nodule is not tabulated (one depth per case).
"""

from __future__ import annotations

import csv
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from softcontact_env.physics.fem.solver import (
    Material,
    build_mesh,
    punch_force,
    sphere_force,
    surface_system,
)

CHI_GRID = (0.1, 0.25, 0.5, 0.75, 1.0, 1.5, 2.0, 3.0)
RATIO_GRID = (1.5, 3.0, 5.0, 10.0)
#: (a / t, rho / t, E_inc / E)
NODULE_CASES = tuple(
    (at, rt, q) for q in (2.0, 5.0) for rt in (0.5, 1.5) for at in (0.25, 0.75, 2.0)
)
EXTENT = 200.0  # width and depth of the block, in a
SPHERE_R, SPHERE_D = 100.0, 0.01  # sqrt(R d) = 1
NU = 0.5
PLANE = 1.0 / (1.0 - NU**2)


def sneddon(a: float = 1.0, e: float = 1.0, d: float = 1.0) -> float:
    """Sneddon's flat punch on a half-space: ``F = 2 a E d / (1 - nu^2)``, N."""
    return 2.0 * a * e * d * PLANE


def hertz(radius: float = SPHERE_R, e: float = 1.0, d: float = SPHERE_D) -> float:
    """Hertz's paraboloid on a half-space: ``F = 4 sqrt(R) E d^1.5 / (3 (1 - nu^2))``, N."""
    return 4.0 / 3.0 * np.sqrt(radius) * e * d**1.5 * PLANE


def _solve(
    material: Material,
    spacing: float,
    fine_r: float,
    fine_z: float,
    interfaces: tuple[float, ...] = (),
) -> dict:
    """Punch and sphere on one mesh (one factorisation): forces, contact radius, elements."""
    mesh = build_mesh(1.0, spacing, fine_r, fine_z, EXTENT, interfaces)
    compliance, r = surface_system(mesh, material, 1.6)
    f_sphere, c = sphere_force(compliance, r, SPHERE_R, SPHERE_D)
    return dict(
        punch=punch_force(compliance, r, 1.0, 1.0),
        sphere=f_sphere,
        contact_radius=c,
        elements=mesh.t.shape[1],
    )


def homogeneous_rows(spacings: Sequence[float], log: Callable[[str], None] = print) -> list[dict]:
    rows = []
    for spacing in spacings:
        res = _solve(Material(poisson_ratio=NU), spacing, 2.0, 2.0)
        for indenter, closed in (("punch", sneddon()), ("sphere", hertz())):
            ratio = res[indenter] / closed
            c = res["contact_radius"] if indenter == "sphere" else 1.0
            rows.append(
                dict(
                    indenter=indenter,
                    spacing=spacing,
                    elements=res["elements"],
                    fem_over_closed_form=ratio,
                    contact_radius=c,
                )
            )
            log(
                f"  {indenter:6s} spacing a/{1 / spacing:.0f} ({res['elements']} elements): "
                f"FEM / closed form = {ratio:.4f}, contact radius {c:.3f} a"
            )
    return rows


def layer_rows(
    chis: Sequence[float],
    ratios: Sequence[float],
    spacing: float,
    log: Callable[[str], None] = print,
) -> list[dict]:
    ref = _solve(Material(poisson_ratio=NU), spacing, 2.0, 4.0)
    rows = {"punch": [], "sphere": []}
    for q in ratios:
        for chi in chis:
            h = 1.0 / chi
            mat = Material(poisson_ratio=NU, layer=(h, q))
            res = _solve(mat, spacing, 2.0, max(2.0, min(1.2 * h, 4.0)), (h,))
            for indenter in ("punch", "sphere"):
                g = res[indenter] / ref[indenter]
                c = res["contact_radius"] if indenter == "sphere" else 1.0
                rows[indenter].append(
                    dict(indenter=indenter, chi=chi, ratio=q, force_factor=g, contact_radius=c)
                )
                log(f"  {indenter:6s} a/h = {chi:4.2f} E_sub/E = {q:4.1f}: F / F_hom = {g:.4f}")
    out = []
    for indenter in ("punch", "sphere"):
        for q in ratios:
            block = [r for r in rows[indenter] if r["ratio"] == q]
            g = np.array([r["force_factor"] for r in block])
            x = np.array([r["chi"] for r in block])
            # sphere: (dF/dd) / (dF_hom/dd) = g + chi g'(chi) / 3
            slope = np.gradient(g, x) if x.size > 1 else np.zeros_like(g)
            for r, gi, si, xi in zip(block, g, slope, x, strict=True):
                r["stiffness_factor"] = gi if indenter == "punch" else gi + xi * si / 3.0
            out.extend(block)
    return out


def nodule_rows(
    cases: Sequence[tuple[float, float, float]], spacing: float, log: Callable[[str], None] = print
) -> list[dict]:
    rows = {"punch": [], "sphere": []}
    for at, rt, q in cases:
        t = 1.0 / at
        rho = rt * t
        s = min(spacing, rho / 6.0)
        fine_r, fine_z = max(2.0, 1.2 * rho), t + 2.0 * rho + 0.5
        ref = _solve(Material(poisson_ratio=NU), s, fine_r, fine_z, (t, t + 2 * rho))
        res = _solve(
            Material(poisson_ratio=NU, inclusion=(rho, t, q)), s, fine_r, fine_z, (t, t + 2 * rho)
        )
        for indenter in ("punch", "sphere"):
            g = res[indenter] / ref[indenter]
            rows[indenter].append(
                dict(indenter=indenter, a_over_t=at, rho_over_t=rt, ratio=q, force_factor=g)
            )
            log(
                f"  {indenter:6s} a/t = {at:4.2f} rho/t = {rt:4.2f} E_inc/E = {q:3.1f}: "
                f"F / F_hom = {g:.4f}"
            )
    return rows["punch"] + rows["sphere"]


def dimitriadis(chi: float) -> float:
    """Dimitriadis et al. (Biophys. J. 82:2798, 2002) for a sphere on an incompressible layer
    bonded to a rigid substrate: ``F / F_Hertz = 1 + 1.133 chi + 1.283 chi^2 + 0.769 chi^3
    + 0.0975 chi^4``, ``chi = sqrt(R d) / h`` (valid for chi <~ 1)."""
    return 1 + 1.133 * chi + 1.283 * chi**2 + 0.769 * chi**3 + 0.0975 * chi**4


def dimitriadis_rows(
    chis: Sequence[float], spacing: float, ratio: float = 1e3, log: Callable[[str], None] = print
) -> list[dict]:
    """The sphere on a layer over a near-rigid substrate (``ratio`` x stiffer) against
    :func:`dimitriadis`."""
    ref = _solve(Material(poisson_ratio=NU), spacing, 2.0, 4.0)["sphere"]
    rows = []
    for chi in chis:
        h = 1.0 / chi
        res = _solve(
            Material(poisson_ratio=NU, layer=(h, ratio)),
            spacing,
            2.0,
            max(2.0, min(1.2 * h, 4.0)),
            (h,),
        )
        g = res["sphere"] / ref
        rows.append(dict(chi=chi, ratio=ratio, fem=g, dimitriadis=dimitriadis(chi)))
        log(
            f"  a/h = {chi:4.2f}: FEM {g:.4f}, Dimitriadis {dimitriadis(chi):.4f} "
            f"({g / dimitriadis(chi) - 1:+.1%})"
        )
    return rows


def write_csv(path: Path, rows: list[dict]) -> None:
    with open(path, "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
        writer.writeheader()
        for r in rows:
            writer.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})


def read_csv(path: Path) -> list[dict]:
    """Rows of a table, numbers as floats (the text columns ``indenter``, ``case`` and
    ``mesh`` as strings)."""
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    for r in rows:
        for k, v in r.items():
            if k not in ("indenter", "case", "mesh"):
                r[k] = float(v)
    return rows
