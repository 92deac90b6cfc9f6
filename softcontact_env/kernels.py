"""The single reduced environment's step, compiled with numba: bit for bit the batched loop.

:meth:`softcontact_env.backends.reduced.ReducedBackend._step_compiled` hands one decision step of one
environment (N = 1, a command latency that covers the step) to :func:`reduced_step`: the
2nd-order robot and the contact law tick by tick, the sensor model, the control low-pass,
the admittance law, the probe band-pass, the step's bookkeeping, reward and observation, in
one call. Every operation is the one of the batched loop (``Backend._ticks`` and
``_finish_step``), in its rounding order:

* element-wise arithmetic is IEEE double, compiled without fast-math (no reassociation, no
  fused multiply-add), ``sqrt`` correctly rounded, ``rint`` half to even as numpy's;
* numpy's sums of fewer than 129 terms are reproduced term for term (:func:`pairwise_sum`,
  numpy's ``pairwise_sum``);
* the two FIR products go through BLAS as in the batched loop: numba's ``np.dot`` calls the
  ``dgemv`` / ``dgemm`` of scipy's BLAS on matrices of the same shapes (the low-pass windows
  padded to a multiple of 8 rows, as :meth:`~softcontact_env.physics.filters.StreamingFIR.run_block`
  does), which sum as numpy's OpenBLAS does. :func:`blas_agrees` checks this on the shapes in
  use before the compiled step is taken (else the plain-float step runs).

The kernels are cached on disk (``cache=True``): the first use on a machine compiles them
(about 10 s, see the README's performance section), later processes load them.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["reduced_step", "finish_step", "blas_agrees", "LAW_CODES"]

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


@njit(cache=True)
def reduced_step(
    # robot: height z (1,), m, and velocity z' (1,), m/s; Phi (2, 2), Gamma (2,)
    robot_z,
    robot_v,
    phi,
    gamma,
    # the step's plan, each (T,) (gains (T, Q))
    surface,
    surface_rate,
    probe,
    probe_rate,
    inertia,
    modulus,
    gains,
    probe_measured,
    noise,
    # tissue: law code, 1/(1-nu^2), tau (s), alpha (s/m), radii (m), depth terms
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
    # sensor: bias, noise std, resolution, saturation (N)
    sensor,
    # latency line (L,), its position, the references' slots are pos .. pos + T - 1 (mod L)
    line,
    line_pos,
    # control low-pass: ring (2 L_c,), position, reversed taps (L_c,)
    lp_ring,
    lp_pos,
    lp_h,
    # probe band-pass: history buffer (2, W), start, Toeplitz matrix (L_p - 1 + T, T)
    bp_x,
    bp_start,
    bp_H,
    # admittance: [error_prev, reference], gains [C K_P, C K_I dt, v_ff dt], max step (m)
    adm,
    adm_gains,
    max_step,
    # episode state: [time, steps, had_contact, last_contact, slide_start, first_contact,
    # error_integral]
    ep,
    # task: [F_d, dt, contact-loss timeout, step dt, slide delay, F_max, max steps,
    # overshoot tol, w_overshoot, w_action_rate, w_unsafe, settle]
    task,
    action,
    last_action,
    tick_offsets,
    lateral_end,
    obs_low,
    obs_high,
    # outputs: rows (9, T) F_true, F_wrist, K_tool, K_probe, d_tool, z, z', raw, low-passed;
    # band-passed (2, T); values (16,) as Backend._step_one's; flags (6,); observation (D,)
    rows,
    band,
    values,
    flags,
    obs,
):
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
    return finish_step(
        rows,
        surface[T - 1],
        probe_measured,
        noise,
        sensor,
        line,
        line_pos,
        lp_ring,
        lp_pos,
        lp_h,
        bp_x,
        bp_start,
        bp_H,
        adm,
        adm_gains,
        max_step,
        ep,
        task,
        action,
        last_action,
        tick_offsets,
        lateral_end,
        obs_low,
        obs_high,
        band,
        values,
        flags,
        obs,
    )


@njit(cache=True)
def reduced_step_rows(
    robot_z,
    robot_v,
    phi,
    gamma,
    surface,
    surface_rate,
    probe,
    probe_rate,
    inertia,
    modulus,
    gains,
    probe_measured,
    noise,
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
    sensor,
    line,
    line_pos,
    lp_ring,
    lp_pos,
    lp_h,
    bp_x,
    bp_start,
    bp_H,
    adm,
    adm_gains,
    max_step,
    ep,
    task,
    action,
    last_action,
    tick_offsets,
    lateral_end,
    obs_low,
    obs_high,
    rows,
    band,
    values,
    flags,
    obs,
):
    """:func:`reduced_step` of every row ``i`` of a batch of N >= 1 environments, one after
    the other: each row's arguments are row ``i`` of the batched ones (the robot's ``(N,)``,
    the plan's ``(N, T)`` and ``gains`` ``(N, T, Q)``, the depth terms ``(N, Q)``, the
    latency lines ``(N, L)``, the low-pass rings ``(N, 2 L_c)``, the band-pass history
    ``(2, N, W)`` (``bp_x[:, i]``), ``adm`` / ``adm_gains`` / ``ep`` / ``action`` /
    ``last_action`` / outputs with a leading N), the shared ones as in :func:`reduced_step`
    (the ring positions are the batch's: every row moves them alike). A row's numbers are
    those of a single environment's compiled step, bit for bit."""
    pos = (line_pos, lp_pos, bp_start)
    for i in range(robot_z.shape[0]):
        pos = reduced_step(
            robot_z[i : i + 1],
            robot_v[i : i + 1],
            phi,
            gamma,
            surface[i],
            surface_rate[i],
            probe[i],
            probe_rate[i],
            inertia[i],
            modulus[i],
            gains[i],
            probe_measured[i],
            noise[i],
            law,
            plane,
            tau,
            alpha,
            tool_radius,
            probe_radius,
            depths[i],
            scales[i],
            cuts[i],
            n_layers,
            c1,
            c2,
            sensor,
            line[i],
            line_pos,
            lp_ring[i],
            lp_pos,
            lp_h,
            bp_x[:, i, :],
            bp_start,
            bp_H,
            adm[i],
            adm_gains[i],
            max_step,
            ep[i],
            task,
            action[i],
            last_action[i],
            tick_offsets,
            lateral_end[i],
            obs_low,
            obs_high,
            rows[i],
            band[i],
            values[i],
            flags[i],
            obs[i],
        )
    return pos


@njit(cache=True)
def finish_step(
    rows,
    surface_end,
    probe_measured,
    noise,
    sensor,
    line,
    line_pos,
    lp_ring,
    lp_pos,
    lp_h,
    bp_x,
    bp_start,
    bp_H,
    adm,
    adm_gains,
    max_step,
    ep,
    task,
    action,
    last_action,
    tick_offsets,
    lateral_end,
    obs_low,
    obs_high,
    band,
    values,
    flags,
    obs,
):
    """The step after its ticks (``Backend._step_one`` from the sensor model on), for rows
    0-6 of ``rows`` filled by the ticks (see :func:`reduced_step` for the arguments; the
    latency line's slots of this step must have been read): the sensor model, the control
    low-pass, the admittance law, the probe band-pass, the bookkeeping, reward and
    observation. Returns the new positions of the latency line, the low-pass ring and the
    band-pass history."""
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
