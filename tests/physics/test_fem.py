"""The shipped finite-element tables against the closed forms and the depth law.

No FEM at test time except two tiny smoke cases, axisymmetric and 3-D (skipped without the
``fem`` extra): the tables in ``softcontact_env/assets`` are read, not regenerated.
"""

from importlib import resources
from pathlib import Path

import numpy as np
import pytest

from softcontact_env.config import LayerConfig, NoduleConfig, TissueConfig
from softcontact_env.physics.fem.tables import read_csv
from softcontact_env.physics.tissue import Tissue

ASSETS = Path(str(resources.files("softcontact_env") / "assets"))
TOOL_M, PROBE_M = 6e-3, 2e-3
E_PA = 50e3
#: the depth law's stated error against the FEM tables (docs/tissue.md)
LAYER_TOL = 0.08
NODULE_TOL = 0.025


def _rows(name):
    return read_csv(ASSETS / name)


def test_homogeneous_fem_matches_sneddon_and_hertz_within_3_percent_and_converges():
    rows = _rows("fem_homogeneous.csv")
    for indenter in ("punch", "sphere"):
        sel = sorted((r for r in rows if r["indenter"] == indenter), key=lambda r: -r["spacing"])
        err = [abs(r["fem_over_closed_form"] - 1.0) for r in sel]
        assert err[-1] < 0.03, indenter
        # refining the mesh does not move the result away from the closed form
        assert err[-1] <= err[0] + 1e-4
        if indenter == "sphere":
            assert sel[-1]["contact_radius"] == pytest.approx(1.0, abs=0.07)  # Hertz: sqrt(R d)


def _stiffness(tissue, radius, depth):
    s = tissue.field(np.zeros(1), np.zeros(1))
    return tissue.force(
        np.array([depth]), np.zeros(1), radius, s.at(0) if s.modulus_pa.ndim > 1 else s
    )[1][0]


@pytest.mark.parametrize("radius", [TOOL_M, PROBE_M])
def test_layer_law_matches_the_fem_table(radius):
    rows = _rows("fem_layer.csv")
    worst = 0.0
    for r in rows:
        law = "linear" if r["indenter"] == "punch" else "hertz"
        # sphere: d = 1 mm, a = sqrt(R d); punch: a = R
        depth = 1e-3
        a = radius if law == "linear" else np.sqrt(radius * depth)
        h = a / r["chi"]
        layered = Tissue(
            [
                TissueConfig(
                    background_youngs_modulus_pa=E_PA,
                    contact_law=law,
                    layers=(LayerConfig(depth_m=h, youngs_modulus_pa=E_PA * r["ratio"]),),
                )
            ]
        )
        plain = Tissue([TissueConfig(background_youngs_modulus_pa=E_PA, contact_law=law)])
        got = _stiffness(layered, radius, depth) / _stiffness(plain, radius, depth)
        err = abs(got / r["stiffness_factor"] - 1.0)
        worst = max(worst, err)
    assert worst < LAYER_TOL


@pytest.mark.parametrize("radius", [TOOL_M, PROBE_M])
def test_nodule_law_matches_the_fem_table(radius):
    rows = _rows("fem_nodule.csv")
    worst = 0.0
    for r in rows:
        law = "linear" if r["indenter"] == "punch" else "hertz"
        depth = 1e-3
        a = radius if law == "linear" else np.sqrt(radius * depth)
        t = a / r["a_over_t"]
        nodular = Tissue(
            [
                TissueConfig(
                    background_youngs_modulus_pa=E_PA,
                    contact_law=law,
                    nodules=(
                        NoduleConfig(
                            center_m=(0.0, 0.0),
                            radius_m=r["rho_over_t"] * t,
                            depth_m=t,
                            youngs_modulus_pa=E_PA * r["ratio"],
                        ),
                    ),
                )
            ]
        )
        plain = Tissue([TissueConfig(background_youngs_modulus_pa=E_PA, contact_law=law)])
        s_n, s_p = (x.field(np.zeros(1), np.zeros(1)) for x in (nodular, plain))
        # the force factor F / F_hom (the table's column for both indenters)
        f_n = nodular.force(np.array([depth]), np.zeros(1), radius, s_n)[0][0]
        f_p = plain.force(np.array([depth]), np.zeros(1), radius, s_p)[0][0]
        worst = max(worst, abs(f_n / f_p / r["force_factor"] - 1.0))
    assert worst < NODULE_TOL


def test_probe_feels_a_stiff_substrate_less_than_the_tool():
    # the FEM table: the smaller contact (probe) sees less of the substrate at equal depth
    rows = [r for r in _rows("fem_layer.csv") if r["indenter"] == "punch" and r["ratio"] == 5.0]
    factor = {r["chi"]: r["stiffness_factor"] for r in rows}
    h = 6e-3  # tool chi = 1, probe chi = 1/3
    t = Tissue(
        [
            TissueConfig(
                background_youngs_modulus_pa=E_PA,
                contact_law="linear",
                layers=(LayerConfig(depth_m=h, youngs_modulus_pa=5 * E_PA),),
            )
        ]
    )
    k_tool, k_probe = (_stiffness(t, a, 1e-3) for a in (TOOL_M, PROBE_M))
    ratio = k_probe / k_tool
    assert ratio < PROBE_M / TOOL_M  # not the paper's homogeneous 1 / c
    assert factor[1.0] > factor[0.5] > 1.0


def test_fem_smoke_flat_punch():
    pytest.importorskip("skfem")
    from softcontact_env.physics.fem.solver import Material, build_mesh, solve_punch

    mesh = build_mesh(1.0, 0.25, 1.5, 1.5, 40.0)
    f = solve_punch(mesh, Material(), 1.0, 1.0)
    # Sneddon: F = 2 a E d / (1 - nu^2) = 8/3 (coarse mesh, small block: within 6 %)
    assert f == pytest.approx(8.0 / 3.0, rel=0.06)
    assert f > 8.0 / 3.0  # a clamped finite block is stiffer than the half-space


# -- the 3-D table: a nodule displaced from the flat punch's axis ------------------------
#: the law's stated error against fem_offaxis.csv (docs/tissue.md), F / F_hom with the
#: sharp-edged footprint (NoduleConfig.edge_width_m = 0): up to half a nodule radius off the
#: axis, and from the rim outwards (python -m softcontact_env.physics.fem.fit --offaxis)
FOOTPRINT_TOL_INSIDE = 0.025
FOOTPRINT_TOL_OUTSIDE = 0.06
#: the 3-D on-axis nodule against the axisymmetric table (two independent discretisations)
CROSS_TOL = 0.01


def _offaxis():
    return _rows("fem_offaxis.csv")


def test_offaxis_3d_homogeneous_matches_sneddon_within_3_percent_and_converges():
    rows = [r for r in _offaxis() if r["case"] == "homogeneous"]
    full = max(r["extent"] for r in rows)
    by_mesh = {r["mesh"]: r for r in rows if r["extent"] == full}
    coarse, fine = by_mesh["coarse"], by_mesh["fine"]
    assert abs(fine["fem_over_closed_form"] - 1.0) < 0.03
    assert fine["elements"] > coarse["elements"]
    # refining moves the 3-D result towards Sneddon (a clamped finite block is stiffer)
    assert 1.0 < fine["fem_over_closed_form"] < coarse["fem_over_closed_form"]
    # the far field: halving the block stiffens it, by less than the 3 % budget
    half = next(r for r in rows if r["extent"] < full)
    assert fine["fem_over_closed_form"] < half["fem_over_closed_form"] < 1.03


def test_offaxis_3d_paraboloid_matches_hertz_within_3_percent():
    from softcontact_env.physics.fem.offaxis import hertz_peak

    rows = [r for r in _offaxis() if r["case"] == "hertz"]
    err = {}
    for mesh in ("coarse", "fine"):
        sel = sorted((r for r in rows if r["mesh"] == mesh), key=lambda r: r["contact_radius"])
        assert len(sel) >= 3
        peak, at = hertz_peak(
            [r["contact_radius"] for r in sel], [r["fem_over_closed_form"] for r in sel]
        )
        err[mesh] = abs(peak - 1.0)
        # the force is largest at Hertz's contact radius sqrt(R d)
        assert at == pytest.approx(1.0, abs=0.05), mesh
    assert err["fine"] < 0.03
    assert err["fine"] <= err["coarse"] + 1e-3


def test_offaxis_3d_on_axis_matches_the_axisymmetric_table_and_converges():
    rows = [r for r in _offaxis() if r["case"] == "nodule"]
    on_axis = {r["mesh"]: r for r in rows if r["offset_over_a"] == 0.0}
    case = on_axis["fine"]
    axi = next(
        r
        for r in _rows("fem_nodule.csv")
        if r["indenter"] == "punch"
        and (r["a_over_t"], r["rho_over_t"], r["ratio"])
        == (case["a_over_t"], case["rho_over_t"], case["ratio"])
    )
    assert case["force_factor"] == pytest.approx(axi["force_factor"], rel=CROSS_TOL)
    for s in {r["offset_over_a"] for r in rows}:
        g = {r["mesh"]: r["force_factor"] for r in rows if r["offset_over_a"] == s}
        assert g["fine"] == pytest.approx(g["coarse"], rel=0.01), s


def test_offaxis_3d_effect_fades_with_the_lateral_offset():
    rows = sorted(
        (r for r in _offaxis() if r["case"] == "nodule" and r["mesh"] == "fine"),
        key=lambda r: r["offset_over_a"],
    )
    g = np.array([r["force_factor"] for r in rows])
    assert np.all(np.diff(g) < 0.0)
    assert g[-1] > 1.0  # still felt one and a half nodule radii off the axis


@pytest.mark.parametrize("radius", [TOOL_M, PROBE_M])
def test_nodule_footprint_against_the_3d_table(radius):
    from softcontact_env.physics.fem.fit import best_edge_width, offaxis_law

    rows = _offaxis()
    law = offaxis_law(rows, radius)
    # the nodule's radius in punch radii: (rho / t) / (a / t)
    rho_over_a = next(r["rho_over_t"] / r["a_over_t"] for r in rows if r["case"] == "nodule")
    inside = [o for o in law if o["offset_over_a"] < rho_over_a]
    outside = [o for o in law if o["offset_over_a"] >= rho_over_a]
    assert inside and outside
    assert max(abs(o["error"]) for o in inside) < FOOTPRINT_TOL_INSIDE
    assert max(abs(o["error"]) for o in outside) < FOOTPRINT_TOL_OUTSIDE
    # the sharp edge over-predicts the effect inside the rim and misses it outside
    assert all(o["law_footprint"] >= o["fem_footprint"] for o in inside)
    assert all(
        o["law_footprint"] < o["fem_footprint"] for o in law if o["offset_over_a"] > rho_over_a
    )
    # the best edge width fixes the far side, not the rim: the law blends the modulus, so
    # on the rim (g = 1/2) it keeps most of the compliance step whatever the width
    width, worst = best_edge_width(rows, radius)
    fitted = offaxis_law(rows, radius, width)
    assert width > 0.0 and worst < FOOTPRINT_TOL_OUTSIDE
    beyond = [o for o in fitted if o["offset_over_a"] > rho_over_a]
    assert max(abs(o["error"]) for o in beyond) < 0.01


def test_fem_smoke_3d_flat_punch():
    pytest.importorskip("skfem")
    pytest.importorskip("gmsh")
    pytest.importorskip("pyamg")
    from softcontact_env.physics.fem.solver3d import Mesh3DSpec, build_mesh3d, solve_punch3d

    spec = Mesh3DSpec(rim=0.2, contact=0.3, slope=0.5, extent=20.0)
    res = solve_punch3d(build_mesh3d(spec))
    # Sneddon: 8/3; a coarse, small (20 a), clamped block is stiffer, by under 12 %
    assert 8.0 / 3.0 < res["force"] < 1.12 * 8.0 / 3.0
