"""Axisymmetric, quasi-static, small-strain indentation of a nearly incompressible solid.

Offline reference for the depth laws of :mod:`softcontact_env.tissue` (never imported by the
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

from collections.abc import Callable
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

__all__ = ["Material", "graded_nodes", "solve_punch", "solve_sphere", "build_mesh"]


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


def graded_nodes(spacing: float, fine_to: float, extent: float, growth: float = 1.2,
                 keep: tuple[float, ...] = ()) -> np.ndarray:
    """Nodes from 0 to ``extent``: uniform ``spacing`` up to ``fine_to``, then growing by
    ``growth`` per element; the values in ``keep`` are inserted (interfaces)."""
    n_fine = max(1, int(np.ceil(fine_to / spacing)))
    x = list(np.linspace(0.0, n_fine * spacing, n_fine + 1))
    s = spacing
    while x[-1] < extent:
        s *= growth
        x.append(min(x[-1] + s, extent) if extent - x[-1] > 0.5 * s else extent)
    x = np.asarray(x)
    x[-1] = extent
    for k in keep:
        if 0.0 < k < extent:
            i = np.argmin(np.abs(x - k))
            # move the nearest node onto the interface unless it is an end point
            if 0 < i < x.size - 1:
                x[i] = k
    return np.unique(x)


def build_mesh(a: float, spacing: float, fine_r: float, fine_z: float, extent: float,
               interfaces: tuple[float, ...] = ()) -> MeshTri:
    """A graded (r, z) mesh: fine near the contact, ``extent`` (m) wide and deep."""
    r = graded_nodes(spacing, fine_r, extent, keep=(a,))
    z = graded_nodes(spacing, fine_z, extent, keep=interfaces)
    return MeshTri.init_tensor(r, -z[::-1])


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
            dot = (gu[0][0] * gv[0][0] + gu[1][1] * gv[1][1] + 2.0 * erz_u * erz_v
                   + u.value[0] * v.value[0] / (r * r))
            return 2.0 * mu * dot * r

        @BilinearForm
        def coupling(u, q, w):
            r = w.x[0]
            # -q div u,  div u = du_r/dr + u_r / r + du_z/dz
            return -q * (u.grad[0][0] + u.grad[1][1] + u.value[0] / r) * r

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
        self.bottom = bottom.all()
        # the pressure has no boundary condition
        self.n = self.matrix.shape[0]

    def solve(self, punch_dofs: np.ndarray, punch_uz: np.ndarray) -> tuple[np.ndarray, float]:
        """Displacements for ``u_z`` prescribed at ``punch_dofs``; returns (x, force in N)."""
        fixed = np.unique(np.concatenate([self.axis_r, self.bottom, punch_dofs]))
        x = np.zeros(self.n)
        x[punch_dofs] = punch_uz
        free = np.setdiff1d(np.arange(self.n), fixed)
        a = self.matrix
        rhs = -(a[free][:, fixed] @ x[fixed])
        x[free] = splu(a[free][:, free].tocsc()).solve(rhs)
        self._last_reaction = (a[punch_dofs] @ x)
        # the tissue's reaction on the indenter, 2 pi for the full circle (r weights inside)
        force = -2.0 * np.pi * self._last_reaction.sum()
        return x, float(force)


def solve_punch(mesh: MeshTri, material: Material, a: float, d: float) -> float:
    """Force (N) of a flat frictionless punch of radius ``a`` (m) pushed ``d`` (m) deep."""
    sys_ = _System(mesh, material)
    under = sys_.top_r <= a * (1 + 1e-9)
    _, f = sys_.solve(sys_.top_z[under], np.full(under.sum(), -d))
    return f


def solve_sphere(mesh: MeshTri, material: Material, radius: float, d: float,
                 max_iter: int = 60, log: Callable[[str], None] | None = None,
                 guess: float = 1.0) -> tuple[float, float]:
    """Force (N) and contact radius (m) of a rigid frictionless paraboloid of radius
    ``radius`` (m) pushed ``d`` (m) deep: active-set iteration on the surface nodes, from a
    contact radius of ``guess`` times Hertz's ``sqrt(R d)``."""
    sys_ = _System(mesh, material)
    r = sys_.top_r
    # the indenter's surface: z = r^2 / (2 R) - d
    target = r * r / (2.0 * radius) - d
    active = r <= guess * np.sqrt(radius * d)
    for _ in range(max_iter):
        x, f = sys_.solve(sys_.top_z[active], target[active])
        reaction = np.zeros(r.size)
        reaction[active] = sys_._last_reaction
        uz = x[sys_.top_z]
        # tensile: the tissue pulls the indenter (reaction > 0); penetrating: surface above it
        pulls = active & (reaction > 0.0)
        enters = ~active & (uz > target + 1e-12 * d)
        if not pulls.any() and not enters.any():
            break
        new = (active | enters) & ~pulls
        # keep the set a disc: contact up to the first free node
        first_free = np.argmin(new) if not new.all() else new.size
        new[:] = False
        new[:first_free] = True
        if np.array_equal(new, active):
            break
        active = new
        if log is not None:
            log(f"  contact set -> r <= {r[active].max():.4g}")
    return f, float(r[active].max())
