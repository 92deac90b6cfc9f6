"""The reduced robot's decision step, compiled: bit for bit the batched loop.

:func:`reduced_step` runs one environment's step (row ``i`` of the bundles of
:mod:`softcontact_env.kernels.args`): the 2nd-order robot and the contact law tick by tick,
then :func:`finish_step`: the sensor model, the control low-pass, the admittance law, the
probe band-pass, the step's bookkeeping, reward and observation, in one call.
:func:`reduced_step_rows` runs every row, one after the other. The PyBullet arm, whose ticks
are its own PyBullet calls, runs :func:`finish_step` after them.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from softcontact_env.kernels.args import StepConsts, StepRows
from softcontact_env.kernels.law import (
    _law,
    _modulus_at,
    _npmax,
    _npmin,
    _pymax,
    _pymin,
    pairwise_sum,
)

__all__ = ["reduced_step", "reduced_step_rows", "finish_step", "blas_agrees"]


@njit(cache=True)
def reduced_step(consts, rows, i, line_pos, lp_pos, bp_start):
    """The step of environment ``i`` (row ``i`` of the
    :class:`~softcontact_env.kernels.args.StepRows` ``rows``; the run's
    :class:`~softcontact_env.kernels.args.StepConsts` ``consts``; or plain tuples of their
    fields, see :func:`reduced_step_rows`) from the positions of the latency line, the
    low-pass ring and the band-pass history: the ticks (robot and contact) into
    ``rows.rows[i]``, then :func:`finish_step`, whose new positions it returns."""
    c, s = StepConsts(*consts), StepRows(*rows)
    robot_z, robot_v = s.z[i : i + 1], s.v[i : i + 1]
    phi, gamma = c.phi, c.gamma
    surface, surface_rate, probe, probe_rate = (
        s.surface[i], s.surface_rate[i], s.probe[i], s.probe_rate[i],
    )  # fmt: skip
    inertia, modulus, gains = s.inertia[i], s.modulus[i], s.gains[i]
    law, plane, tau, alpha = c.law, c.plane, c.tau, c.alpha
    tool_radius, probe_radius, n_layers, c1, c2 = (
        c.tool_radius, c.probe_radius, c.n_layers, c.c1, c.c2,
    )  # fmt: skip
    depths, scales, cuts = s.depths[i], s.scales[i], s.cuts[i]
    line, rows = s.line[i], s.rows[i]
    T = surface.size
    L = line.size
    # -- the ticks: robot and contact --------------------------------------------------
    p00, p01, p10, p11 = phi[0, 0], phi[0, 1], phi[1, 0], phi[1, 1]
    g0, g1 = gamma[0], gamma[1]
    z, v = robot_z[0], robot_v[0]
    has_gains = gains.shape[1] > 0
    sphere = law != 0
    for k in range(T):
        # the reference computed `latency` ticks ago reaches the robot now
        u = line[(line_pos + k) % L]
        # [z, z']_{k+1} = Phi [z, z']_k + Gamma z_ref
        z, v = p00 * z + p01 * v + g0 * u, p10 * z + p11 * v + g1 * u
        # d_t = z_s - z ;  d_p = d_t + p
        d_tool = surface[k] - z
        d_probe = d_tool + probe[k]
        r_tool = surface_rate[k] - v
        r_probe = probe_rate[k] - v
        if has_gains:
            e, de = _modulus_at(
                sphere,
                modulus[k],
                gains[k],
                depths,
                scales,
                cuts,
                n_layers,
                c1,
                c2,
                d_tool,
                tool_radius,
            )
            f_t, k_t = _law(law, plane, tau, alpha, d_tool, r_tool, tool_radius, e, de, True)
            e, de = _modulus_at(
                sphere,
                modulus[k],
                gains[k],
                depths,
                scales,
                cuts,
                n_layers,
                c1,
                c2,
                d_probe,
                probe_radius,
            )
            f_p, k_p = _law(law, plane, tau, alpha, d_probe, r_probe, probe_radius, e, de, True)
        else:
            e = modulus[k]
            f_t, k_t = _law(law, plane, tau, alpha, d_tool, r_tool, tool_radius, e, 0.0, False)
            f_p, k_p = _law(law, plane, tau, alpha, d_probe, r_probe, probe_radius, e, 0.0, False)
        f = f_t + f_p
        rows[0, k] = f
        # the wrist feels the contact forces plus m_p p''
        rows[1, k] = f + inertia[k]
        rows[2, k] = k_t
        rows[3, k] = k_p
        rows[4, k] = d_tool
        rows[5, k] = z
        rows[6, k] = v
    robot_z[0], robot_v[0] = z, v
    return finish_step(c, s, i, line_pos, lp_pos, bp_start)


@njit(cache=True)
def reduced_step_rows(consts, rows, line_pos, lp_pos, bp_start):
    """:func:`reduced_step` of every row of a batch of N >= 1 environments, one after the
    other, from the same positions (the ring positions are the batch's: every row moves them
    alike); returns the new ones. A row's numbers are those of a single environment's
    compiled step, bit for bit.

    ``consts`` and ``rows`` are the bundles :class:`~softcontact_env.kernels.args.StepConsts`
    and :class:`~softcontact_env.kernels.args.StepRows`, or plain tuples of their fields in
    their order (``tuple(bundle)``): numba types a plain tuple in a call from Python faster
    than a NamedTuple (about 3 us a call, some 3 % of the step of one environment)."""
    c, s = StepConsts(*consts), StepRows(*rows)
    pos = (line_pos, lp_pos, bp_start)
    for i in range(s.z.shape[0]):
        pos = reduced_step(c, s, i, line_pos, lp_pos, bp_start)
    return pos


@njit(cache=True)
def finish_step(consts, rows, i, line_pos, lp_pos, bp_start):
    """The step of row ``i`` after its ticks (``Backend._step_one`` from the sensor model
    on), for rows 0-6 of ``s.rows[i]`` filled by the ticks (the latency line's slots of this
    step must have been read): the sensor model, the control low-pass, the admittance law,
    the probe band-pass, the bookkeeping, reward and observation, on the bundles
    :class:`~softcontact_env.kernels.args.StepConsts` ``consts`` and
    :class:`~softcontact_env.kernels.args.StepRows` ``rows`` (or plain tuples of their
    fields, see :func:`reduced_step_rows`), and the positions of the latency line, the
    low-pass ring and the band-pass history (every row moves them alike). Returns their new
    values."""
    c, s = StepConsts(*consts), StepRows(*rows)
    rows, band, values, flags, obs = s.rows[i], s.band[i], s.values[i], s.flags[i], s.obs[i]
    surface_end = s.surface[i][rows.shape[1] - 1]
    probe_measured, noise = s.probe_measured[i], s.noise[i]
    line, lp_ring, bp_x = s.line[i], s.lp_ring[i], s.bp_x[:, i, :]
    adm, adm_gains, ep = s.adm[i], s.adm_gains[i], s.ep[i]
    action, last_action, lateral_end = s.action[i], s.last_action[i], s.lateral_end[i]
    sensor, lp_h, bp_H, max_step, task = c.sensor, c.lp_h, c.bp_H, c.max_step, c.task
    tick_offsets, obs_low, obs_high = c.tick_offsets, c.obs_low, c.obs_high
    T = rows.shape[1]
    L = line.size
    # -- sensor: F_meas = sat(q(F + b + sigma n)) ----------------------------------------
    bias, std, res, sat = sensor[0], sensor[1], sensor[2], sensor[3]
    for k in range(T):
        fm = rows[1, k] + (bias + std * noise[k])
        if res != 0.0:
            fm = np.rint(fm / res) * res
        if sat != 0.0:
            fm = _npmin(_npmax(fm, -sat), sat)
        rows[7, k] = fm
    # -- control low-pass: y[t] = seq[t : t + L] . h, the windows padded to 8k rows ----------
    Lc = lp_h.size
    p = lp_pos
    seq = np.empty(Lc - 1 + T)
    for j in range(Lc - 1):
        seq[j] = lp_ring[p + 2 + j]
    for k in range(T):
        seq[Lc - 1 + k] = rows[7, k]
    padded = -(-T // 8) * 8
    win = np.empty((padded, Lc))
    for r in range(padded):
        for j in range(Lc):
            # the padding rows read the first sample, as run_block's zero indices do
            win[r, j] = seq[r + j] if r < T else seq[0]
    y = np.dot(win, lp_h)
    for k in range(T):
        rows[8, k] = y[k]
    # the ring holds the last L samples at positions p + 1 .. p + T (mod L), twice
    keep = T if T < Lc else Lc
    for k in range(T - keep, T):
        q = (p + 1 + k) % Lc
        lp_ring[q] = rows[7, k]
        lp_ring[q + Lc] = rows[7, k]
    lp_pos = (p + T) % Lc
    # -- admittance law: e_k = F_d - F_k, dz = v_ff dt - C K_P (e_k - e_k-1) - C K_I dt e_k -
    fd = task[0]
    ckp, ckidt, ffdt = adm_gains[0], adm_gains[1], adm_gains[2]
    e_prev, zr = adm[0], adm[1]
    for k in range(T):
        e = fd - rows[8, k]
        zr = zr + _pymin(_pymax(ffdt - ckp * (e - e_prev) - ckidt * e, -max_step), max_step)
        line[(line_pos + k) % L] = zr
        e_prev = e
    adm[0], adm[1] = e_prev, zr
    line_pos = (line_pos + T) % L
    # -- probe band-pass: [history | block] @ H for the probe shaft and the raw force ------
    Lp1 = bp_H.shape[0] - T
    a = bp_start
    if a + Lp1 + T > bp_x.shape[1]:
        # out of room: move the history back to the front
        for c in range(2):
            for j in range(Lp1):
                bp_x[c, j] = bp_x[c, a + j]
        a = 0
    for k in range(T):
        bp_x[0, a + Lp1 + k] = probe_measured[k]
        bp_x[1, a + Lp1 + k] = rows[7, k]
    band[:, :] = np.dot(np.ascontiguousarray(bp_x[:, a : a + Lp1 + T]), bp_H)
    bp_start = a + T
    # -- the step's bookkeeping (Backend._finish_step) -------------------------------------
    dt = task[1]
    t0 = ep[0]
    t_end = t0 + tick_offsets[T - 1]
    ep[0] = t_end
    ep[1] += 1.0
    tmp = np.empty(T)
    for k in range(T):
        tmp[k] = fd - rows[8, k]
    # error integral of the measured (low-passed) force, N s
    ep[6] = ep[6] + pairwise_sum(tmp, T) * dt
    prev_had = ep[2] != 0.0
    had = prev_had
    last = ep[3] if prev_had else -np.inf
    lost = False
    first_time = np.nan
    timeout = task[2]
    finite = True
    over = False
    for k in range(T):
        tk = t0 + tick_offsets[k]
        f = rows[0, k]
        if f > 0.0:
            last = _pymax(last, tk)
            had = True
            if first_time != first_time:
                first_time = tk
        if had and tk - last > timeout:
            lost = True
        if not (math.isfinite(f) and math.isfinite(rows[5, k])):
            finite = False
        if f > task[5]:
            over = True
    if not prev_had and first_time == first_time:
        ep[5] = first_time
        # the slide starts on the first decision boundary after contact + slide_delay
        step_dt = task[3]
        start = float(math.ceil((first_time + task[4]) / step_dt - 1e-9)) * step_dt
        ep[4] = _pymax(start, t_end)
    ep[2] = 1.0 if had else 0.0
    ep[3] = last if math.isfinite(last) else 0.0
    unsafe = over or lost or not finite
    truncated = (not unsafe) and ep[1] >= task[6]
    # reward: -mean s min(d^2, 1), d = (F_d - F) / F_d; -w_o mean max(0, F - F_d - tol) / F_d;
    # -w_a mean (a - a_prev)^2; -(w_u + steps left) if unsafe (a non-finite force: 10 F_max)
    t_c = ep[5]
    t_s = t_c + (task[11] - 0.5 * dt)
    over_terms = np.empty(T)
    for k in range(T):
        f = rows[0, k]
        fr = f if math.isfinite(f) else task[5] * 10
        d = (fd - fr) / fd
        tk = t0 + tick_offsets[k]
        tmp[k] = _pymin(d * d, 1.0) if (tk < t_c or tk >= t_s) else 0.0
        over_terms[k] = _pymax(fr - fd - task[7], 0.0)
    m = action.size
    da = np.empty(m)
    for i in range(m):
        da[i] = (action[i] - last_action[i]) * (action[i] - last_action[i])
    left = task[6] - ep[1]
    tracking = -(pairwise_sum(tmp, T) / T)
    overshoot = -task[8] * (pairwise_sum(over_terms, T) / T) / fd
    rate = -task[9] * (pairwise_sum(da, m) / m)
    unsafe_term = -(task[10] + left) * (1.0 if unsafe else 0.0)
    reward = 0.0 + tracking
    reward = reward + overshoot
    reward = reward + rate
    reward = reward + unsafe_term
    # -- info values and observation ---------------------------------------------------------
    values[0] = rows[7, T - 1]
    values[1] = rows[8, T - 1]
    values[2] = rows[0, T - 1]
    values[3] = fd
    values[4] = rows[2, T - 1]
    values[5] = rows[3, T - 1]
    values[6] = surface_end
    values[7] = rows[4, T - 1]
    values[8] = rows[5, T - 1]
    values[9] = lateral_end
    values[10] = t_end
    values[11] = reward
    values[12] = tracking
    values[13] = overshoot
    values[14] = rate
    values[15] = unsafe_term
    flags[0] = unsafe
    flags[1] = truncated
    flags[2] = rows[0, T - 1] > 0
    flags[3] = over
    flags[4] = lost
    flags[5] = not finite
    for i in range(m):
        last_action[i] = action[i]
    # [F_lp, F_d - F_lp, integral, F_raw, z', last action, probe displacement, probe force],
    # non-finite entries 0, clipped into the Box, float32
    f_lp = rows[8, T - 1]
    o = np.empty(obs.size)
    o[0] = f_lp
    o[1] = fd - f_lp
    o[2] = ep[6]
    o[3] = rows[7, T - 1]
    o[4] = rows[6, T - 1]
    for i in range(m):
        o[5 + i] = action[i]
    for k in range(T):
        o[5 + m + k] = band[0, k]
        o[5 + m + T + k] = band[1, k]
    for i in range(obs.size):
        x = o[i] if math.isfinite(o[i]) else 0.0
        obs[i] = np.float32(_npmin(_npmax(x, obs_low[i]), obs_high[i]))
    return line_pos, lp_pos, bp_start


def blas_agrees(lp_rows: int, lp_taps: np.ndarray, bp_H: np.ndarray, seed: int = 0) -> bool:
    """Whether numba's ``np.dot`` (scipy's BLAS) gives numpy's bits for the two FIR products
    of :func:`reduced_step` at these shapes and the arm's resolved-rate product, on random inputs (a kernel that sums in another
    order differs in the last bits of nearly every element)."""
    rng = np.random.default_rng(seed)
    w = rng.standard_normal((lp_rows, lp_taps.size))
    x = rng.standard_normal((2, bp_H.shape[0]))
    # and the arm's resolved-rate product (14, 4) @ (4,) (:func:`resolved_rate`)
    rr, dx = rng.standard_normal((14, 4)), rng.standard_normal(4)
    return bool(
        np.array_equal(_dot(w, lp_taps), w @ lp_taps)
        and np.array_equal(_dot2(x, bp_H), x @ bp_H)
        and np.array_equal(_dot(rr, dx), rr @ dx)
    )


@njit(cache=True)
def _dot(a, b):
    return np.dot(a, b)


@njit(cache=True)
def _dot2(a, b):
    return np.dot(a, b)
