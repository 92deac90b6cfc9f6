"""A map of the probe stiffness along the path, with its uncertainty and its edges, built
from an online estimator's samples (:class:`StiffnessMap`), and the map's metrics
(:func:`median_relative_error`, :func:`edge_position_error_mm`, :func:`calibration`).

The model is the tissue's own (:mod:`softcontact_env.physics.tissue`): patches of constant
stiffness joined by edges that are sharp or smooth (the tissue's smoothstep of width ``w``,
each edge its own: a patch's, or a rim crossed at a slant). Along the path ``s`` (m), with
``m`` edges at ``b_1 < ... < b_m`` between ``m + 1`` levels ``K_0 .. K_m`` (N/m)::

    K(s) = K_0 + sum_j (K_j - K_{j-1}) u(s - b_j; w_j)

``u`` the smoothstep (0 to 1 across ``[-w/2, w/2]``; a step for ``w = 0``): the painter's
order of the tissue on a line. A stationary Gaussian process would smooth the sharp edges of
``static_cubes`` and put its uncertainty everywhere; this model has the edges as parameters
and so their positions, with their own uncertainty, are its output.

Each sample is what an online estimator reports: the stiffness averaged over the stretch of
path its data came from (a lock-in's window, an RLS's memory), a window of ``l_i`` m centred
on ``s_i`` (:func:`place_samples` finds both from the estimator's lag). The model of sample
``i`` is that average, and the estimate is log-normal about it::

    Kbar_i = K_0 + sum_j (K_j - K_{j-1}) A(s_i - b_j; w_j, l_i),
    A(x; w, l) = (U(x + l/2) - U(x - l/2)) / l,   U(x) = int_-oo^x u   (A = u for l = 0)
    log K_hat_i = log Kbar_i + h(s_i) + g(t_i) + b + e_i,   e_i ~ N(0, var_i / K_hat_i^2 + sigma_0^2)
    g ~ GP(0, sigma_g^2 exp(-|t - t'| / ell))   (within a pass; passes independent)
    h ~ GP(0, sigma_h^2 exp(-(s - s')^2 / (2 lambda^2)))   (the field's smooth part)

``var_i`` is the estimator's own variance ((N/m)^2, optional), ``sigma_0`` a white scatter
beyond it, ``b ~ N(0, bias_sd^2)`` the estimator's bias (one constant; its spread given, not
fitted), and ``g`` the estimator's correlated error in time (Ornstein-Uhlenbeck, the
Matern-1/2 kernel): consecutive estimates share most of their data, and the loop's
transients and the estimator's bias wander over ~0.1-0.5 s.

``h`` is the part of the field that patches of constant stiffness do not describe (with
``smooth=True``, the default): a Gaussian patch, a buried nodule seen through the surface,
an edge wider or softer than the others, steps smaller than ``min_jump``. It is a stationary
Gaussian process in the path coordinate (squared-exponential kernel, ``lambda`` within
``smooth_length_m``), on top of the patches: a GP with explicit basis functions (Rasmussen &
Williams, *Gaussian Processes for Machine Learning*, 2006, sec. 2.7), so the edges keep
their positions as parameters and the GP takes only what they leave. Unlike ``g`` it is the
same at every visit of a point: pass 1's way back over the path is what tells the two apart.
A sample averages ``h`` over its window too; the box of ``l_i`` is taken as the Gaussian of
the same variance ``l_i^2 / 12``, under which the kernel stays closed-form::

    cov(h_i, h_j) = sigma_h^2 lambda / r exp(-(s_i - s_j)^2 / (2 r^2)),
    r^2 = lambda^2 + (l_i^2 + l_j^2) / 12

The noise's parameters (and ``h``'s two) are fitted by restricted maximum likelihood
(REML; Rasmussen & Williams 2006, ch. 5), ``ell`` at most a tenth of the record (a longer one
is an offset of every level), so the map's uncertainty is the data's, not a guess. The map's
mean is the patches' field times ``exp`` of ``h``'s posterior mean, and its band adds ``h``'s
posterior spread.

Fit. For each number of edges ``m = 0 .. max_edges``: the best partition of the samples
into ``m + 1`` constant pieces (optimal partitioning by dynamic programming, Jackson et al.
2005, IEEE SPL 12:105) starts a generalised least-squares fit of all the parameters under
the noise's covariance ``C`` (:func:`scipy.optimize.least_squares` on ``L^-1 (y - mu)``,
``C = L L^T``); ``m`` is the one of least BIC, ``-2 log L + (3 m + 1) log n`` (Schwarz
1978) among the models whose every edge changes the stiffness by at least ``min_jump``
(and whose edges are ``min_segment_m`` apart);
the noise is refitted on the best model's residuals and the selection run again (with
``smooth``, from two starts, the patches alone and the patches on a large smooth part, and
the BIC, ``h``'s two parameters counted, picks one of the two). Then each
edge's posterior is computed on a grid between its neighbours, the other parameters held (a
flat prior: where no sample's window covers the edge the likelihood is flat there, and the
edge is known only to lie in that gap), and the edge put at its posterior mean. The levels
and the widths have the Laplace posterior ``N(theta_hat, (J^T C^-1 J)^-1)``. The 95 % band is
the 2.5-97.5 % quantiles of ``K(s)`` over draws of the edges (from their grids), of the
levels and widths (from the Laplace posterior) and of ``h`` given them.

Sources for stiffness maps by palpation: Garg et al., CASE 2016 (a GP map and where to
palpate next); Salman et al., ICRA 2018 (trajectory-optimised palpation for a GP stiffness
map); Ayvali et al., RA-L 2017 (a GP map with continuous palpation). They map 2-D surfaces
with a stationary GP; here the path is a line and the patches are piecewise constant, whose
edges a GP does not localise (``docs/reference-method.md``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import linalg, optimize
from threadpoolctl import threadpool_limits

from softcontact_env.physics.tissue import smoothstep

__all__ = [
    "restart_edges",
    "Edge",
    "StiffnessMap",
    "window_average",
    "place_samples",
    "SampleRecorder",
    "path_coordinate",
    "median_relative_error",
    "edge_position_error_mm",
    "calibration",
]

#: below this a sample's window (m) is a point
_POINT_M = 1e-9
#: cells of an edge's posterior grid
_GRID = 400
#: most samples the noise's REML is evaluated on (every k-th of them)
_REML_SAMPLES = 600


def _vector(name: str, value, size: int | None = None, positive: bool = False) -> np.ndarray:
    """``value`` as a finite 1-D float array (of ``size`` elements; > 0 with ``positive``),
    else ``ValueError`` naming ``name``."""
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: must be a 1-D array of numbers") from None
    if a.ndim != 1:
        raise ValueError(f"{name}.shape={a.shape}: must be 1-D")
    if size is not None and a.size != size:
        raise ValueError(f"{name} has {a.size} elements: must have {size} (one per sample)")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name}: must be finite")
    if positive and not np.all(a > 0):
        raise ValueError(f"{name}: must be > 0 (a stiffness, N/m)")
    return a


def _antiderivative(x_m: np.ndarray, width_m: np.ndarray) -> np.ndarray:
    """``U(x) = int_-oo^x u(xi; w) dxi`` (m) of the smoothstep ``u`` of width ``w`` (m)."""
    w = np.maximum(width_m, 1e-300)
    with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
        # t = clip(x / w + 1/2, 0, 1);  U = w (t^3 - t^4 / 2) + max(x - w/2, 0)
        t = np.clip(x_m / w + 0.5, 0.0, 1.0)
    return w * t**3 * (1.0 - 0.5 * t) + np.maximum(x_m - 0.5 * width_m, 0.0)


def _width_derivative(x_m: np.ndarray, width_m: np.ndarray) -> np.ndarray:
    """``dU/dw`` (m/m) of :func:`_antiderivative`: ``g(t) = t^3 - t^4/2 - (t - 1/2)(3 t^2 -
    2 t^3)`` inside the edge, 0 outside it (and for ``w = 0``)."""
    w = np.maximum(width_m, 1e-300)
    with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
        t = np.clip(x_m / w + 0.5, 0.0, 1.0)
    # U = w t^3 (1 - t/2) + max(x - w/2, 0),  dt/dw = -x / w^2 = -(t - 1/2) / w
    g = t**3 * (1.0 - 0.5 * t) - (t - 0.5) * t * t * (3.0 - 2.0 * t)
    return np.where(np.abs(x_m) < 0.5 * width_m, g, 0.0)


def _terms(x_m, width_m, window_m) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`window_average` ``A`` and its derivatives ``dA/dx`` (1/m) and ``dA/dw``
    (1/m). Arrays broadcast."""
    x = np.asarray(x_m, dtype=float)
    w = np.asarray(width_m, dtype=float)
    ell = np.asarray(window_m, dtype=float)
    wide = ell > _POINT_M
    safe = np.where(wide, ell, 1.0)
    hi, lo = x + 0.5 * safe, x - 0.5 * safe
    # A = (U(x + l/2) - U(x - l/2)) / l;  dA/dx = (u(x + l/2) - u(x - l/2)) / l
    avg = (_antiderivative(hi, w) - _antiderivative(lo, w)) / safe
    d_x = (smoothstep(hi, w) - smoothstep(lo, w)) / safe
    d_w = (_width_derivative(hi, w) - _width_derivative(lo, w)) / safe
    # a point (l = 0): A = u(x), with t = clip(x / w + 1/2, 0, 1):
    # du/dx = 6 t (1 - t) / w,  du/dw = -6 t (1 - t) (t - 1/2) / w
    wp = np.maximum(w, 1e-300)
    with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
        t = np.clip(x / wp + 0.5, 0.0, 1.0)
        bump = np.where(w > 0, 6.0 * t * (1.0 - t) / wp, 0.0)
    point = (smoothstep(x, w), bump, -bump * (t - 0.5))
    return tuple(np.where(wide, a, b) for a, b in zip((avg, d_x, d_w), point, strict=True))


def window_average(x_m, width_m, window_m) -> np.ndarray:
    """The smoothstep of width ``width_m`` (m; 0: a step, 0.5 on the edge) averaged over a
    window of ``window_m`` (m) centred ``x_m`` (m) past the edge: ``A = (U(x + l/2) - U(x -
    l/2)) / l``, the smoothstep itself for a window of 0. Arrays broadcast."""
    return _terms(x_m, width_m, window_m)[0]


def place_samples(sample_time_s, window_s, delay_s: float, time_s, path_m):
    """Where on the path each online estimate comes from: its window's centre (m) and length
    (m).

    An estimate read at ``t`` rests on the band-passed channels over ``[t - W, t]`` (``W``
    = ``window_s``, s: a lock-in's :attr:`~baselines.estimators.LockInEstimator.window_s`,
    or twice an RLS's memory, the boxcar of the same mean age). The linear-phase band-pass
    delays what it passes by its group delay ``tau_f`` (``delay_s``, s: ``(numtaps - 1) /
    2`` ticks, 0.1 s for the environments' 201 taps at 1 kHz), so the estimate describes the
    tissue under the probe over ``[t - tau_f - W, t - tau_f]``: the path between
    ``s(t - tau_f - W)`` and ``s(t - tau_f)``, with ``s(t)`` interpolated in the probe's
    recorded positions ``path_m`` (m) at ``time_s`` (s, increasing). At 10 mm/s a lock-in's
    full 0.4 s window and the band-pass put the centre 3 mm behind the probe.
    """
    t = _vector("sample_time_s", sample_time_s)
    w = _vector("window_s", window_s, t.size)
    if np.any(w < 0):
        raise ValueError("window_s: must be >= 0 (s)")
    if not (np.isfinite(delay_s) and delay_s >= 0):
        raise ValueError(f"delay_s={delay_s!r}: must be a finite number >= 0 (s)")
    times = _vector("time_s", time_s)
    path = _vector("path_m", path_m, times.size)
    if times.size < 2 or np.any(np.diff(times) <= 0):
        raise ValueError("time_s: must be increasing, at least 2 samples (s)")
    # the window's ends on the path: s(t - tau_f - W) and s(t - tau_f)
    lo = np.interp(t - delay_s - w, times, path)
    hi = np.interp(t - delay_s, times, path)
    return 0.5 * (lo + hi), np.abs(hi - lo)


def restart_edges(
    forward_m, backward_m, forward_speed_m_s, backward_speed_m_s, step_s: float, pair_m=2e-3
):
    """Edges (m) and their standard deviations (m) from where an estimator's gate restarted
    on a path run forward and back: a sharp edge restarts it a detection lag ``D`` after the
    probe crosses it, in both directions, so a restart at ``s_f`` going forward (speed
    ``v_f``) and one at ``s_b`` coming back (``v_b``) within ``pair_m`` of it put the edge at

        e = (v_b s_f + v_f s_b) / (v_f + v_b)     (s_f = e + v_f D,  s_b = e - v_b D)

    whatever ``D`` is. Each restart is known to one step (``step_s``): ``sd = v_f v_b
    step_s / (v_f + v_b)``. Restarts without a partner (a gate that fired on the loop's own
    transient, a smooth edge seen one way only) give none. Speeds in m/s (> 0), at each
    restart."""
    f = _vector("forward_m", forward_m)
    b = _vector("backward_m", backward_m)
    vf = np.broadcast_to(np.asarray(forward_speed_m_s, dtype=float), f.shape)
    vb = np.broadcast_to(np.asarray(backward_speed_m_s, dtype=float), b.shape)
    if not (np.all(vf > 0) and np.all(vb > 0)):
        raise ValueError("forward_speed_m_s/backward_speed_m_s: must be > 0 (m/s)")
    edges, sds = [], []
    used = np.zeros(b.size, dtype=bool)
    for i in np.argsort(f):
        gap = np.where(used, np.inf, np.abs(b - f[i]))
        if not gap.size or gap.min() > pair_m:
            continue
        j = int(np.argmin(gap))
        used[j] = True
        edges.append((vb[j] * f[i] + vf[i] * b[j]) / (vf[i] + vb[j]))
        sds.append(vf[i] * vb[j] * step_s / (vf[i] + vb[j]))
    return np.array(edges), np.array(sds)


class SampleRecorder:
    """An online estimator's samples and the probe's path, recorded step by step, then
    filtered and placed on the path (:meth:`samples`) for a :class:`StiffnessMap`.

    Per step: :meth:`add` the estimate read at time ``t`` (s) -- ``K_hat`` (N/m), its
    variance ((N/m)^2), the window it rests on (s) and whether the tool was in contact --
    and :meth:`add_path` the probe's distance along the path (m) at the step's end.
    """

    def __init__(self):
        self._raw: dict[str, list] = {key: [] for key in ("t", "window", "k", "var", "contact")}
        self._path: dict[str, list] = {"time": [0.0], "s": [0.0]}

    def add(self, time_s, k_n_per_m, variance, window_s, in_contact) -> None:
        for key, value in zip(
            ("t", "k", "var", "window", "contact"),
            (float(time_s), float(k_n_per_m), float(variance), float(window_s), bool(in_contact)),
            strict=True,
        ):
            self._raw[key].append(value)

    def add_path(self, time_s, s_m) -> None:
        if float(time_s) > self._path["time"][-1]:
            self._path["time"].append(float(time_s))
            self._path["s"].append(float(s_m))

    def restarts(self, min_drop_s: float) -> tuple[np.ndarray, np.ndarray]:
        """Where the estimator's window restarted: the steps in contact whose window is more
        than ``min_drop_s`` (s) shorter than the step before's, also in contact; their time
        (s) and the probe's distance along the path then (m)."""
        window = np.array(self._raw["window"])
        contact = np.array(self._raw["contact"], dtype=bool)
        drop = contact[1:] & contact[:-1] & (window[1:] < window[:-1] - min_drop_s)
        t = np.array(self._raw["t"])[1:][drop]
        return t, np.interp(t, *self.path)

    @property
    def path(self) -> tuple[np.ndarray, np.ndarray]:
        """The recorded ``(time_s, s_m)`` of the probe (s, m)."""
        return np.array(self._path["time"]), np.array(self._path["s"])

    def samples(self, delay_s: float, min_window_s: float) -> dict[str, np.ndarray]:
        """The estimates kept for a map, placed on the path (:func:`place_samples`): those
        in contact whose window is at least ``min_window_s`` (s) and lies wholly after the
        first contact (``delay_s``, s: the band-pass's group delay), with ``K_hat > 0`` and a
        finite variance. Returns ``s_m``, ``window_m``, ``k_n_per_m``, ``variance`` and
        ``time_s`` (when each was read)."""
        raw = {key: np.array(value) for key, value in self._raw.items()}
        t, window, contact = raw["t"], raw["window"], raw["contact"].astype(bool)
        first = t[np.argmax(contact)] if contact.any() else np.inf
        keep = (
            contact
            & (window >= min_window_s - 1e-9)
            & (t - delay_s - window >= first)
            & (raw["k"] > 0)
            & np.isfinite(raw["var"])
        )
        time_s, path_m = self.path
        if not keep.any() or time_s.size < 2:
            empty = np.zeros(0)
            return {
                "s_m": empty,
                "window_m": empty,
                "k_n_per_m": empty,
                "variance": empty,
                "time_s": empty,
            }
        s_m, window_m = place_samples(t[keep], window[keep], delay_s, time_s, path_m)
        return {
            "s_m": s_m,
            "window_m": window_m,
            "k_n_per_m": raw["k"][keep],
            "variance": raw["var"][keep],
            "time_s": t[keep],
        }


def path_coordinate(x_m, y_m, start_m, end_m, tolerance_m: float = 1e-4) -> np.ndarray:
    """Distance (m) along the straight path from ``start_m`` to ``end_m`` ((x, y), m) of the
    points ``(x_m, y_m)`` (m): their projection on it. ``ValueError`` for a point farther
    than ``tolerance_m`` (m) from the path's line (the map is of the path, not the surface)."""
    x = _vector("x_m", x_m)
    y = _vector("y_m", y_m, x.size)
    p0 = np.asarray(start_m, dtype=float)
    d = np.asarray(end_m, dtype=float) - p0
    length = float(np.hypot(*d))
    if p0.shape != (2,) or d.shape != (2,) or not length > 0:
        raise ValueError(f"start_m={start_m!r}, end_m={end_m!r}: must be two distinct (x, y)")
    u = d / length
    dx, dy = x - p0[0], y - p0[1]
    off = np.abs(dx * u[1] - dy * u[0])
    if np.any(off > tolerance_m):
        raise ValueError(
            f"x_m/y_m: a point lies {off.max():.3g} m off the path, more than "
            f"tolerance_m={tolerance_m!r}"
        )
    return dx * u[0] + dy * u[1]


@dataclass(frozen=True)
class Edge:
    """An edge of the map: where the stiffness steps (``position_m``, m, the posterior mean;
    the smoothstep's middle) with its posterior standard deviation ``std_m`` (m), and the
    levels before and after it along the path (N/m), and its smoothstep's width (m)."""

    position_m: float
    std_m: float
    k_before_n_per_m: float
    k_after_n_per_m: float
    width_m: float = 0.0


def _field(log_k: np.ndarray, edges: np.ndarray, widths, s: np.ndarray, window) -> np.ndarray:
    """``Kbar`` (N/m) at ``s`` (m) averaged over ``window`` (m) (0: the field itself), edge
    ``j`` of width ``widths[j]`` (m)."""
    k = np.exp(log_k)
    out = np.full(s.shape, k[0])
    for j, b in enumerate(edges):
        out = out + (k[j + 1] - k[j]) * window_average(s - b, widths[j], window)
    return out


def _partitions(y, weight, s, max_edges: int, min_segment_m: float) -> list:
    """The least-squares partitions of the samples (sorted by ``s``) into ``m + 1`` constant
    pieces, ``m = 0 .. max_edges``, by dynamic programming: the break indices of each (None
    where none exists). A piece spans at least ``min_segment_m`` (m) of ``s``; a break
    falls between two distinct positions."""
    n = y.size
    s0 = np.concatenate([[0.0], np.cumsum(weight)])
    s1 = np.concatenate([[0.0], np.cumsum(weight * y)])
    s2 = np.concatenate([[0.0], np.cumsum(weight * y * y)])
    cuts = np.concatenate([[0], np.flatnonzero(np.diff(s) > 0) + 1, [n]])
    i, j = cuts[:, None], cuts[None, :]
    with np.errstate(divide="ignore", invalid="ignore"):
        # the weighted squared error of y[i:j] about its mean
        cost = s2[j] - s2[i] - (s1[j] - s1[i]) ** 2 / (s0[j] - s0[i])
    span = s[np.maximum(j - 1, 0)] - s[np.minimum(i, n - 1)]
    cost = np.where((j > i) & (span >= min_segment_m - 1e-12), np.maximum(cost, 0.0), np.inf)
    best = cost[0].copy()  # best[c]: samples [0, cuts[c]) in m + 1 pieces
    back: list[np.ndarray] = []
    out: list[list | None] = [[] if np.isfinite(best[-1]) else None]
    for _ in range(max_edges):
        total = best[:, None] + cost
        arg = np.argmin(total, axis=0)
        best = total[arg, np.arange(cuts.size)]
        back.append(arg)
        if not np.isfinite(best[-1]):
            out.append(None)
            continue
        breaks, c = [], cuts.size - 1
        for step in reversed(back):
            c = int(step[c])
            breaks.append(int(cuts[c]))
        out.append(sorted(breaks))
    return out


@dataclass
class _Model:
    """One fitted model: log-levels (m + 1,), edges (m,), their widths (m,; m),
    log-likelihood."""

    log_k: np.ndarray
    edges: np.ndarray
    widths: np.ndarray
    loglik: float
    #: one width shared by every edge (fitted as one parameter)
    tied: bool = True

    @property
    def theta(self) -> np.ndarray:
        """``[log K_0..log K_m, b_1..b_m, w_1..w_m]``."""
        return np.concatenate([self.log_k, self.edges, self.widths])

    @classmethod
    def split(cls, theta: np.ndarray, loglik: float = np.nan, tied: bool = True) -> _Model:
        """The model of ``theta`` (``3 m + 1`` numbers)."""
        m = (theta.size - 1) // 3
        return cls(theta[: m + 1], theta[m + 1 : 2 * m + 1], theta[2 * m + 1 :], loglik, tied)


def _tie(m: int, tied: bool) -> np.ndarray:
    """``T`` with ``theta = T x`` (``3 m + 1`` by ``q``): ``x`` the free parameters, the
    levels, the edges, and one width shared by every edge (``tied``) or a width each. Its
    columns are disjoint indicators, so ``x = T^T theta / colsum(T)`` for a ``theta`` of
    that form."""
    if not (tied and m > 1):
        return np.eye(3 * m + 1)
    t = np.zeros((3 * m + 1, 2 * m + 2))
    t[: 2 * m + 1, : 2 * m + 1] = np.eye(2 * m + 1)
    t[2 * m + 1 :, -1] = 1.0
    return t


def _free(theta: np.ndarray, tie: np.ndarray) -> np.ndarray:
    """The free parameters ``x`` of ``theta = T x`` (:func:`_tie`)."""
    return (tie.T @ theta) / tie.sum(axis=0)


class StiffnessMap:
    """The probe stiffness along the path from an online estimator's samples (the model and
    its fit: the module's docstring).

    Parameters
    ----------
    s_m : array (n,)
        Sample positions along the path, m: the centres of the estimator's windows
        (:func:`place_samples`; :func:`path_coordinate` for (x, y) on a straight path).
    k_n_per_m : array (n,)
        The estimates, N/m (> 0).
    variance : array (n,), optional
        The estimator's variance of each estimate, (N/m)^2 (None: 0, the fitted noise alone).
    window_m : array (n,), optional
        The length of path each estimate averages over, m (None: points).
    time_s : array (n,), optional
        When each estimate was read, s, increasing: the estimator's error is correlated in
        time (None: one sample per unit of time, in the order given).
    max_edges : int
        Most edges tried (the BIC picks the number).
    min_segment_m : float
        Shortest stretch between two edges, m.
    min_jump : float
        Smallest relative change of stiffness an edge makes (default 0.1: 10 %): the
        online estimators' own slow errors (a lock-in's bias differs by 5-10 % between the
        probe held still and sliding; the loop's transient after an edge) would otherwise
        be mapped as patches.
    max_edge_width_m : float
        Widest edge, m.
    draws : int
        Posterior draws behind :meth:`band`.
    edge_hints_m : array, optional
        Evidence of where edges are, m, independent of the samples (e.g. where an
        estimator's gate restarted, :func:`restart_edges`): each edge's posterior is
        multiplied by a normal of ``edge_hint_sd_m`` about the hint nearest to it between
        its neighbours. Where no sample's window covers an edge (the lock-in's restart gap)
        the samples' likelihood is flat over the gap and the hint places it.
    edge_hint_sd_m : float or array
        The hints' standard deviation, m (default 1e-4).
    bias_sd : float
        The prior standard deviation of the estimator's relative bias (default 0): a
        constant error of every sample's ``log K_hat``, which no fit can tell from the levels
        and so only the estimator's own characterisation gives (the lock-in in the paper's
        loop under-estimates by 2-3 % on the flats, ``docs/studies.md``). It widens the
        levels' posterior, and the band, by that much; the fit and the mean are unchanged.
    smooth : bool
        Fit the field's smooth part ``h`` (the module's docstring) on top of the patches
        (default True; False: patches alone).
    smooth_length_m : (float, float)
        The range of ``h``'s length scale ``lambda``, m (default 5-30 mm: above the lock-in's
        2-4 mm windows and below the path's length, where ``h`` would be an offset of the
        levels).
    bic_patience : int
        Models are fitted in order of their number of edges, up to ``max_edges``, and the
        search stops once this many more edges in a row have not lowered the BIC (0: every
        number is fitted). Default 3.
    seed : int
        Seed of those draws.

    Raises
    ------
    ValueError
        Naming the argument, for arrays of unequal lengths, non-finite values, a stiffness
        <= 0, a negative variance or window, times that do not increase, fewer than 3
        samples, or a ``smooth_length_m`` that is not ``0 < low <= high``.
    """

    def __init__(
        self,
        s_m,
        k_n_per_m,
        variance=None,
        window_m=None,
        time_s=None,
        *,
        max_edges: int = 12,
        min_segment_m: float = 1e-3,
        min_jump: float = 0.1,
        max_edge_width_m: float = 0.01,
        draws: int = 400,
        seed: int = 0,
        bic_patience: int = 3,
        smooth: bool = True,
        smooth_length_m: tuple[float, float] = (5e-3, 3e-2),
        bias_sd: float = 0.0,
        edge_hints_m=None,
        edge_hint_sd_m=1e-4,
    ):
        if not (isinstance(max_edges, (int, np.integer)) and max_edges >= 0):
            raise ValueError(f"max_edges={max_edges!r}: must be an integer >= 0")
        for name, value in (
            ("min_segment_m", min_segment_m),
            ("max_edge_width_m", max_edge_width_m),
        ):
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"{name}={value!r}: must be a finite number > 0 (m)")
        if not (isinstance(draws, (int, np.integer)) and draws >= 40):
            raise ValueError(f"draws={draws!r}: must be an integer >= 40")
        if not (np.isfinite(min_jump) and min_jump >= 0):
            raise ValueError(f"min_jump={min_jump!r}: must be a finite number >= 0")
        self.min_jump = float(min_jump)
        self.max_edges = int(max_edges)
        self.min_segment_m = float(min_segment_m)
        self.max_edge_width_m = float(max_edge_width_m)
        self.draws = int(draws)
        self.seed = int(seed)
        if not (isinstance(bic_patience, (int, np.integer)) and bic_patience >= 0):
            raise ValueError(f"bic_patience={bic_patience!r}: must be an integer >= 0")
        self.bic_patience = int(bic_patience)
        try:
            low, high = (float(x) for x in smooth_length_m)
        except (TypeError, ValueError):
            raise ValueError(
                f"smooth_length_m={smooth_length_m!r}: must be two numbers (low, high), m"
            ) from None
        if not (np.isfinite(high) and 0 < low <= high):
            raise ValueError(
                f"smooth_length_m={smooth_length_m!r}: must be finite with 0 < low <= high (m)"
            )
        if not (np.isfinite(bias_sd) and bias_sd >= 0):
            raise ValueError(f"bias_sd={bias_sd!r}: must be a finite number >= 0")
        self.bias_sd = float(bias_sd)
        hints = np.zeros(0) if edge_hints_m is None else _vector("edge_hints_m", edge_hints_m)
        sd = np.broadcast_to(np.asarray(edge_hint_sd_m, dtype=float), hints.shape)
        if not np.all(np.isfinite(sd) & (sd > 0)):
            raise ValueError(f"edge_hint_sd_m={edge_hint_sd_m!r}: must be finite and > 0 (m)")
        self.edge_hints_m, self.edge_hint_sd_m = hints, np.array(sd)
        self.smooth = bool(smooth)
        self.smooth_length_m = (low, high)
        self._data = {key: np.zeros(0) for key in ("s", "k", "var", "win", "t", "pass")}
        self.update(s_m, k_n_per_m, variance, window_m, time_s)

    # -- data ----------------------------------------------------------------------------
    def update(self, s_m, k_n_per_m, variance=None, window_m=None, time_s=None) -> StiffnessMap:
        """Add a pass of samples (the arguments as the constructor's; e.g. the second pass
        over the path: its errors are independent of the first's) and refit the map on all
        of them; returns the map."""
        s = _vector("s_m", s_m)
        k = _vector("k_n_per_m", k_n_per_m, s.size, positive=True)
        var = np.zeros(s.size) if variance is None else _vector("variance", variance, s.size)
        win = np.zeros(s.size) if window_m is None else _vector("window_m", window_m, s.size)
        t = np.arange(float(s.size)) if time_s is None else _vector("time_s", time_s, s.size)
        if np.any(var < 0):
            raise ValueError("variance: must be >= 0 ((N/m)^2)")
        if np.any(win < 0):
            raise ValueError("window_m: must be >= 0 (m)")
        if np.any(np.diff(t) <= 0):
            raise ValueError("time_s: must increase (s)")
        n_pass = float(self._data["pass"].max() + 1) if self._data["pass"].size else 0.0
        if self._data["s"].size + s.size < 3:
            raise ValueError(f"s_m has {s.size} samples: a map needs at least 3")
        new = {"s": s, "k": k, "var": var, "win": win, "t": t, "pass": np.full(s.size, n_pass)}
        self._data = {key: np.concatenate([self._data[key], new[key]]) for key in new}
        # one BLAS thread: the fit's matrices are small (n of a few hundred), and threads
        # that contend with other work slow its thousands of Cholesky solves 10-40x
        with threadpool_limits(limits=1):
            self._fit()
        return self

    @property
    def n_samples(self) -> int:
        return int(self._data["s"].size)

    @property
    def span_m(self) -> tuple[float, float]:
        """The stretch of path the samples cover, (first, last) position, m: the map does not
        extrapolate beyond it."""
        s = self._data["s"]
        return float(s.min()), float(s.max())

    # -- the fit -------------------------------------------------------------------------
    def _mu_jac(self, theta: np.ndarray, m: int) -> tuple[np.ndarray, np.ndarray]:
        """``log Kbar`` of every sample and its Jacobian in ``theta = [log K_0..log K_m,
        b_1..b_m, w_1..w_m]``."""
        s, win = self._data["s"], self._data["win"]
        k = np.exp(theta[: m + 1])
        edges, widths = theta[m + 1 : 2 * m + 1], theta[2 * m + 1 : 3 * m + 1]
        a, d_x, d_w = _terms(s[None, :] - edges[:, None], widths[:, None], win[None, :])
        jump = np.diff(k)[:, None]
        # Kbar = K_0 + sum_j (K_j - K_{j-1}) A_j  (floored: a trial may cross its own edges)
        f = np.maximum(k[0] + np.sum(jump * a, axis=0), 1e-300)
        jac = np.empty((s.size, theta.size))
        # dKbar/dlog K_j = K_j (A_j - A_{j+1}),  A_0 = 1, A_{m+1} = 0
        ones = np.ones((1, s.size))
        levels = np.vstack([ones, a]) - np.vstack([a, 0.0 * ones])
        jac[:, : m + 1] = (levels * k[:, None]).T
        # dKbar/db_j = -(K_j - K_{j-1}) dA_j/dx;  dKbar/dw_j = (K_j - K_{j-1}) dA_j/dw
        jac[:, m + 1 : 2 * m + 1] = (-jump * d_x).T
        jac[:, 2 * m + 1 :] = (jump * d_w).T
        # d log Kbar = dKbar / Kbar
        return np.log(f), jac / f[:, None]

    def _smooth_cov(self, noise: np.ndarray, ds2: np.ndarray, wsum: np.ndarray) -> np.ndarray:
        """``cov(h_a, h_b)`` of the smooth part between window averages whose centres are
        ``ds2`` (m^2) apart squared and whose windows' variances add to ``wsum`` (m^2)."""
        sigma_h, lam = np.exp(noise[3:5])
        # sigma_h^2 lambda / r exp(-ds^2 / (2 r^2)),  r^2 = lambda^2 + (l_a^2 + l_b^2) / 12
        r2 = lam * lam + wsum
        return sigma_h**2 * lam / np.sqrt(r2) * np.exp(-0.5 * ds2 / r2)

    def _cholesky(self, noise: np.ndarray) -> np.ndarray:
        """``L`` of ``C = L L^T = diag(v_i + sigma_0^2) + sigma_g^2 exp(-|t_i - t_j| / ell)``
        (within a pass) ``+ cov(h_i, h_j)`` (with h's two parameters) for ``noise = [log
        sigma_0, log sigma_g, log ell(, log sigma_h, log lambda)]``."""
        sigma0, sigma_g, ell = np.exp(noise[:3])
        c = sigma_g**2 * np.exp(-self._lag / ell) * self._same
        if noise.size == 5:
            c += self._smooth_cov(noise, self._ds2, self._wsum)
        c[np.diag_indices_from(c)] += self._v + sigma0**2
        # the estimator's bias, one constant for every sample: cov = bias_sd^2 (the REML is
        # blind to it, a constant being in the levels' span, so it is left out there)
        c += self.bias_sd**2
        return linalg.cholesky(c, lower=True)

    def _fit_noise(self, model: _Model, noise: np.ndarray) -> np.ndarray:
        """The noise's restricted maximum likelihood (REML: the likelihood of the residuals
        once the model's fitted mean is accounted for, which plain ML's variances fall
        short of; Patterson & Thompson 1971, Biometrika 58:545) under ``model``, for its
        levels."""
        m = model.edges.size
        mu, jac = self._mu_jac(model.theta, m)
        # on every k-th sample, at most _REML_SAMPLES of them (each evaluation factors and
        # inverts C, n^3): consecutive estimates share nearly all their window's data, and
        # the noise's few parameters are as well determined by half of them
        idx = np.arange(0, mu.size, int(np.ceil(mu.size / _REML_SAMPLES)))
        mats = self._matrices(idx)
        resid = (self._y - mu)[idx]
        # the levels' columns: the mean's linear part (an edge's column is 0 wherever no
        # sample's window covers it, and would make J^T C^-1 J singular)
        jac = jac[idx, : m + 1]

        def nll(x):
            return self._reml(x, resid, jac, mats)

        bounds = self._noise_bounds[: noise.size]
        fit = optimize.minimize(nll, noise, jac=True, method="L-BFGS-B", bounds=bounds)
        return fit.x

    def _reml(self, x: np.ndarray, resid: np.ndarray, jac: np.ndarray, mats: dict) -> tuple:
        """``-log L_REML`` of the noise ``x`` (:meth:`_cholesky`'s) for the residuals
        ``resid`` of a model whose mean's linear part has the columns ``jac``, over the
        samples of ``mats`` (:meth:`_matrices`), and its gradient in ``x``."""
        parts = self._covariance_parts(x, mats)
        chol = linalg.cholesky(sum(parts), lower=True)
        z = linalg.solve_triangular(chol, resid, lower=True)
        jw = linalg.solve_triangular(chol, jac, lower=True)
        # -log L_REML = r^T C^-1 r / 2 + log det L + log det(J^T C^-1 J) / 2 + const
        gram = jw.T @ jw
        value = 0.5 * z @ z + np.sum(np.log(np.diag(chol))) + 0.5 * np.linalg.slogdet(gram)[1]
        # its gradient (Rasmussen & Williams 2006, eq. 5.9, with REML's projection):
        # d/dx_k = tr(W dC/dx_k) / 2 - a^T dC/dx_k a / 2,
        # a = C^-1 r,  W = C^-1 - B (J^T B)^-1 B^T,  B = C^-1 J
        inv, info = linalg.lapack.dpotri(chol, lower=1)
        if info != 0:  # (a factor that just succeeded inverts; kept for safety)
            raise np.linalg.LinAlgError(f"dpotri failed: info={info}")
        inv = np.tril(inv) + np.tril(inv, -1).T
        a = inv @ resid
        b = inv @ jac
        w = inv - b @ np.linalg.solve(gram, b.T)
        # the white part's dC is 2 sigma_0^2 I: its trace and quadratic form directly
        grad = [np.exp(2.0 * x[0]) * (np.trace(w) - a @ a)]
        grad += [
            0.5 * np.vdot(w, d) - 0.5 * a @ (d @ a)
            for d in self._covariance_derivatives(x, parts, mats)
        ]
        return value, np.array(grad)

    def _matrices(self, idx=None) -> dict[str, np.ndarray]:
        """The samples' (``idx``'s; None: all) variances and pairwise lags, distances and
        windows that ``C`` is built from."""
        if idx is None:
            idx = np.arange(self._y.size)
        pair = np.ix_(idx, idx)
        return {
            "v": self._v[idx],
            "lag": self._lag[pair],
            "same": self._same[pair],
            "ds2": self._ds2[pair],
            "wsum": self._wsum[pair],
        }

    def _covariance_parts(self, noise: np.ndarray, mats: dict) -> list[np.ndarray]:
        """``C``'s terms for ``noise`` (:meth:`_cholesky`) over the samples of ``mats``
        (:meth:`_matrices`): the white diagonal, the correlated error ``G`` and, with h's two
        parameters, the smooth part ``H``."""
        sigma0, sigma_g, ell = np.exp(noise[:3])
        parts = [
            np.diag(mats["v"] + sigma0**2),
            sigma_g**2 * np.exp(-mats["lag"] / ell) * mats["same"],
        ]
        if noise.size == 5:
            parts.append(self._smooth_cov(noise, mats["ds2"], mats["wsum"]))
        return parts

    def _covariance_derivatives(self, noise: np.ndarray, parts: list, mats: dict) -> list:
        """``dC / d noise_k`` for the noise's (log) parameters but ``sigma_0`` (whose is
        ``2 sigma_0^2 I``)."""
        ell = np.exp(noise[2])
        # G = sigma_g^2 exp(-|dt| / ell) (within a pass):
        # dG/d log sigma_g = 2 G, dG/d log ell = G |dt| / ell
        out = [2.0 * parts[1], parts[1] * mats["lag"] / ell]
        if noise.size == 5:
            lam = np.exp(noise[4])
            # H = sigma_h^2 lambda / r exp(-ds^2 / (2 r^2)), r^2 = lambda^2 + wsum:
            # dH/d log sigma_h = 2 H, dH/d log lambda = H (1 - lambda^2 / r^2 + ds^2 lambda^2 / r^4)
            q = lam * lam / (lam * lam + mats["wsum"])
            out += [2.0 * parts[2], parts[2] * (1.0 - q + mats["ds2"] * q * q / (lam * lam))]
        return out

    def _fit_model(self, theta0: np.ndarray, m: int, chol: np.ndarray, tied: bool = True) -> _Model:
        """Generalised least squares of the model from ``theta0`` under the noise ``L``, its
        edges of one width (``tied``) or of a width each."""
        y = self._y
        s = self._data["s"]
        lo_y, hi_y = float(y.min()) - 1.0, float(y.max()) + 1.0
        tie = _tie(m, tied)
        lower = _free(np.concatenate([np.full(m + 1, lo_y), np.full(m, s.min()), np.zeros(m)]), tie)
        upper = _free(
            np.concatenate(
                [np.full(m + 1, hi_y), np.full(m, s.max()), np.full(m, self.max_edge_width_m)]
            ),
            tie,
        )

        def white(x):
            return linalg.solve_triangular(chol, x, lower=True)

        # min |L^-1 (y - mu(T x))|^2
        fit = optimize.least_squares(
            lambda x: white(y - self._mu_jac(tie @ x, m)[0]),
            np.clip(_free(theta0, tie), lower, upper),
            jac=lambda x: -white(self._mu_jac(tie @ x, m)[1] @ tie),
            bounds=(lower, upper),
            x_scale="jac",
            max_nfev=100,
        )
        z = fit.fun
        # log N(y; mu, C) = -|z|^2 / 2 - log det L - n log(2 pi) / 2
        loglik = -0.5 * z @ z - np.sum(np.log(np.diag(chol))) - 0.5 * y.size * np.log(2 * np.pi)
        return _Model.split(tie @ fit.x, loglik, tied)

    def _bic(self, model: _Model) -> float:
        """``-2 log L + p log n``, ``p = 2 m + 2`` (the levels, edges and one width; ``3 m +
        1`` with a width each); infinite for edges closer than ``min_segment_m`` or jumps
        under ``min_jump``."""
        m = model.edges.size
        if m and np.any(np.diff(model.edges) < self.min_segment_m):
            return np.inf
        if m and np.any(np.abs(np.diff(model.log_k)) < np.log1p(self.min_jump)):
            return np.inf
        p = 2 * m + 2 if model.tied else 3 * m + 1
        return -2.0 * model.loglik + p * np.log(self._y.size)

    def _select(self, starts: list[np.ndarray], chol: np.ndarray) -> tuple[list, _Model]:
        """Every candidate fitted from its start under the noise ``L``, and the one of least
        BIC (:meth:`_bic`)."""

        bic = self._bic
        # in order of the number of edges, stopped once `bic_patience` more edges in a row
        # have not improved the BIC (each fit costs Cholesky solves of n samples: the
        # models with many more edges than the path has are the dearest)
        fits: list[_Model] = []
        best, since = np.inf, 0
        for th in sorted(starts, key=lambda th: th.size):
            fits.append(self._fit_model(th, (th.size - 1) // 3, chol))
            value = bic(fits[-1])
            best, since = (value, 0) if value < best else (best, since + 1)
            if self.bic_patience and since >= self.bic_patience:
                break
        return fits, min(fits, key=bic)

    def _fit(self) -> None:
        d = self._data
        s, k = d["s"], d["k"]
        self._y = np.log(k)
        # var(log K_hat) = var / K_hat^2
        self._v = d["var"] / (k * k)
        self._lag = np.abs(d["t"][:, None] - d["t"][None, :])
        self._same = d["pass"][:, None] == d["pass"][None, :]
        # the smooth part's kernel: centres' distances squared, windows' variances l^2 / 12
        self._ds2 = (s[:, None] - s[None, :]) ** 2
        wv = d["win"] ** 2 / 12.0
        self._wsum = wv[:, None] + wv[None, :]
        step = float(np.median(np.diff(d["t"])))
        span = float(np.ptp(d["t"]))
        order = np.argsort(s, kind="stable")
        ys, ss = self._y[order], s[order]
        # the noise's start: the spread of neighbouring differences (MAD / 0.6745 / sqrt 2)
        diffs = np.diff(ys)
        sigma0 = max(float(np.median(np.abs(diffs - np.median(diffs)))) / 0.6745 / np.sqrt(2), 1e-3)
        # ell at most a tenth of the record: an error correlated over the whole of it is an
        # offset of every level, which the levels themselves are (the two would trade off)
        ell_max = max(span / 10.0, step)
        noise = np.log([sigma0, sigma0, min(5.0 * step, ell_max)])
        self._noise_bounds = [
            (np.log(1e-4), 0.0),
            (np.log(1e-4), 0.0),
            (np.log(step), np.log(ell_max)),
        ]
        noises = [noise]
        if self.smooth:
            # two candidates, and the BIC chooses: the patches alone (h = 0: the noise's three
            # parameters), and the patches on a smooth part that starts as large as the
            # samples' spread, its length scale in its range's middle (a smooth field: fewer
            # edges are selected under it). A single alternation does not leave the basin it
            # starts in: from a small h the patches make a staircase of a smooth field and
            # the REML keeps h small (at a negligible h its gradient vanishes)
            low, high = self.smooth_length_m
            spread = float(np.clip(np.std(ys), sigma0, 1.0))
            noises.append(np.concatenate([noise, np.log([spread, np.sqrt(low * high)])]))
            self._noise_bounds += [(np.log(1e-4), 0.0), (np.log(low), np.log(high))]
        weight = 1.0 / (self._v[order] + sigma0**2)
        starts = []
        for breaks in _partitions(ys, weight, ss, self.max_edges, self.min_segment_m):
            if breaks is None:
                continue
            bounds = [0, *breaks, ys.size]
            log_k0 = [
                np.average(ys[a:b], weights=weight[a:b])
                for a, b in zip(bounds[:-1], bounds[1:], strict=True)
            ]
            edges0 = [0.5 * (ss[b - 1] + ss[b]) for b in breaks]
            starts.append(np.array([*log_k0, *edges0, *[5e-4] * len(breaks)]))
        candidates = []
        for noise in noises:
            # alternate: the models under the noise, the noise's ML under the best model
            trial = starts
            for _ in range(2):
                fits, best = self._select(trial, self._cholesky(noise))
                noise = self._fit_noise(best, noise)
                trial = [f.theta for f in fits]
            chol = self._cholesky(noise)
            model = self._fit_model(best.theta, best.edges.size, chol)
            if model.edges.size > 1:
                # each edge its own width, from the shared one, where the BIC prefers it (the
                # selection ties them: from a shared start, an edge whose width no sample's
                # window resolves keeps the others', where its own would stall)
                free = self._fit_model(model.theta, model.edges.size, chol, tied=False)
                model = min(model, free, key=self._bic)
            # (h's two parameters count in the BIC's penalty like the model's)
            penalty = (noise.size - 3) * np.log(self._y.size)
            candidates.append((self._bic(model) + penalty, noise, chol, model))
        if self.smooth:
            # and the patches alone's edges on a smooth part that takes what they leave
            # (steps under min_jump, an edge's shape): its REML from as large as the white
            # scatter, the model refitted under it, its edges kept
            _, noise, _, model = candidates[0]
            low, high = self.smooth_length_m
            noise = self._fit_noise(
                model, np.concatenate([noise, np.log([sigma0, np.sqrt(low * high)])])
            )
            chol = self._cholesky(noise)
            model = self._fit_model(model.theta, model.edges.size, chol, tied=model.tied)
            candidates.append((self._bic(model) + 2 * np.log(self._y.size), noise, chol, model))
        _, self._noise, self._chol, self._model = min(candidates, key=lambda c: c[0])
        self._edge_posteriors()
        self._laplace()
        self._smooth_posterior()

    def _smooth_posterior(self) -> None:
        """``h``'s posterior mean and standard deviation on a grid over the samples' span
        (every ``lambda_min / 8``; :meth:`mean` and :meth:`field_draws` interpolate in it):
        ``E[h*] = k*^T C^-1 r``, ``var[h*] = sigma_h^2 - k*^T C^-1 k*``, ``r`` the residuals
        of the patches' fit, ``k*`` the covariance of ``h`` at a point with the samples'.

        ``h`` and the levels trade off (a smooth part of long length scale is an offset of
        them): given levels ``delta`` off their fit, ``h``'s mean moves by ``-k*^T C^-1 J
        delta`` (``J`` the levels' and widths' columns of the Jacobian), so a draw of the
        levels carries ``h`` with it and the field's spread is ``var[h*] + (j* - k*^T C^-1
        J) Sigma (j* - k*^T C^-1 J)^T`` (Rasmussen & Williams 2006, eq. 2.42), not the two
        spreads added."""
        first, last = self.span_m
        m = self._model.edges.size
        n_cols = self._laplace_parameters()[0].size
        if self._noise.size < 5:  # the patches alone were chosen (or smooth=False)
            self._h_grid = np.array([first, last])
            self._h_mean = np.zeros(2)
            self._h_std = np.zeros(2)
            self._h_shift = np.zeros((2, n_cols))
            return
        model, d = self._model, self._data
        step = self.smooth_length_m[0] / 8.0
        grid = np.linspace(first, last, max(int(np.ceil((last - first) / step)) + 1, 2))
        wv = d["win"] ** 2 / 12.0
        # a point (l = 0) against each sample's window
        k_star = self._smooth_cov(
            self._noise, (grid[:, None] - d["s"][None, :]) ** 2, np.broadcast_to(wv, (1, wv.size))
        )
        mu = self._mu_jac(model.theta, m)[0]
        jac = self._laplace_parameters()[1]
        alpha = linalg.cho_solve((self._chol, True), np.column_stack([self._y - mu, jac]))
        v = linalg.solve_triangular(self._chol, k_star.T, lower=True)
        prior = np.exp(2.0 * self._noise[3])
        self._h_grid = grid
        self._h_mean = k_star @ alpha[:, 0]
        self._h_std = np.sqrt(np.maximum(prior - np.sum(v * v, axis=0), 0.0))
        # d E[h*] / d delta = -k*^T C^-1 J  (grid, levels and widths)
        self._h_shift = -k_star @ alpha[:, 1:]

    def _smooth_at(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``h``'s posterior mean and standard deviation at ``s`` (m): held at the span's
        ends beyond it (the map does not extrapolate)."""
        return (
            np.interp(s, self._h_grid, self._h_mean),
            np.interp(s, self._h_grid, self._h_std),
        )

    def _edge_posteriors(self) -> None:
        """Each edge's posterior on a grid between its neighbours (the rest held, a flat
        prior, or the nearest of ``edge_hints_m`` between them), in turn; the edge moved to
        its posterior mean."""
        model, d, y = self._model, self._data, self._y
        s, win = d["s"], d["win"]
        k = np.exp(model.log_k)
        self._grids = []
        for j in range(model.edges.size):
            lo = model.edges[j - 1] if j else s.min()
            hi = model.edges[j + 1] if j + 1 < model.edges.size else s.max()
            cell = (hi - lo) / _GRID
            grid = lo + cell * (np.arange(_GRID) + 0.5)
            width = model.widths[j]
            rest = _field(model.log_k, model.edges, model.widths, s, win)
            rest = rest - (k[j + 1] - k[j]) * window_average(s - model.edges[j], width, win)
            trial = rest[:, None] + (k[j + 1] - k[j]) * window_average(
                s[:, None] - grid[None, :], width, win[:, None]
            )
            r = y[:, None] - np.log(np.maximum(trial, 1e-300))
            z = linalg.solve_triangular(self._chol, r, lower=True)
            # log p(b | rest, y) = -|L^-1 (y - mu(b))|^2 / 2 + const
            logp = -0.5 * np.sum(z * z, axis=0)
            inside = (self.edge_hints_m > lo) & (self.edge_hints_m < hi)
            if inside.any():
                # + log N(b; hint, sd^2) of the hint nearest the edge
                i = np.flatnonzero(inside)[
                    np.argmin(np.abs(self.edge_hints_m[inside] - model.edges[j]))
                ]
                logp = logp - 0.5 * ((grid - self.edge_hints_m[i]) / self.edge_hint_sd_m[i]) ** 2
            p = np.exp(logp - logp.max())
            p /= p.sum()
            mean = float(p @ grid)
            # var = E[(b - mean)^2], at least a grid cell's (uniform within it)
            std = float(np.sqrt(p @ (grid - mean) ** 2 + cell**2 / 12.0))
            model.edges[j] = mean
            self._grids.append((grid, np.cumsum(p), cell, std))

    def _laplace_parameters(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The model's free levels and widths (the edges have their grids): their values,
        the Jacobian of every sample's ``log Kbar`` in them, and the map from them to the
        widths (``widths = W x_w``)."""
        model = self._model
        m = model.edges.size
        tie = _tie(m, model.tied)
        cols = list(range(m + 1)) + list(range(2 * m + 1, tie.shape[1]))
        jac = (self._mu_jac(model.theta, m)[1] @ tie)[:, cols]
        return _free(model.theta, tie)[cols], jac, tie[2 * m + 1 :, 2 * m + 1 :]

    def _laplace(self) -> None:
        """The levels' and widths' Laplace posterior, and the band's draws."""
        model = self._model
        m = model.edges.size
        theta, jac, spread = self._laplace_parameters()
        jw = linalg.solve_triangular(self._chol, jac, lower=True)
        # Sigma = (J^T C^-1 J)^-1
        cov = np.linalg.pinv(jw.T @ jw)
        # the noise is estimated, not known: a multivariate t with nu = n_eff - p degrees of
        # freedom (p: :meth:`_bic`'s), n_eff = tr(C_e)^2 / tr(C_e^2) the samples' worth in
        # independent ones for a variance (Satterthwaite 1946, Biometrics Bull. 2:110: the
        # correlated error makes it fewer than n), C_e the noise's covariance alone (the
        # smooth part h is the field's, not the noise's). (The worth for a mean, mean(diag
        # C_e) 1^T C_e^-1 1, about half of it, left nu at 1 for 7 edges under an error
        # correlated over 1.3 s: a Cauchy band, wider than the stiffness on the arm's
        # pulsating_membrane seed 0, which turned mapped_ff to the online estimate there)
        noise_cov = sum(self._covariance_parts(self._noise[:3], self._matrices()))
        n_eff = float(np.trace(noise_cov) ** 2 / np.sum(noise_cov * noise_cov))
        self.dof = max(n_eff - (2 * m + 2 if model.tied else 3 * m + 1), 1.0)
        rng = np.random.default_rng(self.seed)
        draws = rng.multivariate_normal(np.zeros(theta.size), cov, size=self.draws, method="eigh")
        draws = theta + draws / np.sqrt(rng.chisquare(self.dof, self.draws) / self.dof)[:, None]
        # within the fit's bounds on the levels (the samples' range +- 1 in log): with few
        # degrees of freedom the t's tails reach past any stiffness
        lo_y, hi_y = float(self._y.min()) - 1.0, float(self._y.max()) + 1.0
        self._draw_log_k = np.clip(draws[:, : m + 1], lo_y, hi_y)
        self._draw_widths = np.clip(draws[:, m + 1 :] @ spread.T, 0.0, self.max_edge_width_m)
        edges = np.empty((self.draws, m))
        for j, (grid, cdf, cell, _) in enumerate(self._grids):
            # inverse-CDF draws from the grid, uniform within the cell
            idx = np.minimum(np.searchsorted(cdf, rng.random(self.draws)), grid.size - 1)
            edges[:, j] = grid[idx] + cell * (rng.random(self.draws) - 0.5)
        self._draw_edges = edges
        # h's standard normal a draw, and each draw's levels and widths off the fit's
        # (field_draws: h moves with them)
        self._draw_h = rng.standard_normal(self.draws)
        self._draw_delta = np.column_stack(
            [
                self._draw_log_k - model.log_k,
                np.clip(draws[:, m + 1 :], 0.0, self.max_edge_width_m) - theta[m + 1 :],
            ]
        )

    # -- the map -------------------------------------------------------------------------
    def mean(self, s_m) -> np.ndarray:
        """The map's stiffness at ``s_m`` (m), N/m: the field at the fitted levels and widths
        and the edges' posterior means."""
        s = _vector("s_m", s_m)
        model = self._model
        # K_map = Kbar(s) exp(E[h(s)])
        return _field(model.log_k, model.edges, model.widths, s, 0.0) * np.exp(
            self._smooth_at(s)[0]
        )

    def band(self, s_m, level: float = 0.95) -> tuple[np.ndarray, np.ndarray]:
        """The central ``level`` credible band of the stiffness at ``s_m`` (m): (low, high),
        N/m, quantiles over the posterior draws."""
        if not (0 < level < 1):
            raise ValueError(f"level={level!r}: must lie in (0, 1)")
        log_f = np.log(np.maximum(self.field_draws(s_m), 1e-300))
        tail = 0.5 * (1.0 - level)
        lo, hi = np.quantile(log_f, [tail, 1.0 - tail], axis=0)
        return np.exp(lo), np.exp(hi)

    def field_draws(self, s_m) -> np.ndarray:
        """The stiffness at ``s_m`` (m) under each posterior draw of the edges, levels and
        width, N/m, shape ``(draws, len(s_m))``: what :meth:`band` takes quantiles of, and
        what a posterior mean of any function of the stiffness averages over. (``h`` is drawn
        as its posterior mean plus its pointwise standard deviation times one normal number
        a draw: each point's marginal, not the joint posterior's wiggles between points.)"""
        s = _vector("s_m", s_m)
        k = np.exp(self._draw_log_k)
        field = np.repeat(k[:, :1], s.size, axis=1)
        for j in range(self._model.edges.size):
            u = smoothstep(
                s[None, :] - self._draw_edges[:, j : j + 1], self._draw_widths[:, j : j + 1]
            )
            field = field + (k[:, j + 1 : j + 2] - k[:, j : j + 1]) * u
        h_mean, h_std = self._smooth_at(s)
        # h given each draw's levels and widths: its mean moved by -k*^T C^-1 J delta
        shift = np.column_stack([np.interp(s, self._h_grid, a) for a in self._h_shift.T])
        h = h_mean[None, :] + (self._draw_delta @ shift.T) + h_std[None, :] * self._draw_h[:, None]
        return field * np.exp(h)

    def edges(self) -> tuple[Edge, ...]:
        """The edges along the path, in order."""
        model = self._model
        k = np.exp(model.log_k)
        return tuple(
            Edge(float(b), post[3], float(k[j]), float(k[j + 1]), float(model.widths[j]))
            for j, (b, post) in enumerate(zip(model.edges, self._grids, strict=True))
        )

    @property
    def levels_n_per_m(self) -> np.ndarray:
        """The stiffness of each piece along the path, N/m."""
        return np.exp(self._model.log_k)

    @property
    def edge_width_m(self) -> float:
        """The fitted width of the widest edge, m (0: all sharp, or no edge; each edge's own:
        :attr:`Edge.width_m`)."""
        return float(self._model.widths.max()) if self._model.widths.size else 0.0

    @property
    def noise(self) -> dict[str, float]:
        """The fitted noise of ``log K_hat``: ``sigma_0`` (white, beyond the estimator's
        variance), ``sigma_g`` and ``ell`` (the correlated error's size and correlation
        time, in ``time_s``'s units); when the map has a smooth part
        (:attr:`has_smooth_part`), also its size ``sigma_h`` (in log stiffness) and length
        scale ``lambda_m`` (m)."""
        names = ("sigma_0", "sigma_g", "ell", "sigma_h", "lambda_m")
        return dict(zip(names, np.exp(self._noise).tolist(), strict=False))

    @property
    def has_smooth_part(self) -> bool:
        """Whether the BIC chose the patches on a smooth part over the patches alone (always
        False with ``smooth=False``)."""
        return self._noise.size == 5


# -- metrics -----------------------------------------------------------------------------
def median_relative_error(stiffness_map: StiffnessMap, s_m, k_true_n_per_m) -> float:
    """Median over ``s_m`` (m) of ``|K_map / K - 1|`` against the true stiffness (N/m)."""
    s = _vector("s_m", s_m)
    k = _vector("k_true_n_per_m", k_true_n_per_m, s.size, positive=True)
    return float(np.median(np.abs(stiffness_map.mean(s) / k - 1.0)))


def edge_position_error_mm(stiffness_map: StiffnessMap, true_edges_m) -> float:
    """Mean distance (mm) from each true edge (m) to the map's edge matched to it, one to one
    (the assignment of least total distance, :func:`scipy.optimize.linear_sum_assignment`);
    infinite when the map has fewer edges than the truth. The map's extra edges are not
    counted here (compare ``len(map.edges())``)."""
    from scipy.optimize import linear_sum_assignment

    truth = _vector("true_edges_m", true_edges_m)
    found = np.array([e.position_m for e in stiffness_map.edges()])
    if truth.size == 0:
        return 0.0
    if found.size < truth.size:
        return float("inf")
    dist = np.abs(truth[:, None] - found[None, :])
    rows, cols = linear_sum_assignment(dist)
    return float(1e3 * dist[rows, cols].mean())


def calibration(stiffness_map: StiffnessMap, s_m, k_true_n_per_m, level: float = 0.95) -> float:
    """The fraction of the true stiffness (N/m) at ``s_m`` (m) inside the map's ``level``
    band (:meth:`StiffnessMap.band`)."""
    s = _vector("s_m", s_m)
    k = _vector("k_true_n_per_m", k_true_n_per_m, s.size, positive=True)
    lo, hi = stiffness_map.band(s, level)
    return float(np.mean((k >= lo) & (k <= hi)))
