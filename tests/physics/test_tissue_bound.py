"""The depth law's bound E_min <= E_eff <= E_max, on the numpy, plain-float and numba paths."""

import numpy as np
import pytest

from softcontact_env import kernels as compiled
from softcontact_env.physics.tissue import FLOAT_OPS, Tissue
from softcontact_env.physics.tissue_bound import (
    effective_moduli,
    overlapping_nodules,
    random_tissue_corner,
    scan_scenario,
)

R, r = 6e-3, 2e-3
X = 0.005  # the nodules' first centre, under static_cubes' 50 kPa cube
DEPTHS = np.geomspace(1e-4, 8e-3, 9)  # m


def _bounds(tissue: Tissue, sample) -> tuple[float, float]:
    """min / max of E_s and every term's E_q = E_s + dE_q, from the field (no layer)."""
    e_s = float(sample.modulus_pa[0])
    e_q = e_s + sample.depth_gain_pa[0]
    return min(e_s, float(e_q.min())), max(e_s, float(e_q.max()))


def _three_paths(tissue: Tissue, radius: float):
    """E_eff, dE_eff/dd, F and dF/dd at DEPTHS (rate 0.01 m/s) from numpy (Tissue.modulus and
    Tissue.force), plain floats (modulus_at, law) and numba (the compiled steps' _modulus_at
    and _law); asserts the three agree bit for bit."""
    sample = tissue.field(np.array([X]), np.array([0.0]))
    depth = DEPTHS[:, None]
    rate = np.full_like(depth, 0.01)
    radii = np.full((DEPTHS.size, 1), radius)
    e_np, de_np = tissue.modulus(sample, depth, radius)
    f_np, k_np = tissue.force(depth, rate, radii, sample)
    e_s, gains = float(sample.modulus_pa[0]), sample.depth_gain_pa[0]
    sphere = tissue.contact_law != "linear"
    law = compiled.LAW_CODES[tissue.contact_law]
    tau, alpha = tissue.damping_time_constant_s, tissue.hunt_crossley_alpha_s_per_m
    for j, d in enumerate(DEPTHS):
        e, de = tissue.modulus_at(0, e_s, gains, float(d), radius)
        assert (e, de) == (e_np[j, 0], de_np[j, 0])
        e_nb, de_nb = compiled._modulus_at(
            sphere,
            e_s,
            np.ascontiguousarray(gains),
            tissue._depths[0],
            tissue._scale[0],
            tissue._cut[0],
            tissue._n_layers,
            float(tissue._fit[0]),
            float(tissue._fit[1]),
            float(d),
            radius,
        )
        assert (e_nb, de_nb) == (e, de)
        # the compiled steps' contact law on it (reduced_step, contact_one)
        f_nb = compiled._law(law, tissue._plane, tau, alpha, float(d), 0.01, radius, e, de, sphere)
        assert f_nb == (f_np[j, 0], k_np[j, 0])
        # as the PyBullet loop calls it (softcontact_env/physics/contact.py)
        assert tissue.law(float(d), 0.01, radius, e, de, FLOAT_OPS) == (f_np[j, 0], k_np[j, 0])
    return e_np[:, 0], f_np[:, 0], _bounds(tissue, sample)


@pytest.mark.parametrize("radius", [R, r])
@pytest.mark.parametrize("law", ["linear", "hertz", "hunt_crossley"])
@pytest.mark.parametrize("n", [3, 9])
def test_overlapping_stiff_nodules_stay_within_the_moduli_present(n, law, radius):
    # 3 or 9 stiff nodules (200-260 kPa) overlapping under the indentor: their compliance
    # steps add up past 1 / E_s; the law alone gave E_eff < 0 (no force) or huge
    tissue = Tissue([overlapping_nodules(n, law)])
    e, f, (e_min, e_max) = _three_paths(tissue, radius)
    assert e_min == 50e3 and e_max > 200e3
    assert np.all((e >= e_min) & (e <= e_max))
    assert np.all(np.isfinite(f)) and np.all(f > 0.0)
    assert np.any(e == e_max)  # the bound binds here


@pytest.mark.parametrize("law", ["linear", "hertz"])
def test_overlapping_soft_inclusions_do_not_go_below_the_softest(law):
    tissue = Tissue([overlapping_nodules(9, law, soft=True)])
    e, f, (e_min, e_max) = _three_paths(tissue, R)
    assert e_min == 13e3 and e_max == 50e3
    assert np.all((e >= e_min) & (e <= e_max)) and np.any(e == e_min)
    assert np.all(np.isfinite(f)) and np.all(f > 0.0)


@pytest.mark.parametrize("soft", [False, True])
def test_the_law_alone_leaves_the_bounds_where_the_bound_binds(soft):
    # the unbounded law (what E_eff was without the bound) goes out of [E_min, E_max] here,
    # and the bound changes E_eff only where it does
    tissue = Tissue([overlapping_nodules(9, "hertz", soft=soft)])
    m = effective_moduli(tissue, X, 0.0, DEPTHS[:, None], R)
    out = (m["unbounded"] < m["e_min"]) | (m["unbounded"] > m["e_max"])
    assert out.any()
    assert np.array_equal(m["bounded"] != m["unbounded"], out)
    if not soft:
        assert (m["unbounded"] < 0).any()  # the bug: a negative modulus
    one = Tissue([overlapping_nodules(1, "hertz", soft=soft)])
    m1 = effective_moduli(one, X, 0.0, DEPTHS[:, None], R)
    assert np.array_equal(m1["bounded"], m1["unbounded"])  # one term never leaves them


@pytest.mark.slow
def test_the_bound_never_binds_on_random_tissues_draw():
    # sum of the weights at the corner of draw_tissue's ranges < 1: no tissue random_tissue
    # draws can leave [E_min, E_max] (docs/tissue.md); and a scan of some seeds agrees
    tool, probe = random_tissue_corner()
    assert 0.9 < tool < 1.0 and probe < tool
    res = scan_scenario("random_tissue", train=20)
    assert res["points"] > 0 and res["binds"] == 0 and 0.0 < res["closeness"] < 1.0
