"""Three-dimensional, quasi-static, small-strain flat-punch indentation (the off-axis nodule).

Offline reference for the in-plane footprint of a buried nodule in
:mod:`softcontact_env.physics.tissue` (never imported by the environments). Needs the optional extra
``fem``: scikit-fem (assembly), gmsh (the graded tetrahedral mesh) and pyamg (the algebraic
multigrid preconditioner).

Formulation: the same mixed u-p, Taylor-Hood P2/P1 elements as the axisymmetric
:mod:`softcontact_env.physics.fem.solver` (tetrahedra here), free of volumetric locking at
nu = 0.5: find ``u`` and ``p`` with::

    int 2 mu eps(u):eps(v) - int p div(v) = 0                 for all v
    -int q div(u) - int p q / lambda = 0                      for all q

``mu = E / (2 (1 + nu))``, ``1 / lambda = (1 - 2 nu) / (2 mu nu)`` (0 at nu = 0.5); E is
constant per element (the mesh conforms to the nodule's surface).

Domain: the half block ``-L <= x <= L``, ``0 <= y <= L``, ``-L <= z <= 0`` (surface at
z = 0). The plane ``y = 0`` through the indenter's axis and the nodule's centre is a plane
of symmetry (``u_y = 0`` on it), so only half of the block is meshed and the force is twice
the half's. The bottom is clamped, the sides and the surface outside the contact are
traction-free. The rigid frictionless flat punch of radius ``a`` centred at the origin
prescribes ``u_z = -d`` on the surface nodes at ``x^2 + y^2 <= a^2`` (the mesh has the disc's
rim as an edge) and leaves ``u_x, u_y`` free (Sneddon 1965, Int. J. Eng. Sci. 3:47:
``F = 2 a E d / (1 - nu^2)`` on a half-space).

The nodule is a sphere of radius ``rho``, its top at depth ``t``, its centre displaced by
``offset`` along +x from the punch's axis. The mesh size grows linearly with the distance from
the punch's rim, the contact disc and the nodule's surface (gmsh's ``MathEval`` and ``Min``
fields), so a block 100 contact radii wide costs little more than one 20 wide.

Linear solver: MINRES on the symmetric saddle-point system with the block-diagonal
preconditioner ``diag(A_amg^-1, M_p,mu^-1)`` (Silvester & Wathen, SIAM J. Numer. Anal.
31:1352, 1994): one smoothed-aggregation V-cycle (pyamg, rigid-body modes as near-null space)
for the elastic block and the inverse diagonal of the pressure mass matrix weighted by
``1 / (2 mu)`` for the Schur complement.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import LinearOperator, minres
from skfem import (
    Basis,
    BilinearForm,
    ElementTetP1,
    ElementTetP2,
    ElementVector,
    MeshTet,
    asm,
)

__all__ = ["Nodule3D", "Mesh3DSpec", "build_mesh3d", "solve_punch3d"]


@dataclass(frozen=True)
class Nodule3D:
    """A stiff sphere of radius ``radius`` whose top is at depth ``depth``, its centre at
    ``x = offset`` (lengths in units of the punch radius), ``ratio = E_inc / E``."""

    radius: float
    depth: float
    ratio: float
    offset: float = 0.0

    @property
    def center(self) -> tuple[float, float, float]:
        return (self.offset, 0.0, -(self.depth + self.radius))


@dataclass(frozen=True)
class Mesh3DSpec:
    """Element sizes (in punch radii ``a``): ``rim`` at the punch's rim, ``contact`` under the
    punch, ``nodule`` on the nodule's surface; ``slope``: growth of the size per unit distance
    from them; ``coarse``: the largest size; ``extent``: half-width and depth ``L`` of the
    block."""

    rim: float = 0.05
    contact: float = 0.1
    nodule: float = 0.25
    slope: float = 0.3
    coarse: float = 50.0
    extent: float = 200.0


def build_mesh3d(spec: Mesh3DSpec, nodule: Nodule3D | None = None, a: float = 1.0) -> MeshTet:
    """The graded half-block tetrahedral mesh (gmsh, OpenCASCADE kernel), conforming to the
    punch's rim and to the nodule's surface."""
    import gmsh

    L = spec.extent
    gmsh.initialize(["-noenv"])
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.option.setNumber("General.NumThreads", 1)
        gmsh.model.add("half_block")
        occ = gmsh.model.occ
        box = occ.addBox(-L, 0.0, -L, 2 * L, L, L)
        disc = occ.addDisk(0.0, 0.0, 0.0, a, a)
        half = occ.addRectangle(-2 * a, 0.0, 0.0, 4 * a, 2 * a)
        cut, _ = occ.intersect([(2, disc)], [(2, half)])
        tools = list(cut)
        if nodule is not None:
            cx, cy, cz = nodule.center
            ball = occ.addSphere(cx, cy, cz, nodule.radius)
            big = occ.addBox(
                cx - 2 * nodule.radius,
                0.0,
                cz - 2 * nodule.radius,
                4 * nodule.radius,
                2 * nodule.radius,
                4 * nodule.radius,
            )
            hb, _ = occ.intersect([(3, ball)], [(3, big)])
            tools += list(hb)
        occ.fragment([(3, box)], tools)
        occ.synchronize()

        fields = []

        def size_field(expr: str) -> None:
            f = gmsh.model.mesh.field.add("MathEval")
            gmsh.model.mesh.field.setString(f, "F", expr)
            fields.append(f)

        s = spec.slope
        # distance to the rim circle: sqrt((sqrt(x^2 + y^2) - a)^2 + z^2)
        size_field(f"{spec.rim} + {s} * Sqrt((Sqrt(x*x + y*y) - {a})^2 + z*z)")
        # distance to the contact disc (0 on it)
        size_field(f"{spec.contact} + {s} * Sqrt((Max(Sqrt(x*x + y*y) - {a}, 0))^2 + z*z)")
        if nodule is not None:
            cx, _, cz = nodule.center
            # distance to the sphere's surface: |dist(centre) - rho|
            size_field(
                f"{spec.nodule} + {s} * Sqrt((Sqrt((x - ({cx}))^2 + y*y + (z - ({cz}))^2)"
                f" - {nodule.radius})^2)"
            )
        size_field(f"{spec.coarse}")
        fmin = gmsh.model.mesh.field.add("Min")
        gmsh.model.mesh.field.setNumbers(fmin, "FieldsList", fields)
        gmsh.model.mesh.field.setAsBackgroundMesh(fmin)
        gmsh.option.setNumber("Mesh.MeshSizeExtendFromBoundary", 0)
        gmsh.option.setNumber("Mesh.MeshSizeFromPoints", 0)
        gmsh.option.setNumber("Mesh.MeshSizeFromCurvature", 0)
        gmsh.option.setNumber("Mesh.Algorithm3D", 10)  # HXT
        gmsh.model.mesh.generate(3)
        tags, coords, _ = gmsh.model.mesh.getNodes()
        p = coords.reshape(-1, 3)
        index = np.zeros(int(tags.max()) + 1, dtype=np.int64)
        index[tags.astype(np.int64)] = np.arange(tags.size)
        conn = []
        for dim, tag in gmsh.model.getEntities(3):
            etypes, _, enodes = gmsh.model.mesh.getElements(dim, tag)
            for et, en in zip(etypes, enodes, strict=True):
                if et == 4:  # 4-node tetrahedron
                    conn.append(index[en.astype(np.int64)].reshape(-1, 4))
        t = np.concatenate(conn)
    finally:
        gmsh.finalize()
    used = np.unique(t)
    remap = np.full(p.shape[0], -1)
    remap[used] = np.arange(used.size)
    return MeshTet(p[used].T.copy(), remap[t].T.copy())


def _element_modulus(mesh: MeshTet, nodule: Nodule3D | None, e: float = 1.0) -> np.ndarray:
    """E per element (the mesh conforms to the sphere: inside when the centroid is)."""
    out = np.full(mesh.t.shape[1], e)
    if nodule is not None:
        c = mesh.p[:, mesh.t].mean(axis=1)
        inside = np.sum((c - np.array(nodule.center)[:, None]) ** 2, axis=0) < nodule.radius**2
        out[inside] = e * nodule.ratio
    return out


def solve_punch3d(
    mesh: MeshTet,
    nodule: Nodule3D | None = None,
    a: float = 1.0,
    d: float = 1.0,
    nu: float = 0.5,
    sphere_radius: float | None = None,
    tol: float = 1e-8,
    maxiter: int = 2000,
) -> dict:
    """Force (N, both halves) of the rigid frictionless flat punch of radius ``a`` pushed ``d``
    deep into the half block of unit surface modulus; with the MINRES iterations, the
    unknowns and the elements.

    ``sphere_radius = R``: a paraboloid ``z = r^2 / (2 R) - d`` instead, in contact over the
    imposed disc ``r <= a``. Its force ``F(a) = 2 E (a d - a^3 / (3 R)) / (1 - nu^2)``
    (Sneddon 1965) is largest at Hertz's ``a = sqrt(R d)``, where it is Hertz's force, so the
    largest ``F`` over a few ``a`` checks Hertz without a contact iteration."""
    import pyamg

    ub = Basis(mesh, ElementVector(ElementTetP2()), intorder=4)
    pb = Basis(mesh, ElementTetP1(), intorder=4)
    e_el = _element_modulus(mesh, nodule)
    nq = ub.X.shape[1]
    mu_q = np.repeat((e_el / (2.0 * (1.0 + nu)))[:, None], nq, axis=1)

    @BilinearForm
    def elastic(u, v, w):
        # 2 mu eps(u):eps(v)
        eu = 0.5 * (u.grad + np.swapaxes(u.grad, 0, 1))
        ev = 0.5 * (v.grad + np.swapaxes(v.grad, 0, 1))
        return 2.0 * w.mu * np.einsum("ij...,ij...->...", eu, ev)

    @BilinearForm
    def coupling(u, q, w):
        # -q div u
        return -q * (u.grad[0][0] + u.grad[1][1] + u.grad[2][2])

    @BilinearForm
    def compliance(p, q, w):
        # -p q / lambda,  1 / lambda = (1 - 2 nu) / (2 mu nu)
        return -p * q * (1.0 - 2.0 * nu) / (2.0 * w.mu * nu)

    @BilinearForm
    def weighted_mass(p, q, w):
        # the Schur complement's spectral equivalent: M_p / (2 mu)
        return p * q / (2.0 * w.mu)

    A = asm(elastic, ub, mu=mu_q)
    B = asm(coupling, ub, pb)
    C = asm(compliance, pb, mu=mu_q) if nu < 0.5 else sp.csr_matrix((pb.N, pb.N))
    Mp = asm(weighted_mass, pb, mu=mu_q)
    n_u = ub.N
    K = sp.bmat([[A, B.T], [B, C]], format="csr")

    dofs = ub.get_dofs(lambda x: np.isclose(x[2], 0.0))
    top_z = dofs.all("u^3")
    xy = ub.doflocs[:2, top_z]
    contact = top_z[np.hypot(*xy) <= a * (1.0 + 1e-6)]
    sym = ub.get_dofs(lambda x: np.isclose(x[1], 0.0))
    sym_y = sym.all("u^2")
    zmin = mesh.p[2].min()
    bottom = ub.get_dofs(lambda x: np.isclose(x[2], zmin)).all()
    fixed = np.unique(np.concatenate([contact, sym_y, bottom]))
    x = np.zeros(K.shape[0])
    if sphere_radius is None:
        x[contact] = -d
    else:
        # the indenter's surface: u_z = r^2 / (2 R) - d
        r2 = np.sum(ub.doflocs[:2, contact] ** 2, axis=0)
        x[contact] = r2 / (2.0 * sphere_radius) - d
    free = np.setdiff1d(np.arange(K.shape[0]), fixed)
    rhs = -(K @ x)[free]
    Kff = K[free][:, free]
    free_u = free[free < n_u]
    Aff = A[free_u][:, free_u].tocsr()
    # near-null space of the elastic block: 6 rigid-body modes at the free dofs
    locs = ub.doflocs
    comp = np.zeros(n_u, dtype=int)
    for i, idx in enumerate(ub.split_indices()):
        comp[idx] = i
    rbm = np.zeros((n_u, 6))
    for i in range(3):
        rbm[comp == i, i] = 1.0
    X, Y, Z = locs
    # rotations: (-y, x, 0), (0, -z, y), (z, 0, -x)
    for k, (c0, c1, f0, f1) in enumerate(((0, 1, -Y, X), (1, 2, -Z, Y), (2, 0, -X, Z))):
        rbm[comp == c0, 3 + k] = f0[comp == c0]
        rbm[comp == c1, 3 + k] = f1[comp == c1]
    ml = pyamg.smoothed_aggregation_solver(Aff, B=rbm[free_u], max_coarse=500)
    amg = ml.aspreconditioner(cycle="V")
    mp_inv = 1.0 / Mp.diagonal()[free[free >= n_u] - n_u]
    nuf = free_u.size

    def precond(r):
        out = np.empty_like(r)
        out[:nuf] = amg @ r[:nuf]
        out[nuf:] = mp_inv * r[nuf:]
        return out

    count = [0]

    def callback(_):
        count[0] += 1

    M = LinearOperator(Kff.shape, matvec=precond, dtype=float)
    sol, info = minres(Kff, rhs, M=M, rtol=tol, maxiter=maxiter, callback=callback)
    if info != 0:
        raise RuntimeError(f"MINRES did not converge (info={info}, {count[0]} iterations)")
    x[free] = sol
    # reaction at the punch: (K x) at the prescribed u_z dofs; the tissue pushes up (> 0)
    reaction = (K @ x)[contact]
    return dict(
        force=float(-2.0 * reaction.sum()),
        iterations=count[0],
        unknowns=int(K.shape[0]),
        elements=int(mesh.t.shape[1]),
    )
