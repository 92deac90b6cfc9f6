"""The PyBullet arm's kernels: its resolved-rate command and its contact of one tick.

:meth:`softcontact_env.backends.pybullet.PyBulletBackend._inline_ticks` calls them once per
tick from its loop; they do the operations of ``PyBulletBackend._command`` and
``ContactPhysics.contact_at`` in the same order (the product through BLAS as numpy's, checked
by :func:`softcontact_env.kernels.step.blas_agrees`), so the same bits.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from softcontact_env.kernels.law import _law, _modulus_at

__all__ = ["resolved_rate", "resolved_rate_into", "contact_one"]


@njit(cache=True)
def resolved_rate(rr, dx, q_cmd, x, y, z, prev, face, gain):
    """The PyBullet arm's resolved-rate command of one tick (``PyBulletBackend._command``):
    ``dx`` towards the tool-face reference ``(x, y, z)`` (world, m) from the previous
    reference ``prev`` and the measured face ``face`` (3,), ``[dq; dq/dt] = rr [dx; 1]``
    through BLAS as numpy's product, ``q_cmd += dq``; returns ``[dq; dq/dt]`` (14,)."""
    # dx = feed-forward of the reference + a fraction of the measured error
    dx[0] = x - prev[0] + gain * (x - face[0])
    dx[1] = y - prev[1] + gain * (y - face[1])
    dx[2] = z - prev[2] + gain * (z - face[2])
    out = np.dot(rr, dx)
    for j in range(7):
        q_cmd[j] += out[j]
    return out


@njit(cache=True)
def resolved_rate_into(
    rr, dx, q_cmd, x, y, z, px, py, pz, fx, fy, fz, gain, probe, probe_rate, command
):
    """:func:`resolved_rate` with the previous reference ``(px, py, pz)`` and the measured
    face ``(fx, fy, fz)`` as floats (world, m), writing the motor command instead of
    returning ``[dq; dq/dt]`` (no array to box per call): ``command`` (16,) becomes
    ``[q_cmd (7), probe, dq/dt (7), probe_rate]``, the targets and target velocities of
    ``PyBulletBackend``'s joints (arm, then probe slide). The same operations as
    :func:`resolved_rate`, so the same bits."""
    # dx = feed-forward of the reference + a fraction of the measured error
    dx[0] = x - px + gain * (x - fx)
    dx[1] = y - py + gain * (y - fy)
    dx[2] = z - pz + gain * (z - fz)
    # [dq; dq/dt] = rr [dx; 1]  (through BLAS as numpy's product), q_cmd += dq
    out = np.dot(rr, dx)
    for j in range(7):
        q_cmd[j] += out[j]
        command[j] = q_cmd[j]
        command[8 + j] = out[7 + j]
    command[7] = probe
    command[15] = probe_rate


@njit(cache=True)
def contact_one(
    law,
    plane,
    tau,
    alpha,
    tool_radius,
    probe_radius,
    depths,
    scales,
    cuts,
    n_layers,
    c1,
    c2,
    surface,
    surface_rate,
    z,
    v,
    probe,
    probe_rate,
    modulus,
    gains,
):
    """``ContactPhysics.contact_at`` with a measured probe (the PyBullet arm's tick), in the
    same operations: ``(F_tool, F_probe, K_tool, K_probe, d_tool)``; ``gains`` (Q,) Pa, Q = 0
    for a tissue without depth structure."""
    # d_t = z_s - z ;  d_p = d_t + p ;  rates (z_s' - z') and (z_s' - z') + p'
    d_tool = surface - z
    d_probe = d_tool + probe
    r_tool = surface_rate - v
    r_probe = r_tool + probe_rate
    if gains.size > 0:
        sphere = law != 0
        e, de = _modulus_at(
            sphere, modulus, gains, depths, scales, cuts, n_layers, c1, c2, d_tool, tool_radius
        )
        f_t, k_t = _law(law, plane, tau, alpha, d_tool, r_tool, tool_radius, e, de, True)
        e, de = _modulus_at(
            sphere, modulus, gains, depths, scales, cuts, n_layers, c1, c2, d_probe, probe_radius
        )
        f_p, k_p = _law(law, plane, tau, alpha, d_probe, r_probe, probe_radius, e, de, True)
    else:
        f_t, k_t = _law(law, plane, tau, alpha, d_tool, r_tool, tool_radius, modulus, 0.0, False)
        f_p, k_p = _law(law, plane, tau, alpha, d_probe, r_probe, probe_radius, modulus, 0.0, False)
    return f_t, f_p, k_t, k_p, d_tool
