"""The PyBullet picture's tissue surface: a mesh that follows the motion and the indentation.

Visual only: nothing here feeds the contact physics (the forces come from the analytic laws of
:mod:`softcontact_env.physics.tissue`), and nothing runs in the 1 kHz loop -- the mesh is rebuilt once
per rendered frame (:meth:`PyBulletBackend.render`).

The height of the surface at lateral position ``(x, y)`` (scenario frame, m) is::

    z(x, y, t) = z_s(x, y, t) - w(x, y)

with ``z_s`` the motion including its spatial shape (:meth:`SurfaceMotion.evaluate_env`:
``phi(x, y) z(t)`` for ``motion.mode_shape = membrane``) and ``w`` the deflection of a
half-space under the tool and the probe (:func:`deflection_profile`), centred on the tool
axis (the probe is concentric) with the indentations ``d_tool = z_s - z_face`` and
``d_probe = d_tool + p`` of the contact law. The two indentors' profiles are combined by
their maximum, a rigid-indentor picture (inside the tool face the surface sits on the face,
inside the probe on the tip) rather than a solution of the combined contact problem.

The mesh is coloured by the surface modulus (:func:`softcontact_env.physics.tissue.stiffness_image`,
viridis on a log scale) through a texture; its grid is refined around the tool so that the
dip's rim is resolved. The geometry is drawn at true scale, and a dip of 1-3 mm on a 0.1 m
surface seen from 0.4 m spans a few pixels only, so the texture is also hill-shaded each
frame (cartographic relief shading: the colour times ``max(0, n . l)`` with the normal ``n``
of the height field scaled by ``shade_z_factor``, default 10, and the light ``l`` from
azimuth 315 deg, altitude 45 deg, blended with ``1 - shade_strength`` of flat colour): the
dip and the membrane's bulge show as light and shadow without changing their drawn heights.

Why a second physics client: PyBullet cannot change a rigid body's mesh after it is made
(``resetMeshData`` is for soft bodies; ``replaceHeightfieldData`` does not update the
TinyRenderer's copy), and every ``createVisualShape`` keeps its vertex data until the
simulation is reset. So for ``rgb_array`` the surface lives alone in a private ``DIRECT``
client that is reset before every frame (no memory growth), rendered with the same camera as
the arm, and the two images are composited by their depth buffers. In ``human`` mode (the GUI
draws the arm's own client) the mesh body is replaced in that client instead, which keeps
about 0.25 MB of vertex data per rendered frame until the environment is closed.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Callable

import numpy as np
import pybullet
from pybullet_utils import bullet_client

from softcontact_env.physics.motion import SurfaceMotion
from softcontact_env.physics.tissue import Tissue, stiffness_image

__all__ = [
    "SurfaceMesh",
    "deflection_profile",
    "grid_axis",
    "hillshade",
    "contour_lines",
    "composite",
]


def deflection_profile(
    r_m: np.ndarray, depth_m: float, radius_m: float, contact_law: str
) -> np.ndarray:
    """Surface deflection ``w(r)`` (m, positive into the tissue) of an elastic half-space at
    distance ``r_m`` (m) from the axis of a rigid axisymmetric indentor pressed ``depth_m``
    (m) deep; zero everywhere when ``depth_m <= 0``.

    ``contact_law = "linear"``: a flat-ended cylinder of radius ``a = radius_m`` (Sneddon's
    punch); ``"hertz"`` or ``"hunt_crossley"``: a sphere (paraboloid) of radius
    ``R = radius_m``, contact radius ``a = sqrt(R d)``. Both are independent of the modulus
    and of Poisson's ratio.
    """
    r = np.asarray(r_m, dtype=float)
    if depth_m <= 0.0:
        return np.zeros_like(r)
    d = float(depth_m)
    if contact_law == "linear":
        a = float(radius_m)
        # flat punch (Sneddon 1965, Int. J. Eng. Sci. 3:47; Johnson, Contact Mechanics, 1985,
        # ch. 3): w = d for r <= a;  w = (2 d / pi) asin(a / r) for r > a
        rho = np.maximum(r / a, 1.0)
        return np.where(r <= a, d, (2.0 * d / np.pi) * np.arcsin(1.0 / rho))
    a = float(np.sqrt(radius_m * d))
    rho = np.maximum(r / a, 1.0)
    # Hertz sphere (Hertz pressure p0 sqrt(1 - r^2/a^2) on a half-space: Johnson 1985, ch. 3;
    # Sneddon 1965 for the paraboloid), with a^2 = R d:
    #   w = d (1 - r^2 / (2 a^2))                                   for r <= a
    #   w = (d / pi) [(2 - r^2 / a^2) asin(a / r) + sqrt(r^2 / a^2 - 1)]   for r > a
    inside = d * (1.0 - 0.5 * (r / a) ** 2)
    outside = (d / np.pi) * ((2.0 - rho**2) * np.arcsin(1.0 / rho) + np.sqrt(rho**2 - 1.0))
    return np.where(r <= a, inside, outside)


def grid_axis(
    lo_m: float, hi_m: float, coarse_m: float, center_m: float, half_width_m: float, fine_m: float
) -> np.ndarray:
    """Sorted grid coordinates (m) over ``[lo_m, hi_m]``: spacing ``coarse_m`` everywhere and
    ``fine_m`` within ``half_width_m`` of ``center_m``."""
    n = max(2, int(np.ceil((hi_m - lo_m) / coarse_m)) + 1)
    coarse = np.linspace(lo_m, hi_m, n)
    a, b = max(lo_m, center_m - half_width_m), min(hi_m, center_m + half_width_m)
    if b <= a:
        return coarse
    fine = np.linspace(a, b, max(2, int(np.ceil((b - a) / fine_m)) + 1))
    keep = (coarse < a - 0.5 * fine_m) | (coarse > b + 0.5 * fine_m)
    return np.sort(np.concatenate([coarse[keep], fine]))


def hillshade(
    z_m: np.ndarray,
    spacing_m: tuple[float, float],
    z_factor: float = 10.0,
    azimuth_deg: float = 315.0,
    altitude_deg: float = 45.0,
) -> np.ndarray:
    """Relief shading in [0, 1] of a height field ``z_m`` (ny, nx; m) sampled every
    ``spacing_m = (dy, dx)`` (m, row and column steps; a negative ``dy`` for rows running
    from +y down): ``max(0, n . l)`` with ``n`` the unit normal of ``z_factor * z`` and ``l``
    the unit vector towards a light at the azimuth (clockwise from +y) and altitude given."""
    dzdy, dzdx = np.gradient(z_factor * np.asarray(z_m, dtype=float), *spacing_m)
    az, alt = np.radians(azimuth_deg), np.radians(altitude_deg)
    light = np.array([np.sin(az) * np.cos(alt), np.cos(az) * np.cos(alt), np.sin(alt)])
    # n = (-dz/dx, -dz/dy, 1) / sqrt(1 + |grad z|^2)
    dot = -dzdx * light[0] - dzdy * light[1] + light[2]
    return np.clip(dot / np.sqrt(1.0 + dzdx**2 + dzdy**2), 0.0, 1.0)


def contour_lines(z_m: np.ndarray, interval_m: float, width_px: int = 3) -> np.ndarray:
    """Mask (ny, nx) of the iso-height lines ``z = k * interval_m``, ``k != 0``, of a height
    field ``z_m`` (m), about ``width_px`` pixels wide (level 0, the rest height, is left out:
    the flat tissue outside the motion sits on it)."""
    from scipy.ndimage import binary_dilation

    level = np.floor(np.asarray(z_m) / interval_m)
    line = np.zeros(level.shape, dtype=bool)
    for axis in (0, 1):
        a = np.swapaxes(level, 0, axis)
        # the level crossed between neighbours: the larger index, at height index * interval
        crossed = (a[1:] != a[:-1]) & (np.maximum(a[1:], a[:-1]) != 0)
        np.swapaxes(line, 0, axis)[:-1] |= crossed
    return binary_dilation(line, iterations=max(0, (width_px - 1) // 2)) if width_px > 1 else line


def _triangles(nx: int, ny: int) -> list[int]:
    """Vertex indices of the two counter-clockwise (seen from +z) triangles of every cell of
    a row-major (ny, nx) grid whose y grows with the row."""
    j, i = np.meshgrid(np.arange(ny - 1), np.arange(nx - 1), indexing="ij")
    a = (j * nx + i).ravel()
    b, c, d = a + 1, a + nx + 1, a + nx
    return np.stack([a, b, c, a, c, d], axis=1).ravel().tolist()


class SurfaceMesh:
    """The deforming, stiffness-coloured surface of one environment (env 0 of a backend).

    Parameters
    ----------
    tissue : Tissue
        Its surface modulus colours the mesh (environment 0).
    motion : SurfaceMotion
        The surface motion with its spatial shape (environment 0).
    contact_law : {"linear", "hertz", "hunt_crossley"}
        Selects the indentor profile of :func:`deflection_profile`.
    tool_radius_m, probe_radius_m : float
        Radii of the tool face and the probe tip (m).
    lo_m, hi_m : (2,) array
        Corners of the drawn rectangle in the scenario frame (m).
    origin_m : (3,) array
        World position of the scenario frame's origin (m).
    coarse_m, fine_m, fine_half_width_m : float
        Grid spacing away from and near the tool, and the half width of the refined band (m).
    shade_z_factor : float
        Vertical exaggeration of the texture's relief shading only (not of the geometry).
    shade_strength : float
        Weight of the relief shading in the texture, in [0, 1] (0: flat stiffness colours).
    contour_m : float
        Height interval (m) of the iso-height lines drawn on the texture (0: none).
    make_client : callable, optional
        Makes the private client (default: a plain ``DIRECT`` BulletClient).
    """

    def __init__(
        self,
        tissue: Tissue,
        motion: SurfaceMotion,
        contact_law: str,
        tool_radius_m: float,
        probe_radius_m: float,
        lo_m,
        hi_m,
        origin_m,
        coarse_m: float = 3e-3,
        fine_m: float = 7.5e-4,
        fine_half_width_m: float = 0.015,
        shade_z_factor: float = 10.0,
        shade_strength: float = 0.6,
        contour_m: float = 2.5e-4,
        make_client: Callable[[], bullet_client.BulletClient] | None = None,
    ):
        for name, value in (("coarse_m", coarse_m), ("fine_m", fine_m)):
            if not value > 0:
                raise ValueError(f"{name}={value!r}: must be > 0")
        self.tissue = tissue
        self.motion = motion
        self.contact_law = contact_law
        self.tool_radius_m = float(tool_radius_m)
        self.probe_radius_m = float(probe_radius_m)
        self.lo_m = np.asarray(lo_m, dtype=float)
        self.hi_m = np.asarray(hi_m, dtype=float)
        self.origin_m = np.asarray(origin_m, dtype=float)
        self.coarse_m, self.fine_m, self.fine_half_width_m = coarse_m, fine_m, fine_half_width_m
        if not 0.0 <= shade_strength <= 1.0:
            raise ValueError(f"shade_strength={shade_strength!r}: must lie in [0, 1]")
        if not contour_m >= 0:
            raise ValueError(f"contour_m={contour_m!r}: must be >= 0")
        self.shade_z_factor, self.shade_strength = float(shade_z_factor), float(shade_strength)
        self.contour_m = float(contour_m)
        # the stiffness colours and the texture's pixel grid (rows from +y down)
        self._colours = stiffness_image(tissue, self.lo_m, self.hi_m).astype(float) / 255.0
        ny, nx = self._colours.shape[:2]
        self._tex_x = np.linspace(self.lo_m[0], self.hi_m[0], nx)
        self._tex_y = np.linspace(self.hi_m[1], self.lo_m[1], ny)
        self._png = self._write_texture(None)  # the flat one, for the human mode
        self._make_client = make_client or (
            lambda: bullet_client.BulletClient(connection_mode=pybullet.DIRECT)
        )
        self._client: bullet_client.BulletClient | None = None
        self._state = None
        self._body: int | None = None

    # -- geometry ---------------------------------------------------------------------------
    def heights(
        self, time_s: float, tool_xy_m, depth_tool_m: float, depth_probe_m: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Grid ``x`` (nx,), ``y`` (ny,) and surface height ``z`` (ny, nx), scenario frame (m),
        at time ``time_s`` (s) with the tool axis at ``tool_xy_m`` and the tool and probe
        indentations ``depth_tool_m``, ``depth_probe_m`` (m; <= 0: not in contact)."""
        tx, ty = (float(c) for c in tool_xy_m)
        w = self.fine_half_width_m
        xs = grid_axis(self.lo_m[0], self.hi_m[0], self.coarse_m, tx, w, self.fine_m)
        ys = grid_axis(self.lo_m[1], self.hi_m[1], self.coarse_m, ty, w, self.fine_m)
        self._state = (float(time_s), (tx, ty), float(depth_tool_m), float(depth_probe_m))
        return xs, ys, self.height_at(xs, ys, *self._state)

    def height_at(
        self,
        xs: np.ndarray,
        ys: np.ndarray,
        time_s: float,
        tool_xy_m,
        depth_tool_m: float,
        depth_probe_m: float,
    ) -> np.ndarray:
        """Surface height (ny, nx; m) on the grid ``xs`` (nx,) x ``ys`` (ny,) (m): see
        :meth:`heights`."""
        gx, gy = np.meshgrid(xs, ys)
        t = np.full(gx.shape, float(time_s))
        zs, _ = self.motion.evaluate_env(0, t, gx, gy)
        r = np.hypot(gx - tool_xy_m[0], gy - tool_xy_m[1])
        # z = z_s - max(w_tool, w_probe)   (the module docstring)
        dip = np.maximum(
            deflection_profile(r, depth_tool_m, self.tool_radius_m, self.contact_law),
            deflection_profile(r, depth_probe_m, self.probe_radius_m, self.contact_law),
        )
        return zs - dip

    def _write_texture(self, state) -> str:
        """The stiffness colours, relief-shaded for ``state`` (the arguments of
        :meth:`height_at` after the grid; None: flat), written to a new temporary PNG (the
        TinyRenderer keeps a texture per file name, even across ``resetSimulation``); returns
        its path."""
        from PIL import Image

        rgb = self._colours
        if state is not None:
            z = self.height_at(self._tex_x, self._tex_y, *state)
        if state is not None and self.shade_strength > 0:
            spacing = (self._tex_y[1] - self._tex_y[0], self._tex_x[1] - self._tex_x[0])
            # colour * ((1 - s) + s * shade)
            shade = hillshade(z, spacing, self.shade_z_factor)
            rgb = rgb * ((1.0 - self.shade_strength) + self.shade_strength * shade)[..., None]
        if state is not None and self.contour_m > 0:
            rgb = rgb * np.where(contour_lines(z, self.contour_m), 0.35, 1.0)[..., None]
        fd, path = tempfile.mkstemp(prefix="softcontact_surface_", suffix=".png")
        with open(fd, "wb") as out:
            Image.fromarray((rgb * 255.0 + 0.5).astype(np.uint8)).save(
                out, format="PNG", compress_level=1
            )
        return path

    # -- drawing ------------------------------------------------------------------------------
    def _create(self, p, xs: np.ndarray, ys: np.ndarray, z: np.ndarray, png: str) -> int:
        gx, gy = np.meshgrid(xs, ys)
        vertices = np.stack([gx, gy, z], axis=-1).reshape(-1, 3)
        # normals of the height field z(x, y): (-dz/dx, -dz/dy, 1) / norm
        dzdy, dzdx = np.gradient(z, ys, xs)
        n = np.stack([-dzdx, -dzdy, np.ones_like(z)], axis=-1).reshape(-1, 3)
        n /= np.linalg.norm(n, axis=1, keepdims=True)
        # texture coordinates: image row 0 at +y (stiffness_image)
        span = self.hi_m - self.lo_m
        uv = np.stack([(gx - self.lo_m[0]) / span[0], (self.hi_m[1] - gy) / span[1]], axis=-1)
        vis = p.createVisualShape(
            pybullet.GEOM_MESH,
            vertices=vertices.tolist(),
            indices=_triangles(xs.size, ys.size),
            uvs=uv.reshape(-1, 2).tolist(),
            normals=n.tolist(),
        )
        body = p.createMultiBody(
            baseMass=0, baseVisualShapeIndex=vis, basePosition=self.origin_m.tolist()
        )
        p.changeVisualShape(body, -1, textureUniqueId=p.loadTexture(png), rgbaColor=[1, 1, 1, 1])
        return body

    def draw_private(self, xs: np.ndarray, ys: np.ndarray, z: np.ndarray):
        """(Re)build the surface alone in the private ``DIRECT`` client (reset first, so no
        vertex data accumulates); returns that client."""
        if self._client is None:
            self._client = self._make_client()
        p = self._client
        p.resetSimulation()
        png = self._write_texture(self._state) if self._state is not None else self._png
        try:
            self._create(p, xs, ys, z, png)
        finally:
            if png != self._png:  # loaded: the renderer holds its pixels
                os.remove(png)
        return p

    def draw_in(self, p, xs: np.ndarray, ys: np.ndarray, z: np.ndarray) -> None:
        """Replace the surface body in client ``p`` (the ``human`` mode's GUI client)."""
        if self._body is not None:
            p.removeBody(self._body)
        self._body = self._create(p, xs, ys, z, self._png)

    def remove_from(self, p) -> None:
        """Remove the body :meth:`draw_in` made from client ``p``, if any."""
        if self._body is not None:
            p.removeBody(self._body)
            self._body = None

    @property
    def client(self):
        """The private client of :meth:`draw_private` (None before the first frame)."""
        return self._client

    def close(self) -> None:
        with contextlib.suppress(OSError):
            os.remove(self._png)
        if self._client is not None:
            try:
                self._client.disconnect()
            except pybullet.error:  # already gone
                pass
            self._client = None


def composite(
    rgb_a: np.ndarray, depth_a: np.ndarray, rgb_b: np.ndarray, depth_b: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Per pixel, the nearer of two renderings of the same camera (depth buffers in [0, 1],
    smaller is nearer): ``(rgb, depth)``."""
    b_in_front = depth_b < depth_a
    return np.where(b_in_front[..., None], rgb_b, rgb_a), np.where(b_in_front, depth_b, depth_a)
