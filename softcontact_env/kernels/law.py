"""The contact law in floats, compiled: what the compiled steps' ticks evaluate.

:func:`_law` and :func:`_modulus_at` are ``Tissue.law`` and ``Tissue.modulus_at`` in the same
operations (so the same bits as numpy's batched ``Tissue.force``); :func:`pairwise_sum` is
numpy's ``np.sum`` of up to 128 terms, term for term; the ``_py*`` / ``_np*`` helpers are
Python's and numpy's min and max (NaN handling included).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["LAW_CODES", "pairwise_sum"]

#: contact law name -> the kernels' code
LAW_CODES = {"linear": 0, "hertz": 1, "hunt_crossley": 2}


@njit(cache=True, inline="always")
def _pymin(a, b):
    # Python's min(a, b): the first unless the second is smaller
    return b if b < a else a


@njit(cache=True, inline="always")
def _pymax(a, b):
    # Python's max(a, b): the first unless the second is larger
    return b if b > a else a


@njit(cache=True, inline="always")
def _npmin(a, b):
    # np.minimum: a NaN in either propagates
    return a if (a <= b or a != a) else b


@njit(cache=True, inline="always")
def _npmax(a, b):
    # np.maximum: a NaN in either propagates
    return a if (a >= b or a != a) else b


@njit(cache=True)
def pairwise_sum(x, n):
    """numpy's ``np.sum`` of ``x[:n]`` (n <= 128): fewer than 8 terms left to right, else 8
    interleaved partial sums combined pairwise, then the tail."""
    if n < 8:
        total = 0.0
        for i in range(n):
            total += x[i]
        return total
    r0, r1, r2, r3 = x[0], x[1], x[2], x[3]
    r4, r5, r6, r7 = x[4], x[5], x[6], x[7]
    end = n - n % 8
    for i in range(8, end, 8):
        r0 += x[i]
        r1 += x[i + 1]
        r2 += x[i + 2]
        r3 += x[i + 3]
        r4 += x[i + 4]
        r5 += x[i + 5]
        r6 += x[i + 6]
        r7 += x[i + 7]
    total = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    for i in range(end, n):
        total += x[i]
    return total


@njit(cache=True)
def _law(law, plane, tau, alpha, depth, rate, radius, e, de, has_de):
    """``Tissue.law`` in floats: ``(F, dF/dd)``, N and N/m (see there for the equations)."""
    if law == 0:
        # K = 2 a E / (1 - nu^2);  F = K (d + tau d')
        coef = 2.0 * plane * radius
        k = coef * e
        arm = depth + tau * rate
        f = k * arm
        dfdd = k + coef * de * arm if has_de else k
        active = _pymin(depth, f) > 0.0
    else:
        # Hertz: F_h = 4 sqrt(a) E d^1.5 / (3 (1 - nu^2))
        c = 4.0 / 3.0 * math.sqrt(radius) * plane
        d = _pymax(depth, 0.0)
        sd = math.sqrt(d)
        f = c * e * d * sd
        dfdd = 1.5 * c * e * sd
        if has_de:
            dfdd = dfdd + c * de * d * sd
        if law == 2:
            # F = F_h (1 + 1.5 alpha d')
            damp = 1.0 + 1.5 * alpha * rate
            f = f * damp
            dfdd = dfdd * damp
        active = (depth > 0.0) and (f > 0.0)
    if active:
        return f, dfdd
    return 0.0, 0.0


@njit(cache=True)
def _modulus_at(sphere, modulus, gains, depths, scales, cuts, nl, c1, c2, depth, radius):
    """``Tissue.modulus_at`` in floats: ``E_eff`` (Pa) and ``dE_eff/dd`` (Pa/m), ``E_eff``
    bounded by the softest and the stiffest modulus present (``E_s`` and every ``E_q``)."""
    d = depth if depth > 0.0 else 0.0
    a2 = radius * d
    a = math.sqrt(a2) if sphere else radius
    inv_s = 1.0 / modulus
    prev, cum = inv_s, 0.0
    r1, r2 = 1.0 / c1, 1.0 / c2
    # the terms, summed in numpy's order (Tissue._effective's sum: pairwise from 8 on)
    wv = np.empty(gains.size)
    wx = np.empty(gains.size)
    e_lo, e_hi = modulus, modulus
    for q in range(gains.size):
        gain, h, scale, cut = gains[q], depths[q], scales[q], cuts[q]
        if nl > 1 and q < nl:
            # layers in sequence: E_q = E_s + sum_{j <= q} dE_j
            cum = gain if q == 0 else cum + gain
            e_q = modulus + cum
            after = 1.0 / e_q
            step = after - prev
            prev = after
        else:  # one layer, or nodules: against the surface, E_q = E_s + dE_q
            e_q = modulus + gain
            step = 1.0 / e_q - inv_s
        # the bounds of E_eff: the softest and the stiffest modulus present
        e_lo = _pymin(e_lo, e_q)
        e_hi = _pymax(e_hi, e_q)
        # V = u / (1 + u), u = chi / c1 + (chi / c2)^2
        chi = a / h
        lin, sq = chi * r1, chi * r2
        pw = sq * sq
        u = lin + pw
        den = 1.0 / (1.0 + u)
        v = u * den
        if not sphere:
            wv[q] = step * (v * scale / (1.0 + cut * a * a))
            continue
        xv = (lin + 2.0 * pw) * den * den
        w = step * scale
        if cut != 0.0:
            # G = 1 / (1 + kappa a^2 / rho^2)
            g = 1.0 / (1.0 + cut * a2)
            w = w * g
            xv = xv - 2.0 * v * (1.0 - g)
        wv[q] = w * v
        wx[q] = w * xv
    s_wv = pairwise_sum(wv, gains.size)
    if s_wv == 0.0:  # no term acts: E_s itself (see Tissue._effective)
        e = modulus
    else:
        # 1 / E_eff = 1 / E_s + sum dS_q s_q G_q V_q
        inv = 1.0 / modulus + s_wv
        # E_min <= E_eff <= E_max  <=>  1 / E_max <= 1 / E_eff <= 1 / E_min; where the bound
        # binds, E_eff is the bound and dE_eff/dd = 0
        if inv < 1.0 / e_hi:
            return e_hi, 0.0
        if inv > 1.0 / e_lo:
            return e_lo, 0.0
        e = 1.0 / inv
    if not sphere:
        return e, 0.0
    return e, -e * e * pairwise_sum(wx, gains.size) / (2.0 * (d if d > 1e-300 else 1e-300))
