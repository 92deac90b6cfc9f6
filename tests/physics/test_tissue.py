"""Tissue field and contact laws against closed forms and finite differences."""

import numpy as np
import pytest

from softcontact_env.config import LayerConfig, NoduleConfig, PatchConfig, TissueConfig, replace
from softcontact_env.physics.tissue import Tissue

R, r = 6e-3, 2e-3


def _tissue(law="linear", **kw):
    cfg = TissueConfig(background_youngs_modulus_pa=80e3, contact_law=law, **kw)
    return Tissue([cfg])


def _sample(tissue, x=0.0, y=0.0):
    return tissue.field(np.array([x]), np.array([y]))


def test_hertz_matches_closed_form():
    t = _tissue("hertz")
    nu, e = 0.5, 80e3
    depth = np.array([1e-4, 1e-3, 4e-3])
    for d in depth:
        f, k = t.force(np.array([d]), np.array([0.0]), R, _sample(t))
        # F = 4 sqrt(R) E d^1.5 / (3 (1 - nu^2)); dF/dd = 2 sqrt(R) E sqrt(d) / (1 - nu^2)
        assert f[0] == pytest.approx(4 * np.sqrt(R) * e * d**1.5 / (3 * (1 - nu**2)), rel=1e-12)
        assert k[0] == pytest.approx(2 * np.sqrt(R) * e * np.sqrt(d) / (1 - nu**2), rel=1e-12)


LAYERED = dict(
    layers=(LayerConfig(depth_m=5e-3, youngs_modulus_pa=300e3),),
    nodules=(
        NoduleConfig(
            center_m=(0.0, 0.0),
            radius_m=4e-3,
            depth_m=2e-3,
            youngs_modulus_pa=500e3,
            edge_width_m=1e-3,
        ),
    ),
)


@pytest.mark.parametrize("law", ["linear", "hertz", "hunt_crossley"])
@pytest.mark.parametrize("layered", [False, True])
def test_local_stiffness_is_the_derivative(law, layered):
    t = _tissue(law, **(LAYERED if layered else {}))
    s = _sample(t, 0.001, 0.0)
    rate = np.array([0.003])
    for d in (2e-4, 1.5e-3, 3e-3, 6e-3):
        h = 1e-8
        fp, _ = t.force(np.array([d + h]), rate, R, s)
        fm, _ = t.force(np.array([d - h]), rate, R, s)
        _, k = t.force(np.array([d]), rate, R, s)
        assert k[0] == pytest.approx((fp[0] - fm[0]) / (2 * h), rel=1e-5)


@pytest.mark.parametrize("law", ["linear", "hertz", "hunt_crossley"])
def test_no_tensile_force(law):
    t = _tissue(law)
    s = _sample(t)
    s3 = type(s)(np.repeat(s.modulus_pa, 3), np.repeat(s.depth_gain_pa, 3, axis=0))
    f, k = t.force(np.array([-1e-3, 0.0, 1e-3]), np.array([0.0, 0.0, -10.0]), R, s3)
    assert np.all(f >= 0)
    assert f[0] == 0 and k[0] == 0 and f[1] == 0
    if law == "hertz":
        assert f[2] > 0  # no damping: indented means pushed
    else:
        assert f[2] == 0  # pulling away fast: damping would pull, the tissue lets go


def test_layer_shows_through_the_contact_radius():
    # a stiffer substrate at h: the flat punch (a = R) feels a fixed share of it whatever the
    # indentation; the sphere (a = sqrt(R d)) more and more as it goes deeper
    layer = (LayerConfig(depth_m=4e-3, youngs_modulus_pa=400e3),)
    punch = _tissue("linear", layers=layer)
    sphere = _tissue("hertz", layers=layer)
    depths = (1e-4, 2e-3, 4e-3, 8e-3)
    k_punch = [punch.force(np.array([d]), np.zeros(1), R, _sample(punch))[1][0] for d in depths]
    e_sphere = [sphere.modulus(_sample(sphere), np.array([d]), R)[0][0] for d in depths]
    assert np.allclose(k_punch, k_punch[0], rtol=1e-12)
    k_surface = 2 * R * 80e3 / 0.75
    # a / h = 1.5: well above the surface's own stiffness, below the substrate's
    assert k_surface * 1.5 < k_punch[0] < k_surface * 5
    assert np.all(np.diff(e_sphere) > 0)
    # chi = sqrt(R d) / h = 0.19 at d = 0.1 mm: compliance 1/E - (1/E - 1/E_sub) V(0.19)
    u = 0.19 / 1.437 + (0.19 / 0.5996) ** 2
    v = u / (1 + u)
    assert e_sphere[0] == pytest.approx(1 / (1 / 80e3 - (1 / 80e3 - 1 / 400e3) * v), rel=0.01)


def test_probe_to_tool_ratio_is_R_over_r_for_the_linear_law():
    t = _tissue("linear")
    s = _sample(t)
    d = np.array([2e-3])
    _, k_tool = t.force(d, np.zeros(1), R, s)
    _, k_probe = t.force(d, np.zeros(1), r, s)
    assert k_tool[0] / k_probe[0] == pytest.approx(R / r, rel=1e-12)


def test_probe_to_tool_ratio_for_hertz_is_sqrt_R_over_r_at_equal_depth():
    # Hertz: dF/dd = 2 sqrt(a d) E / (1 - nu^2), so at equal depth the ratio is sqrt(R/r);
    # the paper's c = R/r holds for the contact radius sqrt(a d), i.e. when the probe is
    # indented R/r times deeper than the tool.
    t = _tissue("hertz")
    s = _sample(t)
    d = np.array([2e-3])
    k_tool = t.force(d, np.zeros(1), R, s)[1][0]
    assert k_tool / t.force(d, np.zeros(1), r, s)[1][0] == pytest.approx(np.sqrt(R / r))
    assert k_tool / t.force(d * R / r, np.zeros(1), r, s)[1][0] == pytest.approx(1.0)


@pytest.mark.parametrize("width", [0.0, 2e-3, 5e-3])
def test_crossing_an_edge_at_10_mm_per_s(width):
    e_in, e_out = 200e3, 50e3
    patch = PatchConfig(
        shape="rectangle",
        center_m=(0.03, 0.0),
        size_m=(0.02, 0.05),
        youngs_modulus_pa=e_in,
        edge_width_m=width,
    )
    t = Tissue([TissueConfig(background_youngs_modulus_pa=e_out, patches=(patch,))])
    dt, v, d = 1e-3, 0.01, 2e-3
    x = np.arange(0.0, 0.03, v * dt)[None, :]  # 10 mm/s for 30 ms... to the patch centre
    s = t.field(x, np.zeros_like(x))
    f = np.array([t.force(np.array([d]), np.zeros(1), R, s.at(k))[0][0] for k in range(x.shape[1])])
    jump = np.abs(np.diff(f)).max()
    df_total = 2 * R * (e_in - e_out) / 0.75 * d
    assert f[-1] - f[0] == pytest.approx(df_total, rel=1e-9)
    if width == 0:
        assert jump == pytest.approx(df_total, rel=1e-9)  # one tick: the step
    else:
        # smoothstep's steepest slope is 1.5/width: per tick at most 1.5 v dt / width of it
        assert jump <= 1.5 * v * dt / width * df_total * (1 + 1e-6)
        assert jump < 0.02 * df_total * 5e-3 / width * 1.01


def test_field_shapes_and_painter_order():
    a = PatchConfig(
        shape="ellipse", center_m=(0.0, 0.0), size_m=(0.02, 0.02), youngs_modulus_pa=1e5
    )
    b = PatchConfig(
        shape="gaussian", center_m=(0.0, 0.0), size_m=(0.003, 0.003), youngs_modulus_pa=3e5
    )
    t = Tissue([TissueConfig(background_youngs_modulus_pa=5e4, patches=(a, b))])
    s = t.field(np.array([[0.0, 0.005, 0.02]]), np.zeros((1, 3)))
    assert s.modulus_pa[0, 0] == pytest.approx(3e5)  # the later (gaussian) patch on top
    assert 1e5 < s.modulus_pa[0, 1] < 3e5
    assert s.modulus_pa[0, 2] == pytest.approx(5e4)


def test_batch_equals_single_runs(rng):
    cfgs = []
    for _ in range(7):
        cfgs.append(
            TissueConfig(
                background_youngs_modulus_pa=float(rng.uniform(3e4, 1e5)),
                contact_law="hunt_crossley",
                patches=(
                    PatchConfig(
                        shape="rectangle",
                        center_m=(float(rng.uniform(0, 0.05)), 0.0),
                        size_m=(0.01, 0.02),
                        youngs_modulus_pa=float(rng.uniform(5e4, 3e5)),
                        edge_width_m=float(rng.uniform(0, 3e-3)),
                    ),
                ),
                **LAYERED,
            )
        )
    batch = Tissue(cfgs)
    x = rng.uniform(0, 0.06, size=(7, 5))
    y = rng.uniform(-0.01, 0.01, size=(7, 5))
    d = rng.uniform(-1e-3, 6e-3, size=7)
    v = rng.uniform(-0.01, 0.01, size=7)
    sb = batch.field(x, y)
    fb, kb = batch.force(d, v, R, sb.at(2))
    for i, c in enumerate(cfgs):
        one = Tissue([c])
        s1 = one.field(x[i : i + 1], y[i : i + 1])
        f1, k1 = one.force(d[i : i + 1], v[i : i + 1], R, s1.at(2))
        assert f1[0] == fb[i] and k1[0] == kb[i]
        assert np.array_equal(s1.modulus_pa[0], sb.modulus_pa[i])


def test_set_config_replaces_one_environment():
    base = TissueConfig()
    t = Tissue([base, base])
    stiffer = replace(base, background_youngs_modulus_pa=2e5)
    t.set_config(1, stiffer)
    s = t.field(np.zeros((2, 1)), np.zeros((2, 1)))
    assert s.modulus_pa[0, 0] == base.background_youngs_modulus_pa
    assert s.modulus_pa[1, 0] == 2e5


def test_a_reset_rows_patch_is_seen_where_the_old_ones_did_not_reach():
    # set_config leaves the batch's slot reach stale until the next field(): a patch moved
    # out of every row's former reach must still be painted, as a tissue built anew paints it
    def cube(x_m):
        patch = PatchConfig(
            shape="rectangle", center_m=(x_m, 0.0), size_m=(0.01, 0.01), youngs_modulus_pa=3e5
        )
        return TissueConfig(patches=(patch,))

    t = Tissue([cube(0.0), cube(0.0)])
    x, y = np.full((2, 3), 0.07), np.zeros((2, 3))
    before = t.field(x, y).modulus_pa
    t.set_config(1, cube(0.07))
    t.set_config(0, cube(0.07))
    after = t.field(x, y).modulus_pa
    fresh = Tissue(list(t.configs)).field(x, y).modulus_pa
    assert (before == TissueConfig().background_youngs_modulus_pa).all()
    assert np.array_equal(after, fresh) and (after == 3e5).all()


def test_drawn_tissues_equal_the_config_codecs_replace():
    # draw_tissue builds its configs with dataclasses.replace (the codec's round trip cost
    # most of a reset): the same configs, value and type, as the codec's validated replace
    # of the same draws (what it called before)
    from softcontact_env.config import load_scenario
    from softcontact_env.physics.scenarios import draw_tissue

    sc = load_scenario("random_tissue")
    rng = np.random.default_rng(3)
    kinds = set()
    for _ in range(60):
        tissue, motion = draw_tissue(sc, rng)
        fields = ("background_youngs_modulus_pa", "patches", "layers", "nodules")
        codec = replace(sc.tissue, **{f: getattr(tissue, f) for f in fields})
        assert codec == tissue and repr(codec) == repr(tissue)
        codec_motion = replace(sc.motion, kind=motion.kind)
        assert codec_motion == motion and repr(codec_motion) == repr(motion)
        kinds.add((bool(tissue.layers), bool(tissue.nodules), motion.kind))
    assert len(kinds) >= 4


@pytest.mark.parametrize("law", ["linear", "hertz"])
def test_set_config_recomputes_its_rows_terms_as_a_full_build_would(law):
    # a reset's set_config recomputes only its own row of the depth terms, in place: the
    # arrays and the plain-float terms must equal a full recomputation bit for bit, after
    # resets of rows to tissues with and without layers and nodules
    from softcontact_env.config import load_scenario
    from softcontact_env.physics.scenarios import draw_tissue

    sc = load_scenario("random_tissue")
    rng = np.random.default_rng(11)
    cfgs = [replace(draw_tissue(sc, rng)[0], contact_law=law) for _ in range(40)]
    with_both = [c for c in cfgs if c.layers and c.nodules]
    assert with_both and any(not (c.layers or c.nodules) for c in cfgs)
    t = Tissue([with_both[0]] * 5)  # every row has the slots of a layer and a nodule
    rows_updated = 0
    for k, new in enumerate(cfgs[:20]):
        i = (3 * k) % 5
        before = t._depths
        t.set_config(i, new)
        if t._depths is not before:
            continue  # it did not fit the slots: rebuilt in full
        rows_updated += 1
        got = {name: getattr(t, name).copy() for name in ("_depths", "_scale", "_cut")}
        terms = [list(row) for row in t._terms]
        t._depth_terms()  # the full recomputation, as before
        for name, value in got.items():
            assert np.array_equal(value, getattr(t, name)), name
        assert terms == t._terms
    assert rows_updated >= 10


@pytest.mark.parametrize("scenario", ["static_cubes", "cardiac"])
def test_contact_at_in_floats_equals_the_batched_contact(scenario):
    # the PyBullet loop's float path and the batched path compute the same contact
    from softcontact_env.config import load_scenario
    from softcontact_env.physics.contact import ContactPhysics

    sc = load_scenario(scenario)
    phys = ContactPhysics(sc, 1)
    rng = np.random.default_rng(1)
    x = rng.uniform(0.0, 0.07, (1, 20))
    plan = phys.prepare(np.array([0.3]), x, np.zeros((1, 20)))
    for k in range(20):
        z = plan.surface_m[:, k] - rng.uniform(-1e-3, 5e-3, 1)
        v = rng.normal(0.0, 0.01, 1)
        p, pr = rng.uniform(0, 1e-3, 1), rng.normal(0.0, 0.01, 1)
        c = phys.contact(plan, k, z, v, None, (p, pr))
        gains = plan.field.depth_gain_pa[0, k]
        got = phys.contact_at(
            0,
            float(plan.surface_m[0, k]),
            float(plan.surface_rate_m_s[0, k]),
            float(z[0]),
            float(v[0]),
            float(p[0]),
            float(pr[0]),
            float(plan.field.modulus_pa[0, k]),
            gains if gains.size else None,
        )
        want = (*c.force_n_rows[:, 0], *c.stiffness_rows[:, 0], c.indentation_m[0])
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=0)
        assert all(isinstance(g, float) for g in got)


@pytest.mark.parametrize("shape", ["rectangle", "ellipse"])
@pytest.mark.parametrize("edge_m", [0.0, 2e-3])
def test_skipping_patches_out_of_reach_changes_nothing(shape, edge_m):
    # the field skips patches whose weight is exactly 0 at every position asked for; with
    # every patch evaluated the field is the same bit for bit, also right at the edges
    patches = tuple(
        PatchConfig(shape, (0.01 * k, 0.002 * k), (0.01, 0.006), 40e3 + 20e3 * k, edge_m)
        for k in range(4)
    )
    t = _tissue(patches=patches)
    every = _tissue(patches=patches)
    every._reached = lambda x, y: list(range(len(patches)))
    rng = np.random.default_rng(4)
    for p in patches:
        # points just inside, on and just outside the reach of each patch, along x and y
        hx = p.size_m[0] / 2 + edge_m / 2
        for dx in (-hx - 1e-9, -hx, 0.0, hx, hx + 1e-9, hx * 1.4):
            x = np.full((1, 5), p.center_m[0] + dx) + rng.uniform(-1e-4, 1e-4, (1, 5))
            y = np.full((1, 5), p.center_m[1]) + rng.uniform(-4e-3, 4e-3, (1, 5))
            a, b = t.field(x, y), every.field(x, y)
            assert np.array_equal(a.modulus_pa, b.modulus_pa)
    # and far from every patch nothing is evaluated
    assert t._reached(np.array([[1.0]]), np.array([[1.0]])) == []


# -- motion with a spatial shape ---------------------------------------------------------------
def _membrane(**kw):
    from softcontact_env.config import MotionConfig

    base = dict(kind="sinusoid", amplitude_m=1e-3, frequency_hz=0.5, mode_shape="membrane")
    return MotionConfig(**{**base, **kw})


@pytest.mark.parametrize("shape", ["rectangle", "circle"])
def test_membrane_moves_most_at_its_centre_and_not_at_its_rim(shape):
    from softcontact_env.physics.motion import SurfaceMotion

    cfg = _membrane(
        membrane_shape=shape, membrane_center_m=(0.04, 0.0), membrane_size_m=(0.08, 0.06)
    )
    m = SurfaceMotion([cfg])
    t = np.full((1, 4), 0.5)  # a quarter period: sin = 1
    x = np.array([[0.04, 0.06, 0.0, 0.09]])  # centre, halfway, on the rim, outside
    z, v = m.evaluate(t, x, np.zeros_like(x))
    assert z[0, 0] == pytest.approx(1e-3, rel=1e-12)
    assert 0.0 < z[0, 1] < 1e-3
    assert z[0, 2] == pytest.approx(0.0, abs=1e-15) and z[0, 3] == 0.0
    # halfway to the rim along x: cos(pi/4) (rectangle) or J0(j01 / 2) (circle)
    want = np.cos(np.pi / 4) if shape == "rectangle" else 0.6698
    assert z[0, 1] / z[0, 0] == pytest.approx(want, rel=1e-3)
    zt, vt = m.evaluate(np.zeros((1, 4)), x, np.zeros_like(x))
    # z' = phi A w cos(w t): the velocity has the same shape
    assert vt[0, 1] / vt[0, 0] == pytest.approx(want, rel=1e-3)


def test_travelling_wave_lags_downstream():
    from softcontact_env.physics.motion import SurfaceMotion

    c = 0.05  # m/s
    m = SurfaceMotion([_membrane(wave_speed_m_s=c, membrane_size_m=(1.0, 1.0))])
    x0 = 0.042
    x = np.array([[x0, x0 + 0.01]])
    t = np.array([[0.5, 0.5 + 0.01 / c]])  # the crest, one transit time later
    z, _ = m.evaluate(t, x, np.zeros_like(x))
    phi = np.cos(np.pi * 0.01 / 1.0)
    assert z[0, 1] == pytest.approx(phi * z[0, 0], rel=1e-9)


def test_uniform_shape_is_the_rigid_plate_and_shipped_membrane_is_overridable():
    from softcontact_env.config import load_scenario
    from softcontact_env.physics.motion import SurfaceMotion

    # the surface under the tool at the path's start, the membrane centre and the path's end
    x = np.array([[0.004, 0.042, 0.08]])
    for shape in ("membrane", "uniform"):
        sc = load_scenario("pulsating_membrane", **{"motion.mode_shape": shape})
        z, _ = SurfaceMotion([sc.motion]).evaluate(np.full((1, 3), 0.5), x, np.zeros_like(x))
        if shape == "uniform":
            assert np.allclose(z, 1e-3, rtol=1e-12)
        else:
            assert z[0, 1] == pytest.approx(1e-3) and z[0, 0] < 0.4e-3 and z[0, 2] < 0.4e-3


def test_plan_surface_follows_the_tool_along_the_membrane():
    from softcontact_env.config import load_scenario
    from softcontact_env.physics.contact import ContactPhysics

    sc = load_scenario("pulsating_membrane")
    phys = ContactPhysics(sc, 2)
    n_t = sc.task.decision_ticks
    # environment 0 at the membrane centre, environment 1 near its rim, same times
    x = np.stack([np.full(n_t, 0.042), np.full(n_t, 0.0)])
    plan = phys.prepare(np.array([0.4, 0.4]), x, np.zeros((2, n_t)))
    ratio = plan.surface_m[1] / plan.surface_m[0]
    assert np.allclose(ratio, np.cos(np.pi * 0.042 / 0.1), rtol=1e-9)


@pytest.mark.parametrize(
    "key, value, field",
    [
        ("motion.mode_shape", "wobbly", "motion.mode_shape"),
        ("motion.membrane_shape", "hexagon", "motion.membrane_shape"),
        ("motion.membrane_size_m", (0.1, -0.01), "motion.membrane_size_m[1]"),
        ("motion.wave_speed_m_s", -1.0, "motion.wave_speed_m_s"),
    ],
)
def test_motion_shape_fields_are_validated(key, value, field):
    from softcontact_env.config import load_scenario

    with pytest.raises(ValueError, match=field.replace("[", r"\[").replace("]", r"\]")):
        load_scenario("pulsating_membrane", **{key: value})


def test_one_env_fast_plan_follows_the_membrane_too():
    # prepare_ahead (the N = 1 path planning several steps at once) and prepare agree on the
    # surface under the tool, which varies with the lateral position on the membrane
    from softcontact_env.config import load_scenario
    from softcontact_env.physics.contact import ContactPhysics

    sc = load_scenario("pulsating_membrane")
    phys = ContactPhysics(sc, 1)
    n_t = sc.task.decision_ticks
    starts = np.array([0.3, 0.3 + n_t * sc.task.dt_s])
    x = np.stack([np.linspace(0.004, 0.01, n_t), np.linspace(0.02, 0.04, n_t)])
    y = np.zeros_like(x)
    plans = phys.prepare_ahead(starts, x, y)
    for j, plan in enumerate(plans):
        one = phys.prepare(starts[j : j + 1], x[j : j + 1], y[j : j + 1])
        np.testing.assert_allclose(plan.surface_m, one.surface_m, rtol=1e-12, atol=0)
        np.testing.assert_allclose(plan.surface_rate_m_s, one.surface_rate_m_s, rtol=1e-12)
    assert not np.allclose(plans[0].surface_m[0, -1], plans[1].surface_m[0, -1])


def _compiled_force(model: Tissue, depth, rate, radii, sample):
    """``Tissue.force`` of (indentors, envs) element by element in the compiled step's contact
    law (``softcontact_env.kernels._modulus_at`` and ``_law``, as ``reduced_step`` and
    ``contact_one`` call them)."""
    from softcontact_env import kernels

    law = kernels.LAW_CODES[model.contact_law]
    sphere = law != 0
    gains = sample.depth_gain_pa
    f, stiff = np.empty(depth.shape), np.empty(depth.shape)
    for i in range(depth.shape[0]):
        r = float(radii[i, 0])
        for n in range(depth.shape[1]):
            d, v, e = float(depth[i, n]), float(rate[i, n]), float(sample.modulus_pa[n])
            de, has_de = 0.0, False
            if gains.shape[1] > 0:
                e, de = kernels._modulus_at(
                    sphere,
                    e,
                    np.ascontiguousarray(gains[n]),
                    model._depths[n],
                    model._scale[n],
                    model._cut[n],
                    model._n_layers,
                    float(model._fit[0]),
                    float(model._fit[1]),
                    d,
                    r,
                )
                has_de = sphere
            tau, alpha = model.damping_time_constant_s, model.hunt_crossley_alpha_s_per_m
            f[i, n], stiff[i, n] = kernels._law(
                law, model._plane, tau, alpha, d, v, r, e, de, has_de
            )
    return f, stiff


@pytest.mark.parametrize("law", ["linear", "hertz", "hunt_crossley"])
def test_compiled_contact_law_equals_numpys_bit_for_bit(law):
    # the compiled steps' contact law (softcontact_env.kernels._modulus_at, _law) on a vector
    # env's (indentors, envs) tick: the same operations element by element as Tissue.force
    # in numpy (procedural tissues with layers and nodules, depths in and out of contact,
    # rates that make damping pull)
    from softcontact_env.config import load_scenario
    from softcontact_env.physics.scenarios import draw_tissue

    sc = load_scenario("random_tissue")
    rng = np.random.default_rng(5)
    cfgs = [replace(draw_tissue(sc, rng)[0], contact_law=law) for _ in range(12)]
    cfgs[3] = replace(cfgs[3], layers=(), nodules=())  # no depth term beside ones with them
    radii = np.array([[5e-3], [1.5e-3]])
    for tissues in (cfgs, [replace(c, layers=(), nodules=()) for c in cfgs]):
        model = Tissue(tissues)
        x = rng.uniform(0.0, 0.08, (12, 40))
        sample = model.field(x, rng.uniform(-0.01, 0.01, (12, 40)))
        for k in range(40):
            depth = rng.uniform(-1e-3, 6e-3, (2, 12))
            rate = rng.normal(0.0, 0.05, (2, 12))
            f, stiff = _compiled_force(model, depth, rate, radii, sample.at(k))
            f_np, stiff_np = model.force(depth, rate, radii, sample.at(k))
            assert np.array_equal(f, f_np) and np.array_equal(stiff, stiff_np)
        assert (f > 0).any() and (f == 0).any()


def test_an_ellipse_has_its_modulus_inside_the_background_outside_and_their_mean_on_its_rim():
    # size_m are the full axes (20 mm x 10 mm); the edge blends over 2 mm centred on the rim
    p = PatchConfig(
        shape="ellipse",
        center_m=(0.01, 0.0),
        size_m=(0.02, 0.01),
        youngs_modulus_pa=2e5,
        edge_width_m=2e-3,
    )
    t = Tissue([TissueConfig(background_youngs_modulus_pa=5e4, patches=(p,))])
    x = np.array([[0.01, 0.014, 0.01, 0.02, 0.01, 0.035]])
    y = np.array([[0.0, 0.002, 0.004, 0.0, 0.005, 0.0]])
    e = t.field(x, y).modulus_pa[0]
    # the centre and well inside (>= 1 mm from the rim): the patch's own modulus
    assert e[:3] == pytest.approx([2e5, 2e5, 2e5], rel=1e-12)
    # on the rim (x = 20 mm on the long axis, y = 5 mm on the short one): half-way
    assert e[3:5] == pytest.approx([1.25e5, 1.25e5], rel=1e-12)
    assert e[5] == pytest.approx(5e4, rel=1e-12)


def test_two_layers_modulus_at_each_position_of_a_row_is_its_own():
    # the depth terms of a row of positions (N, K, terms) are summed per position, as for
    # one position at a time; two layers take the layers-in-sequence path
    cfg = TissueConfig(
        background_youngs_modulus_pa=60e3,
        contact_law="hertz",
        layers=(
            LayerConfig(depth_m=3e-3, youngs_modulus_pa=150e3),
            LayerConfig(depth_m=6e-3, youngs_modulus_pa=400e3),
        ),
        nodules=(
            NoduleConfig(
                center_m=(0.0, 0.0),
                radius_m=3e-3,
                depth_m=2e-3,
                youngs_modulus_pa=500e3,
                edge_width_m=2e-3,
            ),
        ),
    )
    t = Tissue([cfg])
    x = np.array([[0.0, 0.002, 0.003, 0.01]])
    depth = np.array([[1e-3, 2e-3, 3e-3, 4e-3]])
    row, _ = t.modulus(t.field(x, np.zeros_like(x)), depth, R)
    for k in range(x.shape[1]):
        one, _ = t.modulus(t.field(x[:, k], np.zeros(1)), depth[:, k], R)
        assert row[0, k] == pytest.approx(one[0], rel=1e-12)


@pytest.mark.parametrize("law", ["linear", "hertz"])
def test_a_stiff_nodule_under_two_layers_stiffens_the_contact(law):
    layers = (
        LayerConfig(depth_m=4e-3, youngs_modulus_pa=120e3),
        LayerConfig(depth_m=8e-3, youngs_modulus_pa=200e3),
    )
    nodule = NoduleConfig(
        center_m=(0.0, 0.0), radius_m=3e-3, depth_m=1.5e-3, youngs_modulus_pa=600e3
    )
    plain, nodular = (
        Tissue([TissueConfig(background_youngs_modulus_pa=60e3, contact_law=law, **kw)])
        for kw in ({"layers": layers}, {"layers": layers, "nodules": (nodule,)})
    )
    d = np.array([2e-3])
    e_plain = plain.modulus(_sample(plain), d, R)[0][0]
    e_nod = nodular.modulus(_sample(nodular), d, R)[0][0]
    # stiffer than without the nodule, softer than the nodule itself
    assert e_plain < e_nod < 600e3
    # and the float path (modulus_at) agrees with the batched one
    s = _sample(nodular)
    got = nodular.modulus_at(0, float(s.modulus_pa[0]), s.depth_gain_pa[0], 2e-3, R)[0]
    assert got == pytest.approx(e_nod, rel=1e-12)
