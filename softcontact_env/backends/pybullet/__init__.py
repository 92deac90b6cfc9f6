"""The KUKA LBR iiwa arm in PyBullet: the only package that imports ``pybullet``.

``arm``: the backend (:class:`PyBulletBackend`: the robot's URDF, its 1 kHz ticks, the
wrist sensor); ``picture``: the frames it renders; ``surface_mesh``: the deforming surface
those frames draw (visual only).
"""

from softcontact_env.backends.pybullet.arm import (
    PyBulletBackend,
    available_render_modes,
    bench_bare_step,
    robot_urdf,
)

__all__ = ["PyBulletBackend", "robot_urdf", "available_render_modes", "bench_bare_step"]
