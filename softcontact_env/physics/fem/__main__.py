"""``python -m softcontact_env.physics.fem --out DIR``: regenerate the finite-element tables.

Writes ``fem_homogeneous.csv`` (the closed-form check and its mesh convergence),
``fem_layer.csv`` (soft layer bonded on a stiffer substrate), ``fem_dimitriadis.csv`` (a
near-rigid substrate against Dimitriadis et al. 2002) and ``fem_nodule.csv`` (a stiff
spherical inclusion on the axis) and ``fem_offaxis.csv`` (3-D: the flat punch over a nodule
displaced from its axis) to ``DIR``, printing the mesh-convergence check. Needs the
optional extra ``fem`` (scikit-fem; gmsh and pyamg for the 3-D table). Takes about half an hour on 2 busy shared cores;
``--only NAME`` regenerates one table, ``--quick`` runs one tiny case of each kind.

All lengths are in units of the contact radius ``a`` (flat punch: its radius; sphere:
Hertz's ``sqrt(R d)``): the small-strain problem depends only on the ratios, so the tables
are dimensionless. See :mod:`softcontact_env.physics.fem.tables` for the columns.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from softcontact_env.physics.fem.tables import (
    CHI_GRID,
    NODULE_CASES,
    RATIO_GRID,
    dimitriadis_rows,
    homogeneous_rows,
    layer_rows,
    nodule_rows,
    write_csv,
)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m softcontact_env.physics.fem", description=__doc__.split("\n")[0]
    )
    parser.add_argument("--out", required=True, help="folder for the CSV tables")
    parser.add_argument("--quick", action="store_true", help="one tiny case of each kind")
    parser.add_argument(
        "--only",
        choices=("homogeneous", "layer", "nodule", "dimitriadis", "offaxis"),
        help="regenerate one table only",
    )
    args = parser.parse_args(argv)
    try:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        print(f"--out={args.out!r}: {exc}", file=sys.stderr)
        return 2
    t0 = time.perf_counter()
    if args.quick:
        spacings, chis, ratios, nodules = (0.25,), (1.0,), (3.0,), NODULE_CASES[:1]
        spacing = 0.25
    else:
        spacings, chis, ratios, nodules = (
            (1 / 8, 1 / 12, 1 / 16),
            CHI_GRID,
            RATIO_GRID,
            NODULE_CASES,
        )
        spacing = 1 / 8
    if args.only in (None, "homogeneous"):
        print("mesh convergence, homogeneous half-space (FEM / closed form):")
        write_csv(out / "fem_homogeneous.csv", homogeneous_rows(spacings, log=print))
    if args.only in (None, "layer"):
        _layers(out, chis, ratios, spacing, args.quick)
    if args.only in (None, "dimitriadis"):
        print("sphere on a layer over a near-rigid (1000x) substrate vs Dimitriadis et al. 2002:")
        write_csv(
            out / "fem_dimitriadis.csv",
            dimitriadis_rows((0.25, 0.5, 1.0) if not args.quick else (0.5,), spacing),
        )
    if args.only in (None, "nodule"):
        print("stiff spherical inclusion on the axis:")
        write_csv(out / "fem_nodule.csv", nodule_rows(nodules, spacing, log=print))
    if args.only in (None, "offaxis"):
        try:
            _offaxis(out, args.quick)
        except ImportError as exc:
            print(f"--only offaxis needs gmsh and pyamg (the fem extra): {exc}", file=sys.stderr)
            return 2
    print(f"done in {time.perf_counter() - t0:.0f} s -> {out}")
    return 0


def _offaxis(out: Path, quick: bool) -> None:
    from softcontact_env.physics.fem.offaxis import MESHES, OFFSETS, offaxis_rows
    from softcontact_env.physics.fem.solver3d import Mesh3DSpec

    print("3-D flat punch, stiff nodule displaced from the axis (half block, P2/P1 tetrahedra):")
    if quick:
        meshes = {"coarse": Mesh3DSpec(rim=0.2, contact=0.3, nodule=0.5, slope=0.5, extent=20)}
        rows = offaxis_rows(meshes, OFFSETS[:1], far_field=False, hertz_radii=(1.0,), log=print)
    else:
        meshes = MESHES
        rows = offaxis_rows(meshes, OFFSETS, log=print)
    names = list(meshes)
    if len(names) > 1:
        print(f"mesh convergence, F / F_hom at the {names[0]} -> {names[-1]} mesh:")
        for s in OFFSETS:
            g = [
                next(
                    r["force_factor"]
                    for r in rows
                    if r["case"] == "nodule" and r["mesh"] == m and r["offset_over_a"] == s
                )
                for m in (names[0], names[-1])
            ]
            print(f"  offset {s:g} a: {g[0]:.4f} -> {g[1]:.4f} ({g[1] / g[0] - 1:+.2%})")
    write_csv(out / "fem_offaxis.csv", rows)


def _layers(out: Path, chis, ratios, spacing: float, quick: bool) -> None:
    print("soft layer on a stiffer substrate:")
    layer = layer_rows(chis, ratios, spacing, log=print)
    if not quick:
        print("mesh convergence, layer chi = 1, ratio = 10 (factor at two spacings):")
        check = layer_rows((1.0,), (10.0,), spacing / 1.5, log=print)
        for fine in check:
            coarse = next(
                r
                for r in layer
                if r["indenter"] == fine["indenter"] and r["chi"] == 1.0 and r["ratio"] == 10.0
            )
            print(
                f"  {fine['indenter']}: element a/{1 / spacing:.0f} -> "
                f"{coarse['force_factor']:.4f}, a/{1.5 / spacing:.0f} -> {fine['force_factor']:.4f}"
            )
    write_csv(out / "fem_layer.csv", layer)


if __name__ == "__main__":
    raise SystemExit(main())
