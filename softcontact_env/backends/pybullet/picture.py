"""The PyBullet arm's pictures: the deforming surface over the path, the cameras, and the
frame :meth:`~softcontact_env.backends.pybullet.PyBulletBackend.render` returns (visual
only: the contact forces never use the drawn surface)."""

from __future__ import annotations

from typing import Any

import numpy as np
import pybullet

from softcontact_env.backends.pybullet.client import quiet_direct_client

__all__ = ["PictureMixin"]


class PictureMixin:
    """The picture methods of :class:`~softcontact_env.backends.pybullet.PyBulletBackend`
    (they read its client ``_p``, ``physics``, ``scenario``, ``origin``, the path, the tool
    face and the probe travel)."""

    # what the pictures read of the backend (set by its __init__ and its ticks)
    _p: Any  # the arm's bullet client
    _surface: Any
    _face: Any  # the tool face's position (world frame, m, 3,)
    _q7: float  # the probe slide's travel (m)
    _path_start: Any
    _path_dir: Any
    path_length_m: float
    origin: Any  # the scenario frame's origin in the world (m, 3,)
    physics: Any
    scenario: Any
    time_s: Any
    render_mode: str | None

    def _ensure_surface(self):
        """The :class:`~softcontact_env.backends.pybullet.surface_mesh.SurfaceMesh` over the path (+- 1 cm along,
        +- 3 cm across) and, for ``motion.mode_shape = membrane``, the membrane's extent."""
        if self._surface is not None:
            return self._surface
        from softcontact_env.backends.pybullet.surface_mesh import SurfaceMesh

        start, end = self._path_start, self._path_start + self._path_dir * self.path_length_m
        lo = np.minimum(start, end) - np.array([0.01, 0.03])
        hi = np.maximum(start, end) + np.array([0.01, 0.03])
        m = self.scenario.motion
        if m.mode_shape == "membrane":
            c, size = np.asarray(m.membrane_center_m), np.asarray(m.membrane_size_m, dtype=float)
            half = size / 2 if m.membrane_shape == "rectangle" else np.full(2, size[0] / 2)
            lo, hi = np.minimum(lo, c - half), np.maximum(hi, c + half)
        self._surface = SurfaceMesh(
            self.physics.tissue,
            self.physics.motion,
            self.physics.tissue.contact_law,
            self.physics.tool_radius_m,
            self.physics.probe_radius_m,
            lo,
            hi,
            self.origin,
            make_client=quiet_direct_client,
        )
        return self._surface

    def surface_heights(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The drawn surface now: grid ``x``, ``y`` and height ``z`` (scenario frame, m) of
        :meth:`SurfaceMesh.heights` at the measured tool face and probe travel (visual only:
        the contact forces do not use it)."""
        surface = self._ensure_surface()
        o, face, t = self.origin, self._face, float(self.time_s[0])
        tx, ty = face[0] - o[0], face[1] - o[1]
        zs, _ = self.physics.motion.evaluate_env(0, np.array(t), np.array(tx), np.array(ty))
        # d_t = z_s - z ;  d_p = d_t + p   (physics.contact_at)
        d_tool = float(zs) - (face[2] - o[2])
        return surface.heights(t, (tx, ty), d_tool, d_tool + self._q7)

    def camera(self, width: int = 480, height: int = 360, close_up: bool = False):
        """View and projection matrices of :meth:`render`'s overview camera or, with
        ``close_up``, of its inset (5 cm from the tool axis at the surface's rest height)."""
        p, surface = self._p, self._ensure_surface()
        if close_up:
            target = [self._face[0], self._face[1], float(self.origin[2])]
            view = p.computeViewMatrixFromYawPitchRoll(target, 0.05, 35.0, -20.0, 0.0, 2)
            return view, p.computeProjectionMatrixFOV(45.0, width / height, 0.005, 5.0)
        center = (surface.lo_m + surface.hi_m) / 2
        target = (self.origin + np.array([center[0], center[1], 0.03])).tolist()
        view = p.computeViewMatrixFromYawPitchRoll(target, 0.42, 35.0, -30.0, 0.0, 2)
        return view, p.computeProjectionMatrixFOV(45.0, width / height, 0.01, 5.0)

    def _picture(self, mesh_client, width: int, height: int, close_up: bool) -> np.ndarray:
        """One camera's RGB image (H, W, 3): the arm's client and the surface's private
        client rendered alike (TinyRenderer) and composited by depth."""
        from softcontact_env.backends.pybullet.surface_mesh import composite

        view, proj = self.camera(width, height, close_up)
        images = []
        for client in (self._p, mesh_client):
            img = client.getCameraImage(
                width,
                height,
                view,
                proj,
                renderer=pybullet.ER_TINY_RENDERER,
                flags=pybullet.ER_NO_SEGMENTATION_MASK,
            )
            rgba = np.reshape(np.asarray(img[2], dtype=np.uint8), (height, width, 4))
            depth = np.reshape(np.asarray(img[3], dtype=np.float32), (height, width))
            images += [rgba[:, :, :3], depth]
        return composite(*images)[0]

    def render(self, width: int = 480, height: int = 360) -> np.ndarray | None:
        """An RGB frame (H, W, 3) of arm, probe and surface, with a close-up of the contact
        in its lower right corner. The surface is a mesh rebuilt for this frame (the motion
        with its spatial shape, the dip under tool and probe at true scale, coloured by
        stiffness, relief-shaded, with iso-height lines every 0.25 mm:
        :mod:`softcontact_env.backends.pybullet.surface_mesh`)."""
        xs, ys, z = self.surface_heights()
        surface = self._surface
        if self.render_mode == "human":
            surface.draw_in(self._p, xs, ys, z)
            return None
        mesh_client = surface.draw_private(xs, ys, z)
        frame = self._picture(mesh_client, width, height, close_up=False)
        # the inset: 45 % of the width, 40 % of the height, in a 2-pixel grey frame
        w, h = int(0.45 * width), int(0.4 * height)
        if w > 8 and h > 8:
            inset = self._picture(mesh_client, w, h, close_up=True)
            frame[height - h - 4 : height, width - w - 4 : width] = 128
            frame[height - h - 2 : height - 2, width - w - 2 : width - 2] = inset
        return np.ascontiguousarray(frame)
