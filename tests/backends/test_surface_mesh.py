"""The PyBullet picture's deforming surface (softcontact_env.backends.pybullet.surface_mesh): the deflection
profiles, the relief shading, and the rendered depth buffer under the tool; rendering leaves
the physics untouched."""

from __future__ import annotations

import dataclasses

import numpy as np
import pybullet
import pytest

from softcontact_env.backends.pybullet.surface_mesh import (
    contour_lines,
    deflection_profile,
    grid_axis,
    hillshade,
)
from softcontact_env.config import load_scenario
from softcontact_env.envs import SoftContactEnv
from softcontact_env.physics.tissue import Tissue


@pytest.mark.parametrize("law", ["linear", "hertz"])
def test_deflection_profile_is_continuous_and_tends_to_boussinesq(law):
    tissue_cfg = dataclasses.replace(load_scenario("static_cubes").tissue, contact_law=law)
    tissue = Tissue([tissue_cfg])
    radius, depth, modulus = 6e-3, 1.5e-3, 60e3
    a = radius if law == "linear" else np.sqrt(radius * depth)
    # the indentor's own depth on its axis, and no jump at the contact rim
    assert deflection_profile(np.array([0.0]), depth, radius, law)[0] == pytest.approx(depth)
    rim = deflection_profile(np.array([a * (1 - 1e-9), a * (1 + 1e-9)]), depth, radius, law)
    # (the punch's profile leaves its rim vertically: asin(1 / (1 + e)) = pi/2 - sqrt(2 e))
    assert rim[0] == pytest.approx(rim[1], rel=1e-4)
    # far away the half-space sees a point load: w = F / (pi E* r) (Boussinesq), with F the
    # contact law's force and E* = E / (1 - nu^2)
    force, _ = tissue.law(np.array([depth]), np.array([0.0]), radius, np.array([modulus]))
    e_star = modulus / (1.0 - tissue_cfg.poisson_ratio**2)
    r = 100.0 * a
    far = deflection_profile(np.array([r]), depth, radius, law)[0]
    assert far == pytest.approx(float(force[0]) / (np.pi * e_star * r), rel=1e-3)
    # not in contact: flat
    assert not deflection_profile(np.linspace(0, 0.02, 9), -1e-4, radius, law).any()


def test_grid_axis_refines_around_the_tool():
    xs = grid_axis(0.0, 0.1, 2e-3, 0.05, 0.01, 5e-4)
    assert xs[0] == 0.0 and xs[-1] == 0.1 and np.all(np.diff(xs) > 0)
    near, far = np.abs(xs - 0.05) < 0.009, np.abs(xs - 0.05) > 0.012
    assert np.diff(xs)[near[:-1]].max() <= 5e-4 + 1e-12
    assert np.diff(xs)[far[:-1]].max() == pytest.approx(2e-3, rel=0.05)


def test_relief_shading_and_iso_lines_mark_a_dip():
    x = np.linspace(-0.02, 0.02, 161)
    gx, gy = np.meshgrid(x, x)
    flat = np.zeros_like(gx)
    # a flat field is lit at sin(altitude) everywhere and has no iso-height line
    assert np.allclose(hillshade(flat, (x[1] - x[0], x[1] - x[0])), np.sin(np.radians(45)))
    assert not contour_lines(flat, 2.5e-4).any()
    dip = -deflection_profile(np.hypot(gx, gy), 1e-3, 6e-3, "linear")
    shade = hillshade(dip, (x[1] - x[0], x[1] - x[0]))
    assert shade.min() < 0.5 < shade.max()  # lit and shadowed flanks
    lines = contour_lines(dip, 2.5e-4, width_px=1)
    # one ring per 0.25 mm level crossed (-0.25, -0.5, -0.75 mm) along a radius
    assert np.count_nonzero(np.diff(lines[80, 80:].astype(int)) == 1) == 3


def _rendered_height(sim, x_m: float, y_m: float) -> float:
    """Height (scenario frame, m) of the drawn surface at (x, y) read from the depth buffer of
    a TinyRenderer camera 0.1 m straight above it (the surface's private client)."""
    near, far, size = 0.01, 0.2, 33
    o = sim.origin
    eye = [o[0] + x_m, o[1] + y_m, o[2] + 0.1]
    view = pybullet.computeViewMatrix(eye, [eye[0], eye[1], o[2]], [0.0, 1.0, 0.0])
    proj = pybullet.computeProjectionMatrixFOV(5.0, 1.0, near, far)
    img = sim._surface.client.getCameraImage(
        size, size, view, proj, renderer=pybullet.ER_TINY_RENDERER
    )
    d = float(np.reshape(img[3], (size, size))[size // 2, size // 2])
    # OpenGL depth buffer to eye distance: z_eye = f n / (f - (f - n) d)
    return 0.1 - far * near / (far - (far - near) * d)


def test_rendered_surface_under_the_tool_follows_the_indentation():
    env = SoftContactEnv("pulsating_membrane", backend="pybullet", render_mode="rgb_array")
    env.reset(seed=0)
    sim = env.unwrapped.sim
    action = env.mapper.from_params(1500.0)
    heights, depths = [], []
    for steps in (0, 60, 60):
        for _ in range(steps):
            env.step(action)
        env.render()
        o, face = sim.origin, sim._face
        tx, ty = face[0] - o[0], face[1] - o[1]
        zs, zs_off = sim.physics.motion.evaluate_env(
            0, np.repeat(sim.time_s[:1], 2), [tx, tx + 4e-3], [ty, ty]
        )[0]
        d_tool = zs - (face[2] - o[2])
        # 4 mm from the axis: under the tool face (r = 6 mm), outside the probe (r = 2 mm),
        # the surface's own height there pressed in by the tool's indentation
        h = _rendered_height(sim, tx + 4e-3, ty)
        assert h == pytest.approx(zs_off - max(d_tool, 0.0), abs=5e-5)
        if d_tool > 0:  # on the axis: the probe tip, protruding p beyond the face
            tip = _rendered_height(sim, tx, ty)
            assert tip == pytest.approx(face[2] - o[2] - max(sim._q7, 0.0), abs=5e-5)
        heights.append(h - zs_off)
        depths.append(d_tool)
    env.close()
    print("tool indentation (m) per frame:", depths, "drawn dip (m):", heights)
    assert depths[0] <= 0 < 5e-4 < depths[1]  # no contact at reset, then pressed in
    # the drawn dip under the face is the indentation, frame by frame
    assert heights[0] == pytest.approx(0.0, abs=5e-5)
    assert np.allclose(heights[1:], -np.array(depths[1:]), atol=5e-5)


def test_rendering_leaves_the_physics_unchanged():
    def run(render_mode):
        env = SoftContactEnv(
            "pulsating_membrane", backend="pybullet", render_mode=render_mode, duration_s=0.6
        )
        obs, _ = env.reset(seed=3)
        action = env.mapper.from_params(1500.0)
        rows = [obs]
        for k in range(30):
            obs, reward, *_ = env.step(action)
            rows.append(np.append(obs, reward))
            if render_mode and k % 5 == 0:
                env.render()
        env.close()
        return rows

    plain, rendered = run(None), run("rgb_array")
    assert all(np.array_equal(a, b) for a, b in zip(plain, rendered, strict=True))


def test_human_mode_replaces_its_one_body_and_random_tissue_redraws_its_map():
    env = SoftContactEnv("random_tissue", backend="pybullet", render_mode="rgb_array")
    env.reset(seed=0)
    sim = env.unwrapped.sim
    first = env.render()
    colours = sim._surface._colours
    # the human mode's path (GUI client; here the arm's DIRECT one): one body, replaced
    bodies = sim._p.getNumBodies()
    xs, ys, z = sim.surface_heights()
    for _ in range(2):
        sim._surface.draw_in(sim._p, xs, ys, z)
        assert sim._p.getNumBodies() == bodies + 1
    sim._surface.remove_from(sim._p)
    assert sim._p.getNumBodies() == bodies
    env.reset(seed=1)  # a new procedural tissue: a new stiffness map
    second = env.render()
    assert not np.array_equal(colours, sim._surface._colours)
    assert first.shape == second.shape and not np.array_equal(first, second)
    env.close()
