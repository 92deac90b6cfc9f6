"""The soft tissue: a Young's-modulus field ``E(x, y)``, its depth structure, and contact laws.

Batched: every array has a leading axis of N environments. Each environment may have its own
tissue (the procedural scenario draws one per reset); patches are stored in *slots* (one
shape per slot, shared by all environments) with a per-environment ``active`` flag, so the
field is evaluated with one numpy expression per slot and no loop over environments.

Two stages, because the lateral position of the tool changes slowly and is known a step
ahead, while the indentation changes every tick:

1. :meth:`Tissue.field` evaluates the surface modulus and the depth terms at lateral positions
   (any trailing shape, e.g. ``(N, T)`` for the ``T`` ticks of a step).
2. :meth:`Tissue.force` evaluates a contact law at the current indentation and rate, given one
   tick's column of that field, returning the force and the exact local stiffness ``dF/dd``.

Contact laws: Sneddon's flat punch (Sneddon 1965, Int. J. Eng. Sci. 3:47), Hertz's sphere
(Hertz 1882) and Hunt-Crossley damping on top of Hertz (Hunt & Crossley 1975).

Depth structure (calibrated on the finite-element tables of :mod:`softcontact_env.physics.fem`,
shipped as ``softcontact_env/assets/fem_*.csv``; see ``docs/tissue.md``): an indentor of
contact radius ``a`` -- ``a = R`` for the flat punch (linear law), ``a = sqrt(R d)`` for the
sphere (Hertz, Hunt-Crossley) -- feels an interface at depth ``h`` through ``chi = a / h``,
not through the indentation alone (Hayes et al., J. Biomech. 5:541, 1972, for punches;
Dimitriadis et al., Biophys. J. 82:2798, 2002, for spheres). The compliances add::

    1 / E_eff = 1 / E_s + sum_q (1 / E_q - 1 / E_q-1) V_q(chi_q)

with ``E_s`` the surface modulus, ``E_q`` the modulus below interface ``q`` (``E_q-1`` above
it) and ``V(chi) = u / (1 + u)``, ``u = chi / c1 + (chi / c2)^2``: 0 on the surface's own
half-space (``chi -> 0``), 1 when the contact is much wider than the layer (``chi -> oo``:
the substrate's modulus). ``c1`` and ``c2`` are fitted per indentor kind
(:data:`LAYER_FIT`); with a single layer this reproduces Sneddon/Hertz on a homogeneous block
exactly and the FEM's stiffness of a soft layer bonded on a 1.5-10x stiffer substrate within
the error stated in ``docs/tissue.md``. Several layers add their compliance steps (not
checked against the FEM). A buried nodule (a stiff sphere of radius ``rho`` whose top is at
depth ``t``) is a term with ``chi = a / t``, ``E_q = g(x, y) E_nodule + (1 - g) E_s`` (``g``:
its in-plane footprint, a step or smoothstep at the nodule's radius; against the 3-D FEM's
off-axis nodule, ``fem_offaxis.csv``, see ``docs/tissue.md``), weighted by a size factor ``s(rho / t) < 1`` and a cut-off
``G = 1 / (1 + kappa a^2 / rho^2)`` for an indentor much wider than the nodule
(:data:`NODULE_FIT`).

The sum is bounded by the materials present: ``E_min <= E_eff <= E_max``, the least and the
largest of ``E_s`` and every ``E_q``. In linear elasticity the stored energy at a prescribed
indentation grows pointwise with the modulus field, so the tissue is at least as stiff as a
homogeneous block of ``E_min`` and at most as one of ``E_max`` (the Voigt-Reuss argument, Hill,
Proc. Phys. Soc. A 65:349, 1952). The sum itself is sure to stay within them only while the
weights ``s G V`` of the terms against the surface add up to at most 1; overlapping nodules
exceed that and would give a negative (or huge) ``E_eff`` from stiff ones, one below the softest material
from soft ones. Where the bound binds, ``E_eff`` is the bound and ``dE_eff/dd = 0``; where it
does not (every shipped scenario: ``python -m softcontact_env.physics.tissue_bound scenarios``), the
numbers are bit for bit the sum's. Every path applies it: :meth:`Tissue._effective` (numpy),
:meth:`Tissue.modulus_at` (plain floats) and ``softcontact_env.kernels._modulus_at`` (numba).

Because ``a`` is in the law, the probe (r = 2 mm) and the tool (R = 6 mm) see a layered
tissue differently: the paper's ``c = R / r`` holds on homogeneous tissue only. With the
flat punch the layered stiffness no longer changes with the indentation (linear elasticity:
``a`` is fixed); with the sphere it does, through ``a = sqrt(R d)``.
"""

from __future__ import annotations

import math
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from softcontact_env.config import TissueConfig

__all__ = [
    "Tissue",
    "FieldSample",
    "FLOAT_OPS",
    "smoothstep",
    "depth_weight",
    "LAYER_FIT",
    "NODULE_FIT",
    "stiffness_image",
    "stiffness_texture",
]

_TINY_WIDTH = 1e-300  # an edge width of 0 becomes a numerically exact step


def smoothstep(distance_m: np.ndarray, width_m: np.ndarray) -> np.ndarray:
    """C1 ramp from 0 (``distance <= -width/2``) to 1 (``distance >= +width/2``).

    ``distance`` is the signed distance inside the edge, m; a width of 0 gives a step (0.5 on
    the edge itself). The steepest slope is ``1.5 / width`` per metre.
    """
    if not np.any(width_m):
        # sharp edge: the step (0.5 on the edge)
        return np.heaviside(distance_m, 0.5)
    w = np.maximum(width_m, _TINY_WIDTH)
    # t = clip(d / w + 1/2, 0, 1);  s = t^2 (3 - 2 t)
    t = np.clip(distance_m / w + 0.5, 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


#: ``(c1, c2)`` of ``V(chi) = u / (1 + u)``, ``u = chi / c1 + (chi / c2)^2`` for an interface,
#: per indentor kind: least-squares fit to ``softcontact_env/assets/fem_layer.csv``
#: (``python -m softcontact_env.physics.fem.fit``). The exponent is fixed at 2 (a fitted 1.8-2.2 gains
#: under 1 %): a square is exact in numpy and plain floats alike, a general power is not (numpy's
#: vectorised pow differs from libm's in the last bit), and both paths must agree bit for bit.
LAYER_FIT = {"punch": (0.8741, 0.8899), "sphere": (1.437, 0.5996)}
#: ``(k, p, kappa)`` of a nodule, a sphere of radius ``rho`` whose top is at depth ``t``: a
#: term ``V = s G V_layer(a / t)`` with the size factor ``s = (rho / t)^p / (k + (rho / t)^p)``
#: and ``G = 1 / (1 + kappa a^2 / rho^2)`` (an indentor much wider than the nodule feels it
#: less); fit to ``softcontact_env/assets/fem_nodule.csv``.
NODULE_FIT = {"punch": (1.877, 1.262, 1.699), "sphere": (2.142, 1.191, 1.047)}


def depth_weight(chi: np.ndarray, c1, c2) -> tuple[np.ndarray, np.ndarray]:
    """``V(chi) = u / (1 + u)`` with ``u = chi / c1 + (chi / c2)^2``, and ``chi dV/dchi``
    (``chi >= 0``)."""
    lin, sq = chi * (1.0 / c1), chi * (1.0 / c2)
    pw = sq * sq
    u = lin + pw
    den = 1.0 / (1.0 + u)
    # chi dV/dchi = (chi / c1 + 2 (chi / c2)^2) / (1 + u)^2
    return u * den, (lin + 2.0 * pw) * den * den


#: Contact-law parameters that every environment of one batch shares.
SHARED_FIELDS = (
    "contact_law",
    "poisson_ratio",
    "damping_time_constant_s",
    "hunt_crossley_alpha_s_per_m",
)


def _check_shared(config: TissueConfig, reference: TissueConfig, label: str) -> None:
    for name in SHARED_FIELDS:
        if getattr(config, name) != getattr(reference, name):
            raise ValueError(
                f"{label}.{name}={getattr(config, name)!r}: must equal "
                f"{getattr(reference, name)!r} within one batch"
            )


def _reach(patch) -> tuple[tuple[float, float], tuple[float, float]]:
    """Corners (m) of the box outside which a patch's weight is exactly 0: the half-size plus
    half the edge width (an ellipse's rim scaled by ``1 + w / (2 min(a, b))``), widened by a
    margin against rounding; infinite for a Gaussian."""
    if patch.shape == "gaussian":
        return (-np.inf, -np.inf), (np.inf, np.inf)
    hx, hy = patch.size_m[0] / 2, patch.size_m[1] / 2
    w = patch.edge_width_m
    if patch.shape == "rectangle":
        rx, ry = hx + w / 2, hy + w / 2
    else:  # ellipse: smoothstep((1 - rho) m, w) = 0 once rho >= 1 + w / (2 m)
        scale = 1.0 + w / (2.0 * min(hx, hy))
        rx, ry = hx * scale, hy * scale
    rx, ry = rx * (1 + 1e-9) + 1e-12, ry * (1 + 1e-9) + 1e-12
    cx, cy = patch.center_m
    return (cx - rx, cy - ry), (cx + rx, cy + ry)


class FLOAT_OPS:  # noqa: N801 - used like the numpy module it stands in for
    """The numpy functions :meth:`Tissue.law` uses, for plain floats."""

    minimum = staticmethod(min)
    maximum = staticmethod(max)
    sqrt = staticmethod(math.sqrt)

    @staticmethod
    def where(condition, x, y):
        return x if condition else y


@dataclass(slots=True)
class FieldSample:
    """The tissue field at some lateral positions.

    Attributes
    ----------
    modulus_pa : ndarray, shape (N, ...)
        Surface Young's modulus ``E_s``, Pa.
    depth_gain_pa : ndarray, shape (N, ..., Q)
        ``dE_q`` of each depth term, Pa (Q = layers + nodules; Q may be 0).
    """

    modulus_pa: np.ndarray
    depth_gain_pa: np.ndarray

    def at(self, k: int) -> FieldSample:
        """Column ``k`` of a (N, T) sample: the field at tick ``k`` of a step."""
        return FieldSample(self.modulus_pa[:, k], self.depth_gain_pa[:, k])


def _numpy_sum(values: list[float]) -> float:
    """``np.sum`` of a 1-D float64 array, for a list of floats, bit for bit: numpy adds
    fewer than 8 terms left to right and up to 128 pairwise in 8 interleaved partial sums
    (its ``pairwise_sum``); longer lists are handed to numpy."""
    n = len(values)
    if n < 8:
        total = 0.0
        for v in values:
            total += v
        return total
    if n > 128:
        return float(np.sum(values))
    r = values[:8]
    end = n - n % 8
    for i in range(8, end, 8):
        for j in range(8):
            r[j] += values[i + j]
    total = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]))
    for v in values[end:]:
        total += v
    return total


def _combine(
    e_s: np.ndarray, compliance: np.ndarray, e_lo: np.ndarray | None, e_hi: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray]:
    """``E_eff = 1 / (1 / E_s + sum_q ...)`` (Pa) from the surface modulus (Pa) and the depth
    terms' summed compliance (1/Pa), bounded by the softest and the stiffest modulus present,
    ``e_lo`` and ``e_hi`` (Pa; None: unbounded, the law alone, for
    :mod:`softcontact_env.physics.tissue_bound`'s comparison); and where the bound binds (a boolean
    array: there ``dE_eff/dd = 0``).

    Exactly ``E_s`` where no term acts (sum 0): in floating point ``1 / (1 / E_s)`` is not
    always ``E_s``, and an environment without depth structure (which skips this sum) must get
    the same numbers alone as in a batch beside environments with layers or nodules. Where the
    bound does not bind, ``1 / inv`` exactly as without it."""
    # 1 / E_eff = 1 / E_s + sum dS_q s_q G_q V_q
    inv = 1.0 / e_s + compliance
    if e_lo is None or e_hi is None:
        with np.errstate(divide="ignore", over="ignore"):
            e = 1.0 / inv
        return np.where(compliance == 0.0, e_s, e), np.zeros(np.shape(e), dtype=bool)
    # E_min <= E_eff <= E_max  <=>  1 / E_max <= 1 / E_eff <= 1 / E_min  (also catches
    # 1 / E_eff <= 0: stiff terms whose compliance steps outweigh 1 / E_s)
    stiff, soft = inv < 1.0 / e_hi, inv > 1.0 / e_lo
    binds = stiff | soft
    e = np.where(binds, np.where(stiff, e_hi, e_lo), 1.0 / np.where(binds, 1.0, inv))
    return np.where(compliance == 0.0, e_s, e), binds


class Tissue:
    """A batch of tissues (one per environment) and their contact law.

    Parameters
    ----------
    configs : sequence of TissueConfig
        One per environment (N = len(configs)). The contact law, Poisson's ratio and damping
        parameters must agree across the batch.
    """

    def __init__(self, configs: Sequence[TissueConfig]):
        if not configs:
            raise ValueError("configs=[]: need at least one TissueConfig")
        first = configs[0]
        for i, c in enumerate(configs):
            _check_shared(c, first, f"configs[{i}]")
        self.n_envs = len(configs)
        self.contact_law = first.contact_law
        self.poisson_ratio = first.poisson_ratio
        self.damping_time_constant_s = first.damping_time_constant_s
        self.hunt_crossley_alpha_s_per_m = first.hunt_crossley_alpha_s_per_m
        # 1 / (1 - nu^2), the plane-strain factor of both laws
        self._plane = 1.0 / (1.0 - self.poisson_ratio**2)
        self._slots: list[str] = []
        self._n_layers = 0
        self._n_nodules = 0
        self.configs: list[TissueConfig] = list(configs)
        self._build()

    # -- construction -------------------------------------------------------------------
    def _build(self) -> None:
        n = self.n_envs
        # One slot per (patch index); a slot's shape is fixed across the batch.
        n_slots = max(len(c.patches) for c in self.configs)
        shapes: list[str] = []
        for s in range(n_slots):
            kinds = {c.patches[s].shape for c in self.configs if len(c.patches) > s}
            if len(kinds) != 1:
                raise ValueError(
                    f"patches[{s}].shape: environments in one batch disagree ({sorted(kinds)}); "
                    "give every environment the same shape at the same patch index"
                )
            shapes.append(kinds.pop())
        self._slots = shapes
        self._n_layers = max(len(c.layers) for c in self.configs)
        self._n_nodules = max(len(c.nodules) for c in self.configs)
        z = lambda *shape: np.zeros((n, *shape))  # noqa: E731
        self.background_pa = z()
        self.patch_center = z(n_slots, 2)
        self.patch_half = np.ones((n, n_slots, 2))
        self.patch_modulus = z(n_slots)
        self.patch_width = z(n_slots)
        self.patch_active = z(n_slots)
        self.layer_depth = np.ones((n, self._n_layers))
        self.layer_modulus = z(self._n_layers)
        self.layer_active = z(self._n_layers)
        self.nodule_center = z(self._n_nodules, 2)
        self.nodule_radius = np.ones((n, self._n_nodules))
        self.nodule_depth = np.ones((n, self._n_nodules))
        self.nodule_modulus = z(self._n_nodules)
        self.nodule_width = z(self._n_nodules)
        self.nodule_active = z(self._n_nodules)
        # the box outside which a slot's weight is exactly 0, per environment (m); inactive
        # slots reach nowhere, Gaussian ones everywhere
        self._reach_lo = np.full((n, n_slots, 2), np.inf)
        self._reach_hi = np.full((n, n_slots, 2), -np.inf)
        for i, c in enumerate(self.configs):
            self._write(i, c)
        self._depth_terms()
        self._refresh_bounds()

    def _refresh_bounds(self) -> None:
        """Which slots every environment fills, and each slot's reach over the batch (m):
        reductions over all N rows, so a reset marks them stale (``_bounds_stale``) and
        :meth:`field` refreshes them once, however many rows were reset since."""
        self._slot_full = self.patch_active.all(axis=0)
        self._reach_box = (self._reach_lo.min(axis=0), self._reach_hi.max(axis=0))
        self._bounds_stale = False

    def _depth_terms(self, row: int | None = None) -> None:
        """Per depth term (layers, then nodules): depth (m), size factor ``s`` and
        ``kappa / rho^2`` (1/m^2; 0 for a layer); ``(c1, c2)`` of the indentor kind.

        ``row``: only environment ``row``'s terms changed (a reset's :meth:`set_config`): its
        row of the arrays is recomputed in place, by the same element-wise operations, so
        the arrays equal a full recomputation bit for bit; the others are left alone (a full
        recomputation at every reset made resetting all N environments cost O(N^2)).
        """
        kind = "punch" if self.contact_law == "linear" else "sphere"
        self._fit = LAYER_FIT[kind]
        k, p, kappa = NODULE_FIT[kind]
        r = slice(None) if row is None else slice(row, row + 1)
        layer_depth, radius, depth = (
            self.layer_depth[r],
            self.nodule_radius[r],
            self.nodule_depth[r],
        )
        depths = np.concatenate([layer_depth, depth], axis=1)
        # s = (rho / t)^p / (k + (rho / t)^p)
        size = (radius / depth) ** p
        scale = np.concatenate([np.ones_like(layer_depth), size / (k + size)], axis=1)
        cut = np.concatenate([np.zeros_like(layer_depth), kappa / radius**2], axis=1)
        if row is None:
            self._depths, self._scale, self._cut = depths, scale, cut
        else:
            self._depths[r], self._scale[r], self._cut[r] = depths, scale, cut
        self._has_cut = self._n_nodules > 0
        self._punch_cache: dict = {}
        # the same in plain floats, per environment, for modulus_at
        rows = range(self.n_envs) if row is None else (row,)
        terms = [
            list(
                zip(
                    self._depths[i].tolist(),
                    self._scale[i].tolist(),
                    self._cut[i].tolist(),
                    strict=True,
                )
            )
            for i in rows
        ]
        if row is None:
            self._terms = terms
        else:
            self._terms[row] = terms[0]

    def _write(self, i: int, c: TissueConfig) -> None:
        self.background_pa[i] = c.background_youngs_modulus_pa
        self.patch_active[i] = 0.0
        self._reach_lo[i], self._reach_hi[i] = np.inf, -np.inf
        for s, p in enumerate(c.patches):
            self.patch_center[i, s] = p.center_m
            half = 0.5 if p.shape != "gaussian" else 1.0
            self.patch_half[i, s] = (p.size_m[0] * half, p.size_m[1] * half)
            self.patch_modulus[i, s] = p.youngs_modulus_pa
            self.patch_width[i, s] = p.edge_width_m
            self.patch_active[i, s] = 1.0
            self._reach_lo[i, s], self._reach_hi[i, s] = _reach(p)
        self.layer_active[i] = 0.0
        self.layer_depth[i] = 1.0
        for j, layer in enumerate(c.layers):
            self.layer_depth[i, j] = layer.depth_m
            self.layer_modulus[i, j] = layer.youngs_modulus_pa
            self.layer_active[i, j] = 1.0
        self.nodule_active[i] = 0.0
        self.nodule_depth[i] = 1.0
        for j, nod in enumerate(c.nodules):
            self.nodule_center[i, j] = nod.center_m
            self.nodule_radius[i, j] = nod.radius_m
            self.nodule_depth[i, j] = nod.depth_m
            self.nodule_modulus[i, j] = nod.youngs_modulus_pa
            self.nodule_width[i, j] = nod.edge_width_m
            self.nodule_active[i, j] = 1.0

    def set_config(self, i: int, config: TissueConfig) -> None:
        """Give environment ``i`` a new tissue (used at reset by the procedural scenario)."""
        _check_shared(config, self.configs[0], "config")
        self.configs[i] = config
        fits = (
            len(config.patches) <= len(self._slots)
            and all(p.shape == self._slots[s] for s, p in enumerate(config.patches))
            and len(config.layers) <= self._n_layers
            and len(config.nodules) <= self._n_nodules
        )
        if fits:
            self._write(i, config)
            self._bounds_stale = True
            self._depth_terms(i)
        else:
            self._build()

    # -- stage 1: the field at lateral positions -----------------------------------------
    def field(self, x_m: np.ndarray, y_m: np.ndarray) -> FieldSample:
        """Surface modulus and depth gains at lateral positions ``(x, y)``, each shape (N, ...)."""
        if self._bounds_stale:
            self._refresh_bounds()
        x = np.asarray(x_m, dtype=float)
        y = np.asarray(y_m, dtype=float)
        extra = (None,) * (x.ndim - 1)
        idx = (slice(None),) + extra
        e = np.broadcast_to(self.background_pa[idx], x.shape).copy()
        for s in self._reached(x, y):
            shape = self._slots[s]
            cx, cy = self.patch_center[:, s, 0][idx], self.patch_center[:, s, 1][idx]
            hx, hy = self.patch_half[:, s, 0][idx], self.patch_half[:, s, 1][idx]
            dx, dy = x - cx, y - cy
            if shape == "rectangle":
                width = self.patch_width[:, s][idx]
                # w = s(hx - |dx|) s(hy - |dy|): separable smooth box
                w = smoothstep(hx - np.abs(dx), width) * smoothstep(hy - np.abs(dy), width)
            elif shape == "ellipse":
                width = self.patch_width[:, s][idx]
                rho = np.sqrt((dx / hx) ** 2 + (dy / hy) ** 2)
                # signed distance inside the rim, exact for a circle: (1 - rho) min(a, b)
                w = smoothstep((1.0 - rho) * np.minimum(hx, hy), width)
            else:  # gaussian, size = (sigma_x, sigma_y)
                w = np.exp(-0.5 * ((dx / hx) ** 2 + (dy / hy) ** 2))
            if not self._slot_full[s]:
                w = w * self.patch_active[:, s][idx]
            # painter's order: E <- E + w (E_p - E)
            e += w * (self.patch_modulus[:, s][idx] - e)
        gains = []
        prev = e
        for j in range(self._n_layers):
            ej = self.layer_modulus[:, j][idx]
            act = self.layer_active[:, j][idx]
            gains.append(act * (ej - prev))
            prev = np.where(act > 0, ej, prev)
        for j in range(self._n_nodules):
            dx = x - self.nodule_center[:, j, 0][idx]
            dy = y - self.nodule_center[:, j, 1][idx]
            g = smoothstep(
                self.nodule_radius[:, j][idx] - np.hypot(dx, dy), self.nodule_width[:, j][idx]
            )
            gains.append(self.nodule_active[:, j][idx] * g * (self.nodule_modulus[:, j][idx] - e))
        if gains:
            depth_gain = np.stack(gains, axis=-1)
        else:
            depth_gain = np.zeros((*x.shape, 0))
        return FieldSample(e, depth_gain)

    def _reached(self, x: np.ndarray, y: np.ndarray) -> list[int]:
        """The slots whose weight may be nonzero at some of the positions: the others add
        exactly nothing to the field and are skipped. Tested on the bounding box of all
        positions against each slot's reach over the batch (whole-array reductions: per-row
        ones cost more than they save at N = 1 024)."""
        if not self._slots:
            return []
        lo, hi = self._reach_box  # (S, 2) each
        xmin, xmax, ymin, ymax = x.min(), x.max(), y.min(), y.max()
        reach = (xmax >= lo[:, 0]) & (xmin <= hi[:, 0]) & (ymax >= lo[:, 1]) & (ymin <= hi[:, 1])
        return np.flatnonzero(reach).tolist()

    def _compliance_steps(
        self, e_s: np.ndarray, gain: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``1 / E_q - 1 / E_q-1`` (1/Pa) of each depth term from the surface modulus (Pa)
        and the modulus steps ``dE_q`` (Pa): layers in sequence, nodules each against the
        surface; and the softest and the stiffest modulus present, ``min`` and ``max`` of
        ``E_s`` and every ``E_q`` (Pa), the bounds of ``E_eff``."""
        e_col = e_s[..., None]
        inv_s = 1.0 / e_col
        nl = self._n_layers
        if nl <= 1:
            # one layer and the nodules: each step is against the surface, E_q = E_s + dE_q
            e_q = e_col + gain
            steps = 1.0 / e_q - inv_s
        else:
            # E_q = E_s + sum_{j <= q} dE_j
            e_layers = e_col + np.cumsum(gain[..., :nl], axis=-1)
            after = 1.0 / e_layers
            before = np.concatenate([inv_s, after[..., :-1]], axis=-1)
            parts, moduli = [after - before], [e_layers]
            if self._n_nodules:
                e_nod = e_col + gain[..., nl:]
                parts.append(1.0 / e_nod - inv_s)
                moduli.append(e_nod)
            steps = np.concatenate(parts, axis=-1)
            e_q = np.concatenate(moduli, axis=-1)
        # a loop over the few terms: numpy's reductions over a short last axis cost 10x more
        e_lo = e_hi = e_s
        for q in range(e_q.shape[-1]):
            e_lo, e_hi = np.minimum(e_lo, e_q[..., q]), np.maximum(e_hi, e_q[..., q])
        return steps, e_lo, e_hi

    def _punch_weights(self, radius_m, shape) -> np.ndarray:
        """``s G V(a / h)`` of every term for flat punches of radius ``radius_m`` (m), which
        do not depend on the indentation: cached per radius and shape."""
        key = (np.asarray(radius_m, dtype=float).tobytes(), np.shape(radius_m), shape)
        hit = self._punch_cache.get(key)
        if hit is None:
            a = np.broadcast_to(radius_m, shape)[..., None]
            v, _ = depth_weight(a / self._depths, *self._fit)
            hit = v * self._scale / (1.0 + self._cut * a * a)
            self._punch_cache[key] = hit
        return hit

    def _effective(self, sample: FieldSample, depth_m, radius_m, bounded: bool = True):
        """``E_eff`` (Pa) and ``dE_eff/dd`` (Pa/m; None for the flat punch, whose ``E_eff``
        does not depend on the indentation). ``bounded=False``: without the bounds
        ``E_min <= E_eff <= E_max`` (the law alone, for comparison; never in the env)."""
        e_s = sample.modulus_pa
        steps, e_lo, e_hi = self._compliance_steps(e_s, sample.depth_gain_pa)
        if not bounded:
            e_lo = e_hi = None
        if self.contact_law == "linear":
            # contact radius a = R: 1 / E_eff = 1 / E_s + sum dS_q s_q G_q V_q,
            # E_min <= E_eff <= E_max
            w = self._punch_weights(radius_m, np.shape(depth_m))
            return _combine(e_s, (steps * w).sum(-1), e_lo, e_hi)[0], None
        d = np.maximum(depth_m, 0.0)
        # contact radius a = sqrt(R d);  chi = a / h
        a2 = radius_m * d
        v, xv = depth_weight(np.sqrt(a2)[..., None] / self._depths, *self._fit)
        w = steps * self._scale
        if self._has_cut:
            # nodules: G = 1 / (1 + kappa a^2 / rho^2)  (0 for layers: G = 1)
            g = 1.0 / (1.0 + self._cut * a2[..., None])
            w = w * g
            # d(G V)/dd = G (chi V' - 2 V (1 - G)) / (2 d)  (a^2 = R d)
            xv = xv - 2.0 * v * (1.0 - g)
        # 1 / E_eff = 1 / E_s + sum dS_q s_q G_q V_q,  E_min <= E_eff <= E_max
        e, binds = _combine(e_s, (w * v).sum(-1), e_lo, e_hi)
        # dchi/dd = chi / (2 d):  dE/dd = -E^2 sum dS_q s_q G_q (chi V' - ...) / (2 d);
        # 0 where the bound binds (E_eff = E_min or E_max, whatever d)
        de = -e * e * (w * xv).sum(-1) / (2.0 * np.maximum(d, 1e-300))
        return e, np.where(binds, 0.0, de)

    def modulus(
        self, sample: FieldSample, depth_m: np.ndarray, radius_m: float | np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Effective modulus ``E_eff`` (Pa) and ``dE_eff/dd`` (Pa/m) at one tick for indentors
        of radius ``radius_m`` (m) at indentation ``depth_m`` (m), shape of ``depth_m``."""
        if sample.depth_gain_pa.shape[-1] == 0:
            e = np.broadcast_to(sample.modulus_pa, np.shape(depth_m)).copy()
            return e, np.zeros_like(e)
        e, de = self._effective(sample, depth_m, radius_m)
        return e, np.zeros_like(e) if de is None else de

    def modulus_at(
        self,
        env: int,
        modulus_pa: float,
        depth_gain_pa: np.ndarray,
        depth_m: float,
        radius_m: float,
    ) -> tuple[float, float]:
        """:meth:`modulus` of environment ``env`` for one indentor (plain floats): ``E_eff``
        (Pa) and ``dE_eff/dd`` (Pa/m)."""
        # the same operations in the same order as _effective, so that both agree bit for bit
        sphere = self.contact_law != "linear"
        d = depth_m if depth_m > 0.0 else 0.0
        a2 = radius_m * d if sphere else None
        a = math.sqrt(a2) if sphere else radius_m
        inv_s = 1.0 / modulus_pa
        nl = self._n_layers
        prev, cum = inv_s, 0.0
        c1, c2 = self._fit
        r1, r2 = 1.0 / c1, 1.0 / c2
        wv: list[float] = []
        wx: list[float] = []
        e_lo = e_hi = modulus_pa
        gains = depth_gain_pa.tolist() if isinstance(depth_gain_pa, np.ndarray) else depth_gain_pa
        for q, (gain, (h, scale, cut)) in enumerate(zip(gains, self._terms[env], strict=True)):
            if nl > 1 and q < nl:  # layers in sequence: E_q = E_s + sum_{j <= q} dE_j
                cum = gain if q == 0 else cum + gain
                e_q = modulus_pa + cum
                after = 1.0 / e_q
                step, prev = after - prev, after
            else:  # one layer, or nodules: against the surface, E_q = E_s + dE_q
                e_q = modulus_pa + gain
                step = 1.0 / e_q - inv_s
            # the bounds of E_eff: the softest and the stiffest modulus present
            e_lo, e_hi = min(e_lo, e_q), max(e_hi, e_q)
            chi = a / h
            lin, sq = chi * r1, chi * r2
            pw = sq * sq
            u = lin + pw
            den = 1.0 / (1.0 + u)
            v = u * den
            if not sphere:
                wv.append(step * (v * scale / (1.0 + cut * a * a)))
                continue
            xv = (lin + 2.0 * pw) * den * den
            w = step * scale
            if cut:
                g = 1.0 / (1.0 + cut * a2)
                w = w * g
                xv = xv - 2.0 * v * (1.0 - g)
            wv.append(w * v)
            wx.append(w * xv)
        # the terms summed in numpy's order (pairwise from 8 terms on), as _effective's sum
        s_wv = _numpy_sum(wv)
        if s_wv == 0.0:  # no term acts: E_s itself (see _combine)
            e = modulus_pa
        else:
            # 1 / E_eff = 1 / E_s + sum dS_q s_q G_q V_q
            inv = 1.0 / modulus_pa + s_wv
            # E_min <= E_eff <= E_max  <=>  1 / E_max <= 1 / E_eff <= 1 / E_min; where the
            # bound binds, E_eff is the bound and dE_eff/dd = 0
            if inv < 1.0 / e_hi:
                return e_hi, 0.0
            if inv > 1.0 / e_lo:
                return e_lo, 0.0
            e = 1.0 / inv
        if not sphere:
            return e, 0.0
        return e, -e * e * _numpy_sum(wx) / (2.0 * (d if d > 1e-300 else 1e-300))

    # -- stage 2: the contact law at one tick ----------------------------------------------
    def force(
        self,
        depth_m: np.ndarray,
        rate_m_s: np.ndarray,
        radius_m: float | np.ndarray,
        sample: FieldSample,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Normal force (N) and local stiffness ``dF/dd`` (N/m) of indentors, shape (N,).

        ``depth_m`` is the indentation ``d`` (positive into the tissue), ``rate_m_s`` its rate
        ``d'``. Out of contact (``d <= 0``), or where damping would pull, the force is 0 and so
        is the stiffness: the tissue never pulls on the tool. Several indentors at once: give
        ``depth_m`` and ``rate_m_s`` of shape (I, N) and ``radius_m`` of shape (I, 1).
        """
        if sample.depth_gain_pa.shape[-1] == 0:
            return self.law(depth_m, rate_m_s, radius_m, sample.modulus_pa)
        e, de = self._effective(sample, depth_m, radius_m)
        return self.law(depth_m, rate_m_s, radius_m, e, de)

    def law(self, depth_m, rate_m_s, radius_m, modulus_pa, modulus_slope_pa_per_m=None, xp=np):
        """The contact law for the effective modulus ``E`` (Pa) and its slope ``dE/dd``
        (Pa/m; None: uniform in depth): ``(F, dF/dd)`` in N and N/m, zero out of contact or
        where damping would pull.

        ``xp`` is the namespace of the few array functions used: numpy for batches, or
        :data:`FLOAT_OPS` for plain floats (the single-environment PyBullet loop, where a
        numpy call costs more than the arithmetic) -- one set of equations for both.
        """
        e, de = modulus_pa, modulus_slope_pa_per_m
        if self.contact_law == "linear":
            # K = 2 a E / (1 - nu^2)  (flat punch);  D = tau K;  F = K d + D d' = K (d + tau d')
            coef = 2.0 * self._plane * radius_m
            k = coef * e
            arm = depth_m + self.damping_time_constant_s * rate_m_s
            f = k * arm
            # dF/dd = K + K' (d + tau d')
            dfdd = k if de is None else k + coef * de * arm
            # in contact (d > 0) and pushing (F > 0)
            active = xp.minimum(depth_m, f) > 0.0
        else:
            # Hertz: F_h = 4 sqrt(a) E d^1.5 / (3 (1 - nu^2))   (paper eq. hertz_model)
            c = 4.0 / 3.0 * xp.sqrt(radius_m) * self._plane
            d = xp.maximum(depth_m, 0.0)
            sd = xp.sqrt(d)
            f = c * e * d * sd
            # dF_h/dd = 2 sqrt(a) E sqrt(d) / (1 - nu^2) + F_h E'/E   (the paper's "A" delta)
            dfdd = 1.5 * c * e * sd
            if de is not None:
                dfdd = dfdd + c * de * d * sd
            if self.contact_law == "hunt_crossley":
                # F = F_h (1 + 1.5 alpha d')
                damp = 1.0 + 1.5 * self.hunt_crossley_alpha_s_per_m * rate_m_s
                f = f * damp
                dfdd = dfdd * damp
            active = (depth_m > 0.0) & (f > 0.0)
        return xp.where(active, f, 0.0), xp.where(active, dfdd, 0.0)

    @property
    def patch_shapes(self) -> tuple[str, ...]:
        return tuple(self._slots)


def stiffness_image(
    tissue: Tissue, lo_m, hi_m, pixels_per_m: float = 4000.0, env: int = 0
) -> np.ndarray:
    """RGB image (H, W, 3) uint8 of environment ``env``'s surface modulus over the rectangle
    ``lo_m``..``hi_m`` (x, y in m), coloured with matplotlib's ``viridis`` on a log scale."""
    from matplotlib import colormaps

    nx = max(2, int((hi_m[0] - lo_m[0]) * pixels_per_m))
    ny = max(2, int((hi_m[1] - lo_m[1]) * pixels_per_m))
    xs = np.linspace(lo_m[0], hi_m[0], nx)
    ys = np.linspace(hi_m[1], lo_m[1], ny)  # image rows from +y down
    gx, gy = np.meshgrid(xs, ys)
    sub = Tissue([tissue.configs[env]])
    e = sub.field(gx.reshape(1, -1), gy.reshape(1, -1)).modulus_pa.reshape(ny, nx)
    lo, hi = np.log(e.min()), np.log(e.max())
    u = (np.log(e) - lo) / (hi - lo) if hi > lo else np.zeros_like(e)
    return (colormaps["viridis"](u)[:, :, :3] * 255).astype(np.uint8)


def stiffness_texture(tissue: Tissue, lo_m, hi_m, env: int = 0) -> str:
    """:func:`stiffness_image` written to a temporary PNG; returns its path."""
    from PIL import Image

    img = stiffness_image(tissue, lo_m, hi_m, env=env)
    fd, name = tempfile.mkstemp(prefix="softcontact_stiffness_", suffix=".png")
    with open(fd, "wb") as f:
        Image.fromarray(img).save(f, format="PNG")
    return str(Path(name))
