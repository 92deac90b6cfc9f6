"""Axisymmetric, quasi-static, small-strain indentation of a nearly incompressible solid.

Offline reference for the depth laws of :mod:`softcontact_env.physics.tissue` (never imported by the
environments). Assembly with scikit-fem (the optional extra ``fem``).

Formulation (mixed u-p, Taylor-Hood P2/P1 on triangles in the (r, z) half-plane, free of
volumetric locking up to nu = 0.5): find the displacement ``u = (u_r, u_z)`` and the pressure
``p`` with::

    int 2 mu eps(u):eps(v) r - int p div(v) r = 0          for all v
    -int q div(u) r - int p q / lambda r = 0               for all q

where ``eps`` holds the axisymmetric strains ``(du_r/dr, du_z/dz, (du_r/dz + du_z/dr)/2,
u_r/r)``, ``div u = du_r/dr + u_r/r + du_z/dz``, ``mu = E / (2 (1 + nu))`` and
``lambda = 2 mu nu / (1 - 2 nu)`` (``1 / lambda = 0`` at nu = 0.5). E may vary in space
(layers, inclusions), evaluated at the quadrature points.

Domain ``0 <= r <= L``, ``-H <= z <= 0`` (surface at z = 0, depth below it), with ``u_r = 0``
on the axis, the bottom clamped, the outer rim traction-free and the surface traction-free
outside the contact. ``L = H`` is hundreds of contact radii, with a geometrically graded mesh,
so the block stands for a half-space.

Indenters (rigid, frictionless: only ``u_z`` is prescribed under them, ``u_r`` is free):

* flat punch of radius ``a``: ``u_z = -d`` for ``r <= a`` (Sneddon 1965, Int. J. Eng. Sci.
  3:47: ``F = 2 a E d / (1 - nu^2)`` on a half-space);
* paraboloid ``z = r^2 / (2 R) - d`` (Hertz 1882; ``F = 4 sqrt(R) E d^1.5 / (3 (1 - nu^2))``):
  the contact set is found by an active-set iteration over the surface nodes until no node
  in contact pulls (tensile reaction) and no free node penetrates.

The force is the sum of the reactions at the prescribed ``u_z`` degrees of freedom, times 2 pi.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import splu
from skfem import (
    Basis,
    BilinearForm,
    ElementTriP1,
    ElementTriP2,
    ElementVector,
    MeshTri,
    asm,
)

__all__ = [
    "Material",
    "graded_nodes",
    "build_mesh",
    "surface_system",
    "solve_punch",
    "solve_sphere",
    "punch_force",
    "sphere_force",
]


@dataclass(frozen=True)
class Material:
    """A Young's-modulus field ``E(r, z)`` (Pa; z < 0 below the surface) and Poisson's ratio.

    ``layer``: ``(h, E_sub)``, the substrate below depth ``h`` (m). ``inclusion``:
    ``(rho, t, E_inc)``, a sphere of radius ``rho`` whose top is at depth ``t``, centred on the
    axis. ``E`` is the modulus elsewhere.
    """

    youngs_modulus_pa: float = 1.0
    poisson_ratio: float = 0.5
    layer: tuple[float, float] | None = None
    inclusion: tuple[float, float, float] | None = None

    def modulus(self, r: np.ndarray, z: np.ndarray) -> np.ndarray:
        e = np.full(np.shape(r), self.youngs_modulus_pa, dtype=float)
        if self.layer is not None:
            h, e_sub = self.layer
            e = np.where(z < -h, e_sub, e)
        if self.inclusion is not None:
            rho, t, e_inc = self.inclusion
            zc = -(t + rho)
            e = np.where(r * r + (z - zc) ** 2 < rho * rho, e_inc, e)
        return e


def graded_nodes(
    spacing: float,
    fine_to: float,
    extent: float,
    growth: float = 1.2,
    keep: tuple[float, ...] = (),
    cap: tuple[float, float] | None = None,
) -> np.ndarray:
    """Nodes from 0 to ``extent``: uniform ``spacing`` up to ``fine_to``, then growing by
    ``growth`` per element, but (``cap = (size, until)``) at most ``size`` up to ``until``;
    the values in ``keep`` are moved onto the nearest node (interfaces)."""
    n_fine = max(1, int(np.ceil(fine_to / spacing)))
    x = list(np.linspace(0.0, n_fine * spacing, n_fine + 1))
    s = spacing
    while x[-1] < extent:
        s *= growth
        step = min(s, cap[0]) if cap is not None and x[-1] < cap[1] else s
        x.append(min(x[-1] + step, extent) if extent - x[-1] > 0.5 * step else extent)
    x = np.asarray(x)
    x[-1] = extent
    for k in keep:
        if 0.0 < k < extent:
            i = np.argmin(np.abs(x - k))
            # move the nearest node onto the interface unless it is an end point
            if 0 < i < x.size - 1:
                x[i] = k
    return np.unique(x)


def build_mesh(
    a: float,
    spacing: float,
    fine_r: float,
    fine_z: float,
    extent: float,
    interfaces: tuple[float, ...] = (),
    cap: tuple[float, float, float] | None = None,
) -> MeshTri:
    """A graded (r, z) mesh: fine near the contact, ``extent`` (m) wide and deep; ``cap =
    (size, r_until, z_until)`` keeps elements at most ``size`` over an inclusion."""
    r = graded_nodes(
        spacing, fine_r, extent, keep=(a,), cap=None if cap is None else (cap[0], cap[1])
    )
    z = graded_nodes(
        spacing, fine_z, extent, keep=interfaces, cap=None if cap is None else (cap[0], cap[2])
    )
    return MeshTri.init_tensor(r, -z[::-1])


def surface_system(mesh: MeshTri, material: Material, window: float):
    """The surface Green's matrix and radii of the top dofs at ``r <= window`` (m)."""
    return _System(mesh, material).surface_compliance(window)


class _System:
    """The assembled saddle-point matrix and the surface degrees of freedom of one mesh."""

    def __init__(self, mesh: MeshTri, material: Material):
        nu = material.poisson_ratio
        self.ub = Basis(mesh, ElementVector(ElementTriP2()), intorder=4)
        self.pb = Basis(mesh, ElementTriP1(), intorder=4)

        @BilinearForm
        def elastic(u, v, w):
            r, z = w.x
            mu = material.modulus(r, z) / (2.0 * (1.0 + nu))
            gu, gv = u.grad, v.grad
            # eps:eps' = e_rr e_rr' + e_zz e_zz' + 2 e_rz e_rz' + e_tt e_tt'
            erz_u = 0.5 * (gu[0][1] + gu[1][0])
            erz_v = 0.5 * (gv[0][1] + gv[1][0])
            dot = (
                gu[0][0] * gv[0][0]
                + gu[1][1] * gv[1][1]
                + 2.0 * erz_u * erz_v
                + u[0] * v[0] / (r * r)
            )
            return 2.0 * mu * dot * r

        @BilinearForm
        def coupling(u, q, w):
            r = w.x[0]
            # -q div u,  div u = du_r/dr + u_r / r + du_z/dz
            return -q * (u.grad[0][0] + u.grad[1][1] + u[0] / r) * r

        @BilinearForm
        def compliance(p, q, w):
            r, z = w.x
            e = material.modulus(r, z)
            mu = e / (2.0 * (1.0 + nu))
            # 1 / lambda = (1 - 2 nu) / (2 mu nu)
            inv_lam = (1.0 - 2.0 * nu) / (2.0 * mu * nu)
            return -p * q * inv_lam * r

        a = asm(elastic, self.ub)
        b = asm(coupling, self.ub, self.pb)
        c = asm(compliance, self.pb)
        self.n_u = self.ub.N
        self.matrix = sp.bmat([[a, b.T], [b, c]], format="csc")
        top = self.ub.get_dofs(lambda x: np.isclose(x[1], 0.0))
        self.top_z = np.concatenate([top.nodal["u^2"], top.facet["u^2"]])
        self.top_r = self.ub.doflocs[0, self.top_z]
        order = np.argsort(self.top_r)
        self.top_z, self.top_r = self.top_z[order], self.top_r[order]
        axis = self.ub.get_dofs(lambda x: np.isclose(x[0], 0.0))
        self.axis_r = np.concatenate([axis.nodal["u^1"], axis.facet["u^1"]])
        zmin = mesh.p[1].min()
        bottom = self.ub.get_dofs(lambda x: np.isclose(x[1], zmin))
        fixed = np.unique(np.concatenate([self.axis_r, bottom.all()]))
        free = np.setdiff1d(np.arange(self.matrix.shape[0]), fixed)
        self._lu = splu(self.matrix.tocsr()[free][:, free].tocsc())
        pos = np.full(self.matrix.shape[0], -1)
        pos[free] = np.arange(free.size)
        self._free_pos = pos

    def surface_compliance(self, window: float) -> tuple[np.ndarray, np.ndarray]:
        """The surface Green's matrix ``C`` (m/N) of the top ``u_z`` dofs at ``r <= window``:
        ``u_z = C f`` for nodal forces ``f`` (N per radian, the forms carry the r weight)
        applied at those dofs, everything else traction-free; and their radii (m)."""
        sel = self.top_r <= window
        cols = self._free_pos[self.top_z[sel]]
        rhs = np.zeros((self._lu.shape[0], cols.size))
        rhs[cols, np.arange(cols.size)] = 1.0
        green = self._lu.solve(rhs)
        return green[cols], self.top_r[sel]


def _contact(
    compliance: np.ndarray, target: np.ndarray, active: np.ndarray, max_iter: int = 200
) -> tuple[np.ndarray, np.ndarray]:
    """Active-set solution of the frictionless contact with the surface Green's matrix:
    ``u = C f``, ``f <= 0`` (the indenter pushes), ``u <= target`` (no penetration),
    ``f (u - target) = 0``. Returns the nodal forces and the final active set."""
    active = active.copy()
    for _ in range(max_iter):
        f = np.zeros(target.size)
        idx = np.flatnonzero(active)
        f[idx] = np.linalg.solve(compliance[np.ix_(idx, idx)], target[idx])
        u = compliance @ f
        # tensile: the tissue pulls the indenter; penetrating: surface above the indenter
        pulls = active & (f > 0.0)
        enters = ~active & (u > target + 1e-9 * np.abs(target).max())
        if not pulls.any() and not enters.any():
            return f, active
        new = (active | enters) & ~pulls
        # the contact set of an axisymmetric indenter is a disc: up to the first free node
        first_free = int(np.argmin(new)) if not new.all() else new.size
        new[:] = False
        new[:first_free] = True
        if np.array_equal(new, active):
            return f, active
        active = new
    raise RuntimeError("contact active set did not converge")


def solve_punch(mesh: MeshTri, material: Material, a: float, d: float) -> float:
    """Force (N) of a flat frictionless punch of radius ``a`` (m) pushed ``d`` (m) deep."""
    return punch_force(*_System(mesh, material).surface_compliance(a * (1 + 1e-9)), a, d)


def punch_force(compliance: np.ndarray, r: np.ndarray, a: float, d: float) -> float:
    """:func:`solve_punch` from a surface Green's matrix (:meth:`_System.surface_compliance`)."""
    under = r <= a * (1 + 1e-9)
    # u_z = -d under the punch: C f = -d;  F = -2 pi sum f
    f = np.linalg.solve(compliance[np.ix_(under, under)], np.full(under.sum(), -d))
    return float(-2.0 * np.pi * f.sum())


def solve_sphere(
    mesh: MeshTri, material: Material, radius: float, d: float, guess: float = 1.0
) -> tuple[float, float]:
    """Force (N) and contact radius (m) of a rigid frictionless paraboloid of radius
    ``radius`` (m) pushed ``d`` (m) deep: active-set iteration on the surface nodes within
    1.6 Hertz radii, from a contact radius of ``guess`` times Hertz's ``sqrt(R d)``."""
    window = 1.6 * np.sqrt(radius * d)
    return sphere_force(*_System(mesh, material).surface_compliance(window), radius, d, guess)


def sphere_force(
    compliance: np.ndarray, r: np.ndarray, radius: float, d: float, guess: float = 1.0
) -> tuple[float, float]:
    """:func:`solve_sphere` from a surface Green's matrix (:meth:`_System.surface_compliance`)."""
    # the indenter's surface: z = r^2 / (2 R) - d
    target = r * r / (2.0 * radius) - d
    f, active = _contact(compliance, target, r <= guess * np.sqrt(radius * d))
    if active[-1]:
        raise RuntimeError("contact reached the edge of the surface window")
    return float(-2.0 * np.pi * f.sum()), float(r[active].max())
