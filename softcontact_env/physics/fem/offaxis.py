"""The 3-D flat-punch cases behind ``softcontact_env/assets/fem_offaxis.csv``.

A stiff spherical nodule displaced laterally from the punch's axis
(:mod:`softcontact_env.physics.fem.solver3d`). Lengths in units of the punch radius ``a`` = 1, surface
modulus 1, nu = 0.5. Rows (``case`` column):

``homogeneous``
    the block without nodule against Sneddon's ``F = 2 a E d / (1 - nu^2)`` at each mesh
    (``fem_over_closed_form``), and at half the block's extent (the far-field check).
``hertz``
    the paraboloid ``R = 100``, ``d = 0.01`` (Hertz's contact radius ``sqrt(R d) = 1``) on the
    homogeneous block, its contact imposed on the disc ``r <= contact_radius``, against
    Hertz's ``F = 4 sqrt(R) E d^1.5 / (3 (1 - nu^2))``: the largest force over the imposed
    radii is Hertz's (see :func:`softcontact_env.physics.fem.solver3d.solve_punch3d`).
``nodule``
    ``a_over_t``, ``rho_over_t``, ``ratio`` = ``E_inc / E`` (the axisymmetric table's case
    with the largest effect) and ``offset_over_a``: the lateral distance of the nodule's
    centre from the punch's axis; ``force_factor`` = ``F / F_hom`` (F_hom: the homogeneous
    block meshed with the same sizes, so the discretisation error cancels), at each mesh
    (``mesh`` = ``coarse`` | ``fine``; the table is the ``fine`` one, ``coarse`` its
    convergence check).

Columns: ``case, mesh, extent, contact_radius, offset_over_a, a_over_t, rho_over_t, ratio, elements, unknowns,
iterations, force, fem_over_closed_form, force_factor``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from softcontact_env.physics.fem.solver3d import Mesh3DSpec, Nodule3D, build_mesh3d, solve_punch3d
from softcontact_env.physics.fem.tables import SPHERE_D, SPHERE_R, hertz, sneddon

#: (a / t, rho / t, E_inc / E): fem_nodule.csv's punch case with the largest effect (+21 %)
OFFAXIS_CASE = (0.75, 1.5, 5.0)
#: lateral offsets of the nodule's centre, in punch radii (its radius rho = 2 a)
OFFSETS = (0.0, 0.5, 1.0, 2.0, 3.0)
#: element sizes (in a) at the rim, under the contact and on the nodule; growth per distance
MESHES = {
    "coarse": Mesh3DSpec(rim=0.1, contact=0.2, nodule=0.35, slope=0.35),
    "fine": Mesh3DSpec(rim=0.05, contact=0.1, nodule=0.25, slope=0.3),
}
#: imposed contact radii of the paraboloid, in Hertz's sqrt(R d)
HERTZ_RADII = (0.9, 1.0, 1.1)


def _row(case: str, mesh: str, spec: Mesh3DSpec, res: dict, **extra) -> dict:
    row = dict(
        case=case,
        mesh=mesh,
        extent=spec.extent,
        contact_radius=1.0,
        offset_over_a=float("nan"),
        a_over_t=float("nan"),
        rho_over_t=float("nan"),
        ratio=1.0,
        elements=res["elements"],
        unknowns=res["unknowns"],
        iterations=res["iterations"],
        force=res["force"],
        fem_over_closed_form=res["force"] / sneddon(),
        force_factor=1.0,
    )
    row.update(extra)
    return row


def hertz_peak(radii: Sequence[float], forces: Sequence[float]) -> tuple[float, float]:
    """The largest force (N) and its contact radius of a parabola through ``F(a)``."""
    c2, c1, c0 = np.polyfit(radii, forces, 2)
    a = -c1 / (2.0 * c2)
    return float(c0 + c1 * a + c2 * a * a), float(a)


def offaxis_rows(
    meshes: dict[str, Mesh3DSpec] = MESHES,
    offsets: Sequence[float] = OFFSETS,
    case: tuple[float, float, float] = OFFAXIS_CASE,
    far_field: bool = True,
    hertz_radii: Sequence[float] = HERTZ_RADII,
    log: Callable[[str], None] = print,
) -> list[dict]:
    """Homogeneous and off-axis-nodule rows at each mesh (see the module's docstring)."""
    at, rt, q = case
    t = 1.0 / at
    rho = rt * t
    rows = []
    for name, spec in meshes.items():
        hom = solve_punch3d(build_mesh3d(spec))
        rows.append(_row("homogeneous", name, spec, hom))
        log(
            f"  homogeneous, {name} mesh ({hom['elements']} elements, {hom['unknowns']} "
            f"unknowns, {hom['iterations']} MINRES iterations): FEM / Sneddon = "
            f"{hom['force'] / sneddon():.4f}"
        )
        forces = []
        for c in hertz_radii:
            res = solve_punch3d(build_mesh3d(spec, a=c), a=c, d=SPHERE_D, sphere_radius=SPHERE_R)
            forces.append(res["force"])
            row = _row("hertz", name, spec, res, contact_radius=c)
            row["fem_over_closed_form"] = res["force"] / hertz()
            rows.append(row)
        if len(forces) >= 3:
            peak, a_peak = hertz_peak(hertz_radii, forces)
            log(
                f"  paraboloid, {name} mesh: F(a) at a = "
                + ", ".join(f"{c:g}" for c in hertz_radii)
                + " sqrt(R d): largest FEM / Hertz = "
                f"{peak / hertz():.4f} at a = {a_peak:.3f} sqrt(R d)"
            )
        if far_field and name == list(meshes)[-1]:
            half = Mesh3DSpec(**{**spec.__dict__, "extent": spec.extent / 2})
            res = solve_punch3d(build_mesh3d(half))
            rows.append(_row("homogeneous", name, half, res))
            log(
                f"  far field: block {half.extent:g} a instead of {spec.extent:g} a: "
                f"FEM / Sneddon = {res['force'] / sneddon():.4f}"
            )
        for s in offsets:
            nod = Nodule3D(radius=rho, depth=t, ratio=q, offset=s)
            res = solve_punch3d(build_mesh3d(spec, nod), nod)
            g = res["force"] / hom["force"]
            rows.append(
                _row(
                    "nodule",
                    name,
                    spec,
                    res,
                    offset_over_a=s,
                    a_over_t=at,
                    rho_over_t=rt,
                    ratio=q,
                    force_factor=g,
                )
            )
            log(
                f"  nodule a/t = {at:g} rho/t = {rt:g} E_inc/E = {q:g} offset {s:g} a, {name} "
                f"mesh ({res['elements']} elements): F / F_hom = {g:.4f}"
            )
    return rows
