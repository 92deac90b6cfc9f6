"""The batched RLS tick compiled with numba: bit for bit :class:`baselines.estimators.rls._RLSBase`'s
numpy update over a batch of independent estimators (one call per tick instead of about 20
numpy calls).

Every operation is the numpy update's, in its rounding order: IEEE double arithmetic compiled
without fast-math (no reassociation, no fused multiply-add), each two-term ``einsum``
``a_0 b_0 + a_1 b_1``. The forgetting law's ``tanh`` is not here: numba compiles it to libm's,
which differs from numpy's SIMD ``tanh`` in the last bit on about 30 % of arguments
(``python -m leaderboard.timing`` prints ``tanh_libm_mismatch``), so
:class:`baselines.estimators.RowBatch` calls ``np.tanh`` between the two kernels. Tested
against the numpy update in ``tests/leaderboard/test_batched_eval.py``. Cached on disk (``cache=True``).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from softcontact_env.kernels import pairwise_sum

__all__ = [
    "rls_gain_tick",
    "rls_adaptive_cov",
    "rls_exp_cov",
    "rls_tanh_argument",
    "rls_adaptive_finish",
    "rls_exp_finish",
    "as_state",
    "lockin_ticks",
]


@njit(cache=True)
def rls_gain_tick(delta, force, d_prev, f_prev, theta, P, e2, p_bar, e_out, d_s, f_s):
    """One tick's regressor and measurement update for every row, in place: ``theta``,
    ``e2``, ``d_prev``, ``f_prev``; ``p_bar`` and the a-priori residual ``e_out``
    (normalised) written."""
    for r in range(delta.shape[0]):
        # phi_k = [d_k, d_{k-1}] / d_s ;  y_k = (F_k + F_{k-1}) / F_s
        phi0 = delta[r] / d_s
        phi1 = d_prev[r] / d_s
        y = (force[r] + f_prev[r]) / f_s
        d_prev[r] = delta[r]
        f_prev[r] = force[r]
        # e_k = y_k - phi_k theta_k
        e = y - (phi0 * theta[r, 0] + phi1 * theta[r, 1])
        # P phi^T
        pp0 = P[r, 0, 0] * phi0 + P[r, 0, 1] * phi1
        pp1 = P[r, 1, 0] * phi0 + P[r, 1, 1] * phi1
        denom = 1.0 + (phi0 * pp0 + phi1 * pp1)
        # P_bar = P - P phi^T phi P / (1 + phi P phi^T)
        p_bar[r, 0, 0] = P[r, 0, 0] - pp0 * pp0 / denom
        p_bar[r, 0, 1] = P[r, 0, 1] - pp0 * pp1 / denom
        p_bar[r, 1, 0] = P[r, 1, 0] - pp1 * pp0 / denom
        p_bar[r, 1, 1] = P[r, 1, 1] - pp1 * pp1 / denom
        # theta_{k+1} = theta_k + P_bar phi^T e_k
        g0 = p_bar[r, 0, 0] * phi0 + p_bar[r, 0, 1] * phi1
        g1 = p_bar[r, 1, 0] * phi0 + p_bar[r, 1, 1] * phi1
        theta[r, 0] = theta[r, 0] + g0 * e
        theta[r, 1] = theta[r, 1] + g1 * e
        e2[r] = 0.99 * e2[r] + 0.01 * e * e
        e_out[r] = e


@njit(cache=True)
def rls_adaptive_cov(mu, p_bar, gj, P):
    """``P_{k+1} = mu_k P_bar_{k+1} + g J`` for every row (``gj`` = ``g J``), in place."""
    for r in range(mu.shape[0]):
        for i in range(2):
            for j in range(2):
                P[r, i, j] = mu[r] * p_bar[r, i, j] + gj[i, j]


@njit(cache=True)
def rls_exp_cov(p_bar, lam, p_max, P):
    """``P_{k+1} = P_bar_{k+1} / lambda`` with its trace capped at ``p_max``, in place."""
    for r in range(p_bar.shape[0]):
        a00 = p_bar[r, 0, 0] / lam
        a01 = p_bar[r, 0, 1] / lam
        a10 = p_bar[r, 1, 0] / lam
        a11 = p_bar[r, 1, 1] / lam
        trace = a00 + a11
        # np.maximum(trace, 1e-300), np.minimum(1, p_max / .): a NaN propagates
        t = trace if (trace >= 1e-300 or trace != trace) else 1e-300
        q = p_max / t
        scale = q if (q != q or q < 1.0) else 1.0
        P[r, 0, 0] = a00 * scale
        P[r, 0, 1] = a01 * scale
        P[r, 1, 0] = a10 * scale
        P[r, 1, 1] = a11 * scale


@njit(cache=True)
def rls_tanh_argument(e, f_s, e0, out):
    """``|e_k| F_s / e0`` for every row (the forgetting law's argument, N / N), into ``out``."""
    for r in range(e.shape[0]):
        out[r] = abs(e[r]) * f_s / e0


@njit(cache=True)
def _clip(x, lo, hi):
    # np.clip(x, lo, hi) = minimum(maximum(x, lo), hi): a NaN stays NaN
    if x != x:
        return x
    y = lo if x < lo else x
    return hi if y > hi else y


@njit(cache=True)
def rls_adaptive_finish(t, lo, hi, p_bar, gj, P, e, f_s, error, mu, worst):
    """The rest of an adaptive-forgetting tick for every row, in place, from ``t`` =
    ``tanh(|e| F_s / e0)`` (numpy's): ``mu = clip(t, lo, hi)``, ``P = mu P_bar + g J``, the
    error ``e F_s`` (N) and the step's largest ``|error|`` so far (``worst``; a NaN never
    counts, as in Python's ``max``)."""
    for r in range(t.shape[0]):
        m = _clip(t[r], lo, hi)
        mu[r] = m
        for i in range(2):
            for j in range(2):
                P[r, i, j] = m * p_bar[r, i, j] + gj[i, j]
        err = e[r] * f_s
        error[r] = err
        a = abs(err)
        if a > worst[r]:
            worst[r] = a


@njit(cache=True)
def rls_exp_finish(p_bar, lam, p_max, P, e, f_s, error, worst):
    """The rest of an exponential-forgetting tick for every row, in place: :func:`rls_exp_cov`,
    the error ``e F_s`` (N) and the step's largest ``|error|`` so far (``worst``)."""
    rls_exp_cov(p_bar, lam, p_max, P)
    for r in range(e.shape[0]):
        err = e[r] * f_s
        error[r] = err
        a = abs(err)
        if a > worst[r]:
            worst[r] = a


def as_state(est) -> None:
    """Make the batched estimator's running arrays contiguous, writable float64 (the kernels
    update them in place)."""
    for key in ("_theta", "P", "_d_prev", "_f_prev", "_e2"):
        setattr(est, key, np.array(getattr(est, key), dtype=float, order="C", copy=True))


@njit(cache=True)
def lockin_ticks(
    d,
    f,
    ring_d,
    ring_f,
    pos,
    n_updates,
    n,
    p,
    proj,
    x,
    has_gate,
    gate2,
    max_gate,
    floor2,
    level,
    starved,
    clean,
    gated,
    error,
    worst,
):
    """:meth:`baselines.estimators.LockInEstimator.update` on each tick of a step, for every
    row of a batch whose samples are all finite: ``d``, ``f`` (rows, ticks), m and N; the
    doubled rings ``ring_d``, ``ring_f`` (rows, 2 n) and the row state (``level``,
    ``starved``, ``clean``, ``gated``, ``error``) in place, each row's largest ``|error|``
    into ``worst``; returns the ring's position and the update count. The residual fit of
    the latest period uses ``proj`` (K, p) and ``x`` (p, K) as ``_rowdot`` does: each
    ``sum_l a_l m_kl`` as the element-wise products summed in numpy's pairwise order
    (:func:`softcontact_env.kernels.pairwise_sum`, p <= 128)."""
    rows, ticks = d.shape
    kk = proj.shape[0]
    prod = np.empty(p)
    coef = np.empty(kk)
    terms = np.empty(kk)
    sq = np.empty(p)
    alpha = 1.0 / n
    for t in range(ticks):
        for r in range(rows):
            ring_d[r, pos] = d[r, t]
            ring_d[r, pos + n] = d[r, t]
            ring_f[r, pos] = f[r, t]
            ring_f[r, pos + n] = f[r, t]
        end = pos + n + 1
        pos = (pos + 1) % n
        n_updates += 1
        for r in range(rows):
            if n_updates >= p:
                start = end - p
                # the [cos, sin, 1, tau] fit's coefficients: seg @ proj.T
                for j in range(kk):
                    for m in range(p):
                        prod[m] = ring_f[r, start + m] * proj[j, m]
                    coef[j] = pairwise_sum(prod, p)
                # residual power of the latest period: mean((seg - coef @ x.T)^2)
                for m in range(p):
                    for j in range(kk):
                        terms[j] = coef[j] * x[m, j]
                    res = ring_f[r, start + m] - pairwise_sum(terms, kk)
                    sq[m] = res * res
                power = pairwise_sum(sq, p) / p
                error[r] = np.sqrt(power)
                if has_gate:
                    g = power > gate2 * level[r]
                    starved[r] = 0 if clean[r] >= p else starved[r] + 1
                    stuck = g and starved[r] > max_gate
                    gated[r] = g and not stuck
                    # the clean level follows slowly (one window), never below the floor
                    lv = level[r] if gated[r] else (1 - alpha) * level[r] + alpha * power
                    if stuck:
                        lv = power
                    # np.maximum (a NaN propagates)
                    level[r] = lv if (lv >= floor2 or lv != lv) else floor2
                clean[r] = 0 if gated[r] else min(clean[r] + 1, n)
            else:
                clean[r] = min(clean[r] + 1, n)
            a = abs(error[r])
            if a > worst[r]:
                worst[r] = a
    return pos, n_updates
