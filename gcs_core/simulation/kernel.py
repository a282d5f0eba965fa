"""Compiled step loop of the batched simulator (numba ``@njit(cache=True, nogil=True)``).

:func:`advance` integrates the runs r0 … r1 − 1 of a batch over the steps ``k0 … k1 − 1`` of one
parameter segment, with that segment's discrete matrices; :func:`advance_batch` splits the runs
over the threads of :mod:`gcs_core.threads` (runs are independent and write only their own
rows, so the split is bit-identical to one call).  It is the exact arithmetic of the numpy
reference loop (:mod:`.reference`, ``simulate_batch(..., engine="numpy")``), written per run
with the same operation order, in float64:

1. delay line: u_d at k and k + 1 from a per-run ring buffer of the command u_c (linear
   interpolation for the fraction of a step);
2. ideal actuator only: rate / position limits and dead zone + backlash on u_d;
3. P block: x ← Φ x + G0 [u_d, δ, α_w, d]_k + G1 [u_d, ·, α_w, d]_{k+1} (FOH, exact
   discretisation; d the disturbance moment);
4. nozzle nonlinearity on the actuator state (rate limit, position stop, dead zone, backlash),
   fed back as the correction δ through the G1 (this step) and G0 (next step) columns;
5. sensors (θ_m, ω_m) + instrument biases + sensor faults (scale, additive, stuck);
   The P-block matrices (and the C block's, below) are those of the segment's first step
   interpolated linearly to those of its last step, updated every ``iopt[I_BLEND_EVERY]`` steps
   at the weight of the group's middle step (``segments.blend_weights``): the plant follows its
   data to second order within a segment;
6. C block with the gains of the step k + 1, ``gains[k + 1] = (KP, KI, KD, on)``: continuous
   (FOH) — the block's discrete matrices are linear in the gains (``simulator._c_units``),
   Φ = Φ0 + KI·Φ_I and G = on·G_on + KP·G_P + KD·G_D + KI·G_I, so they are combined per step
   from the segment's unit matrices, and u_c = Df·(KP·e + KI·ξ − KD·ω_m) + Cf·x_f with the filter
   chain's feedthrough Df and output row Cf — or sampled: at the ticks only, the difference equations of
   ``gcs_core.digital.DigitalController.step`` line for line (integrator with c = ``fopt[F_C_INT]``,
   Direct Form II transposed sections), with the coefficients of the tick (``dgain``, ``dsec``),
   the command held in between;
7. recording, maxima (and the largest |β − β_trim|), divergence check (every ``check_every``
   steps: a diverged run is stopped and kept at rest).

Option layout (``iopt`` int64, ``fopt`` float64) and per-run state layout (``sv`` float64,
``iv`` int64) are given by the ``I_*``, ``F_*``, ``S_*``, ``V_*`` constants below; the arrays
keep fixed dtypes and ranks so that one compiled specialisation serves every call (unused
inputs are passed as (1, 1) dummies).

The cache (``cache=True``) goes to ``__pycache__`` next to this file, or, when that is not
writable (read-only install), to numba's user cache directory; ``NUMBA_CACHE_DIR`` overrides
both.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .. import threads

# integer options (iopt)
I_HAS_ACT, I_HAS_RATE, I_SAMPLED, I_M_TICK, I_NONLINEAR, I_HAS_WIND, I_HAS_BIAS, I_ONLINE, \
    I_REC_EVERY, I_I_THETA, I_I_ALPHA, I_CHECK_EVERY, I_PAD, I_N_STEPS, I_FAULTS, \
    I_ADD_ATT, I_ADD_GYRO, I_SCALE_ATT, I_SCALE_GYRO, I_SCALE_FROM_ATT, I_SCALE_FROM_GYRO, \
    I_STUCK_ATT, I_STUCK_GYRO, I_HAS_DIST, I_HAS_TRIM, I_BLEND, I_BLEND_EVERY, N_IOPT = range(28)
# float options (fopt)
F_LIM, F_RATE_LIM, F_RATE_DT, F_BACKLASH, F_DEAD, F_THETA_DIV, F_TS, F_C_INT, N_FOPT = range(9)
# per-run float state (sv)
S_UC, S_BETA_ACT, S_BETA, S_BETA_BL, S_DELTA0, S_MAX_BETA, S_MAX_RATE, S_SAT, S_DIV_AT, \
    S_HELD_ATT, S_HELD_GYRO, S_MAX_DYN, N_SV = range(13)
# per-run integer state (iv)
V_DIVERGED, V_DIV_IDX, V_HELD_ATT, V_HELD_GYRO, N_IV = range(5)

IA = 0  # actuator position state (its rate is IA + 1)


@njit(cache=True)
def _blend_weight(k_rel, span, every):
    """Interpolation weight (0 … 1) of the group of ``every`` steps starting at step k_rel of a
    segment whose last step is ``span``: that of the group's middle step
    (``segments.blend_weights``)."""
    return min(k_rel + 0.5 * (every - 1), span) / span


@njit(cache=True)
def _clip(v, lo, hi):
    """np.clip semantics (min(max(v, lo), hi), NaN propagated)."""
    if v < lo:
        v = lo
    if v > hi:
        v = hi
    return v


@njit(cache=True)
def _wrap(i, L):
    """i mod L for −L ≤ i < 2L."""
    if i < 0:
        return i + L
    if i >= L:
        return i - L
    return i


@njit(cache=True)
def _nanmax(a, b):
    """np.maximum semantics: NaN if either is NaN."""
    if a != a or b > a or b != b:
        return b
    return a


@njit(cache=True)
def _nozzle(b, bl, dead, backlash):
    """Dead zone (half-width) then one backlash step; returns the new backlash output."""
    dz = max(abs(b) - dead, 0.0)
    if b < 0:
        dz = -dz
    elif b == 0:
        dz = 0.0 * dz
    return _clip(bl, dz - 0.5 * backlash, dz + 0.5 * backlash)


@njit(cache=True)
def _fault(val, k, r, add, has_add, sc, has_scale, scale_from, stuck_from, sv, iv, s_held, v_held):
    """Faulty reading at step k (FaultPlan.read): scale, additive, stuck."""
    if has_scale and k >= scale_from:
        val = val * (1.0 + sc[r])
    if has_add:
        val = val + add[r, k]
    if stuck_from >= 0 and k >= stuck_from:
        if iv[r, v_held] == 0:
            sv[r, s_held] = val
            iv[r, v_held] = 1
        val = sv[r, s_held]
    return val


@njit(cache=True)
def _advance_run(r, k0, k1, PhiT, G0T, G1T, Cm, dPhiT, dG0T, dG1T, dCm, cPhi, cU, cCn, dcPhi, dcU, dcCn, cxi,
                 dgain, dsec, dord, gains, theta_ref, t, alpha_w, dist, trim, n_d, f_d, sensor_bias, add_att, add_gyro,
                 sc_att, sc_gyro, iopt, fopt, x, xc, meas0, ring, sv, iv, r_theta, r_alpha, r_meas, r_cmd, r_noz):
    """Advance run ``r`` over the steps k0 … k1 − 1 (see :func:`advance` for the arguments)."""
    nx = x.shape[1]
    nc = xc.shape[1]
    L = ring.shape[1]
    G = PhiT.shape[0]
    n_aw = alpha_w.shape[0]
    n_ds = dist.shape[0]
    has_act = iopt[I_HAS_ACT] != 0
    has_rate = iopt[I_HAS_RATE] != 0
    sampled = iopt[I_SAMPLED] != 0
    m_tick = iopt[I_M_TICK]
    nonlinear = iopt[I_NONLINEAR] != 0
    has_wind = iopt[I_HAS_WIND] != 0
    has_dist = iopt[I_HAS_DIST] != 0
    has_trim = iopt[I_HAS_TRIM] != 0
    blend = iopt[I_BLEND] != 0 and k1 - k0 > 1
    span = k1 - k0 - 1
    every = max(iopt[I_BLEND_EVERY], 1)
    has_bias = iopt[I_HAS_BIAS] != 0
    online = iopt[I_ONLINE] != 0
    rec_every = iopt[I_REC_EVERY]
    i_theta = iopt[I_I_THETA]
    i_alpha = iopt[I_I_ALPHA]
    check_every = iopt[I_CHECK_EVERY]
    pad = iopt[I_PAD]
    n_steps = iopt[I_N_STEPS]
    faults = iopt[I_FAULTS] != 0
    has_add_a = iopt[I_ADD_ATT] != 0
    has_add_g = iopt[I_ADD_GYRO] != 0
    has_sc_a = iopt[I_SCALE_ATT] != 0
    has_sc_g = iopt[I_SCALE_GYRO] != 0
    sc_from_a = iopt[I_SCALE_FROM_ATT]
    sc_from_g = iopt[I_SCALE_FROM_GYRO]
    stuck_a = iopt[I_STUCK_ATT]
    stuck_g = iopt[I_STUCK_GYRO]
    lim = fopt[F_LIM]
    rate_lim = fopt[F_RATE_LIM]
    rate_dt = fopt[F_RATE_DT]
    backlash = fopt[F_BACKLASH]
    dead = fopt[F_DEAD]
    theta_div = fopt[F_THETA_DIV]
    Ts = fopt[F_TS]
    cT = fopt[F_C_INT] * Ts
    n_sec = dsec.shape[1]
    g = r if G > 1 else 0
    ra = r if n_aw > 1 else 0
    rd = r if n_ds > 1 else 0
    PT0 = PhiT[g]  # PT[j, i] = Φ[i, j]: column-wise products, summed over j in order
    DPT = dPhiT[g]
    PT = PT0.copy()  # the matrix of the current group of steps
    # input columns and sensor rows of the step (blended from those of the segment's first step)
    gb = np.empty((10, nx))
    ga = np.empty((10, nx))
    gd = np.zeros((10, nx))
    for i in range(nx):
        for m in range(4):
            ga[m, i] = G0T[g, m, i]
            ga[4 + m, i] = G1T[g, m, i]
            if blend:
                gd[m, i] = dG0T[g, m, i]
                gd[4 + m, i] = dG1T[g, m, i]
        ga[8, i] = Cm[g, 0, i]
        ga[9, i] = Cm[g, 1, i]
        if blend:
            gd[8, i] = dCm[g, 0, i]
            gd[9, i] = dCm[g, 1, i]
    for m in range(10):
        for i in range(nx):
            gb[m, i] = ga[m, i]
    g0u, g0d, g0w, g0t = gb[0], gb[1], gb[2], gb[3]
    g1u, g1d, g1w, g1t = gb[4], gb[5], gb[6], gb[7]
    c0, c1 = gb[8], gb[9]
    cPb = cPhi.copy()
    cUb = cU.copy()
    cCb = cCn.copy()
    acc = np.empty(nx)
    xv = x[r].copy()
    xn = np.empty(nx)
    xcv = xc[r].copy()
    xcn = np.empty(nc)
    m0a = meas0[r, 0]
    m0g = meas0[r, 1]
    u_c = sv[r, S_UC]
    beta_act = sv[r, S_BETA_ACT]
    beta = sv[r, S_BETA]
    beta_bl = sv[r, S_BETA_BL]
    delta0 = sv[r, S_DELTA0]
    max_beta = sv[r, S_MAX_BETA]
    max_rate = sv[r, S_MAX_RATE]
    max_dyn = sv[r, S_MAX_DYN]
    sat = sv[r, S_SAT]
    n0 = n_d[r]
    f0 = f_d[r]
    d1 = 0.0
    w = (pad + k0 + 1) % L  # counters instead of integer divisions in the step loop
    c_tick = k0 % m_tick  # after the increment at step k: (k + 1) mod m, m meaning 0
    c_rec = k0 % rec_every
    c_chk = k0 % check_every
    c_blend = 1  # steps to the next update of the interpolated matrices
    for k in range(k0, k1):
        c_blend -= 1
        if blend and c_blend == 0:
            c_blend = every
            wb = _blend_weight(k - k0, span, every)
            for j in range(nx):
                for i in range(nx):
                    PT[j, i] = PT0[j, i] + wb * DPT[j, i]
            for m in range(10):
                for i in range(nx):
                    gb[m, i] = ga[m, i] + wb * gd[m, i]
            if not sampled:
                for i in range(nc):
                    cCb[i] = cCn[i] + wb * dcCn[i]
                    for j in range(nc):
                        cPb[i, j] = cPhi[i, j] + wb * dcPhi[i, j]
                    for m in range(7):
                        cUb[m, i] = cU[m, i] + wb * dcU[m, i]
        # ---- delay line: u_d at k and k + 1 ----
        # logical buffer index i is stored at i % L; w = pad + k + 1 (this step's write)
        p0 = _wrap(w - 1 - n0, L)          # b0 = pad + k − n0
        p1 = _wrap(w - n0, L) if n0 >= 1 else p0  # b1 = min(b0 + 1, pad + k)
        if f0 != 0.0:
            ud0 = (1.0 - f0) * ring[r, p0] + f0 * ring[r, _wrap(p0 - 1, L)]
            ud1 = (1.0 - f0) * ring[r, p1] + f0 * ring[r, _wrap(p1 - 1, L)]
        else:
            ud0 = ring[r, p0]
            ud1 = ring[r, p1]
        if sampled:
            ud1 = ud0
        use_d0 = nonlinear and k > 0
        if not has_act:  # ideal actuator: the nonlinearity acts on u_d before the plant
            b_new = ud1
            if rate_dt < np.inf:
                b_new = _clip(b_new, beta_act - rate_dt, beta_act + rate_dt)
            b_new = _clip(b_new, -lim, lim)
            if abs(b_new) >= lim:
                sat += 1.0
            if nonlinear:
                beta_bl = _nozzle(b_new, beta_bl, dead, backlash)
                b_noz = beta_bl
            else:
                b_noz = b_new
            d1 = b_noz - ud1
            delta0 = (b_noz - ud0) if sampled else (beta - ud0)
            use_d0 = True
        # ---- P block ----
        aw0 = 0.0
        aw1 = 0.0
        if has_wind:
            aw0 = alpha_w[ra, k]
            aw1 = alpha_w[ra, k + 1]
        ds0 = 0.0
        ds1 = 0.0
        if has_dist:
            ds0 = dist[rd, k]
            ds1 = dist[rd, k + 1]
        for i in range(nx):
            acc[i] = 0.0
        for j in range(nx):
            xj = xv[j]
            for i in range(nx):
                acc[i] += xj * PT[j, i]
        for i in range(nx):
            v = acc[i] + ud0 * g0u[i] + ud1 * g1u[i]
            if has_wind:
                v += aw0 * g0w[i] + aw1 * g1w[i]
            if has_dist:
                v += ds0 * g0t[i] + ds1 * g1t[i]
            if use_d0:
                v += delta0 * g0d[i]
            xn[i] = v
        # ---- nonlinearity on the actuator output ----
        if has_act:
            b_lin = xn[IA]
            if has_rate:
                b_new = _clip(b_lin, beta_act - rate_dt, beta_act + rate_dt)
                b_new = _clip(b_new, -lim, lim)
                clamped = (b_new != b_lin) or (abs(xn[IA + 1]) > rate_lim)
            else:
                b_new = _clip(b_lin, -lim, lim)
                clamped = b_new != b_lin
            if clamped:
                at_lim = abs(b_new) >= lim
                if at_lim:
                    sat += 1.0
                if has_rate:
                    xn[IA + 1] = _clip(xn[IA + 1], -rate_lim, rate_lim)
                if at_lim and xn[IA + 1] * b_new > 0:
                    xn[IA + 1] = 0.0
                xn[IA] = b_new
            if nonlinear:
                beta_bl = _nozzle(b_new, beta_bl, dead, backlash)
                b_noz = beta_bl
            else:
                b_noz = b_new
            if clamped or nonlinear:
                d1 = b_noz - b_lin
                for i in range(nx):
                    xn[i] += d1 * g1d[i]
                delta0 = b_noz - b_new
        else:
            for i in range(nx):
                xn[i] += d1 * g1d[i]
        beta_act = b_new
        if online:
            max_beta = _nanmax(max_beta, abs(b_noz))
            max_rate = _nanmax(max_rate, abs(b_noz - beta))
            if has_trim:
                max_dyn = _nanmax(max_dyn, abs(b_noz - trim[0, k + 1]))
        beta = b_noz
        # ---- sensors, biases and faults ----
        m1a = 0.0
        m1g = 0.0
        for j in range(nx):
            m1a += xn[j] * c0[j]
            m1g += xn[j] * c1[j]
        if has_bias:
            m1a += sensor_bias[r, 0]
            m1g += sensor_bias[r, 1]
        if faults:
            m1a = _fault(m1a, k + 1, r, add_att, has_add_a, sc_att, has_sc_a, sc_from_a, stuck_a,
                         sv, iv, S_HELD_ATT, V_HELD_ATT)
            m1g = _fault(m1g, k + 1, r, add_gyro, has_add_g, sc_gyro, has_sc_g, sc_from_g, stuck_g,
                         sv, iv, S_HELD_GYRO, V_HELD_GYRO)
        # ---- controller (gains of step k + 1) ----
        tr0 = theta_ref[k]
        tr1 = theta_ref[k + 1]
        kp = gains[k + 1, 0]
        ki = gains[k + 1, 1]
        kd = gains[k + 1, 2]
        on = gains[k + 1, 3]
        if sampled:
            c_tick += 1
            if c_tick == m_tick:  # DigitalController.step, row jt
                c_tick = 0
                jt = (k + 1) // m_tick
                e1 = tr1 - m1a
                ei = e1 * dgain[jt, 3]
                s = xcv[0]
                v = dgain[jt, 0] * e1 + dgain[jt, 1] * (s + cT * ei) - dgain[jt, 2] * m1g
                xcv[0] = s + Ts * ei
                i1 = 1
                for q in range(n_sec):
                    yq = dsec[jt, q, 0] * v + xcv[i1]
                    if dord[q] == 2:
                        s1 = dsec[jt, q, 1] * v - dsec[jt, q, 3] * yq + xcv[i1 + 1]
                        xcv[i1 + 1] = dsec[jt, q, 2] * v - dsec[jt, q, 4] * yq
                        xcv[i1] = s1
                    else:
                        xcv[i1] = dsec[jt, q, 1] * v - dsec[jt, q, 3] * yq
                    i1 += dord[q]
                    v = yq
                u_c = v
        else:
            e0 = tr0 - m0a
            e1 = tr1 - m1a
            xi = xcv[0]
            xcn[0] = xi + on * (cxi[0] * e0 + cxi[1] * e1)
            for i in range(1, nc):
                s = 0.0
                for j in range(1, nc):
                    s += xcv[j] * cPb[i, j]
                xcn[i] = (((s + ki * xi * cUb[0, i]) + (kp * cUb[1, i] + ki * cUb[3, i]) * e0)
                          + (kp * cUb[2, i] + ki * cUb[4, i]) * e1) + kd * (cUb[5, i] * m0g + cUb[6, i] * m1g)
            dch = cCb[0]  # the chain's feedthrough Df: u_c = Df·(KI ξ + KP e − KD ω_m) + Cf·x_f
            s = dch * (ki * xcn[0])
            for j in range(nc):
                xcv[j] = xcn[j]
            for j in range(1, nc):
                s += xcv[j] * cCb[j]
            u_c = (s + dch * (kp * e1)) - dch * (kd * m1g)
            m0a = m1a
            m0g = m1g
        ring[r, w] = u_c
        # ---- record ----
        c_rec += 1
        if c_rec == rec_every:
            c_rec = 0
            ir = (k + 1) // rec_every
            r_theta[ir, r] = xn[i_theta]
            r_alpha[ir, r] = xn[i_alpha]
            r_meas[ir, r, 0] = m1a
            r_meas[ir, r, 1] = m1g
            r_cmd[ir, r] = u_c
            r_noz[ir, r] = b_noz
        # ---- divergence ----
        c_chk += 1
        if c_chk == check_every or k + 1 == n_steps:
            if c_chk == check_every:
                c_chk = 0
            bad = abs(xn[i_theta]) > theta_div
            for j in range(nx):
                if not np.isfinite(xn[j]):
                    bad = True
            if bad and iv[r, V_DIVERGED] == 0:
                iv[r, V_DIVERGED] = 1
                sv[r, S_DIV_AT] = t[k + 1]
                iv[r, V_DIV_IDX] = max((k + 1) // rec_every - 1, 0)
                ring[r, :] = 0.0
            if iv[r, V_DIVERGED] != 0:  # stopped, kept at rest (finite)
                xn[:] = 0.0
                xcv[:] = 0.0
                m0a = 0.0
                m0g = 0.0
                u_c = 0.0
                ring[r, w] = 0.0
                delta0 = 0.0
                beta_act = 0.0
                beta = 0.0
        for i in range(nx):
            xv[i] = xn[i]
        w += 1
        if w == L:
            w = 0
    x[r, :] = xv
    xc[r, :] = xcv
    meas0[r, 0] = m0a
    meas0[r, 1] = m0g
    sv[r, S_UC] = u_c
    sv[r, S_BETA_ACT] = beta_act
    sv[r, S_BETA] = beta
    sv[r, S_BETA_BL] = beta_bl
    sv[r, S_DELTA0] = delta0
    sv[r, S_MAX_BETA] = max_beta
    sv[r, S_MAX_RATE] = max_rate
    sv[r, S_MAX_DYN] = max_dyn
    sv[r, S_SAT] = sat


@njit(cache=True, nogil=True)
def advance(r0, r1, k0, k1, PhiT, G0T, G1T, Cm, dPhiT, dG0T, dG1T, dCm, cPhi, cU, cCn, dcPhi, dcU, dcCn, cxi,
            dgain, dsec, dord, gains, theta_ref, t, alpha_w, dist, trim, n_d, f_d, sensor_bias, add_att, add_gyro, sc_att,
            sc_gyro, iopt, fopt, x, xc, meas0, ring, sv, iv, r_theta, r_alpha, r_meas, r_cmd, r_noz):
    """Advance the runs r0 … r1 − 1 over the steps k0 … k1 − 1 (one parameter segment).

    Matrices (transposed): ``PhiT`` (G, nx, nx) = Φᵀ, ``G0T``/``G1T`` (G, 4, nx) rows for the
    inputs [u_d, δ, α_w, d], ``Cm`` (G, 2, nx) outputs [θ_m, ω_m]; G = 1 (shared by the runs) or
    n_runs (per run); ``dPhiT``, ``dG0T``, ``dG1T``, ``dCm`` their change from the segment's
    first to its last step (interpolated linearly when ``iopt[I_BLEND]``).  Controller unit
    matrices of the segment's first step (``simulator._c_units``): ``cPhi`` (nc, nc) = Φ0, ``cU``
    (7, nc) rows Φ_I[:, ξ], G0_P, G1_P, G0_I, G1_I (θref columns), G0_D, G1_D (ω_m columns), ``cCn``
    (nc,) the filter chain's feedthrough Df (entry 0) and output row Cf (entries 1 …), and ``dcPhi``, ``dcU``, ``dcCn`` their changes to the last step;
    ``cxi`` (2,) the ξ row of G0_on, G1_on (continuous controller only; dummies when sampled);
    ``dgain`` (n_ticks, 4) = (KP, KI, KD, on) and ``dsec`` (n_ticks, n_sections, 5) = (β0, β1, β2,
    α1, α2) of each tick of a sampled controller, ``dord`` (n_sections,) each section's order (its
    number of states, after the integrator's accumulator, in chain order; dummies when
    continuous);
    ``gains`` (n_steps + 1, 4) = (KP, KI, KD, on) per step.  Signals: ``theta_ref``, ``t``
    (n_steps + 1,); ``alpha_w`` and ``dist`` (1 or n_runs, n_steps + 1); ``trim`` (1, n_steps + 1)
    the trim nozzle [rad].  Delay: ``n_d`` (n_runs,) whole steps, ``f_d`` (n_runs,) fraction.
    Biases ``sensor_bias`` (n_runs, 2); faults ``add_*`` (n_runs, n_steps + 1), ``sc_*`` (n_runs,).
    State (updated in place): ``x`` (n_runs, nx), ``xc`` (n_runs, nc), ``meas0`` (n_runs, 2),
    ``ring`` (n_runs, L) command ring buffer, ``sv``, ``iv``; records (n_rec, n_runs) (``r_meas``
    (n_rec, n_runs, 2)).
    """
    for r in range(r0, r1):
        _advance_run(r, k0, k1, PhiT, G0T, G1T, Cm, dPhiT, dG0T, dG1T, dCm, cPhi, cU, cCn, dcPhi, dcU, dcCn, cxi,
                     dgain, dsec, dord, gains, theta_ref, t, alpha_w, dist, trim, n_d, f_d, sensor_bias, add_att, add_gyro,
                     sc_att, sc_gyro, iopt, fopt, x, xc, meas0, ring, sv, iv, r_theta, r_alpha, r_meas, r_cmd, r_noz)


#: a batch is split over the threads in parts of at least this many runs (so 8 runs use two)
MIN_RUNS_PER_THREAD = 4


def advance_batch(n_runs, k0, k1, *args):
    """:func:`advance` over the runs 0 … n_runs − 1 (``args``: from ``PhiT`` on), split over the
    threads by :func:`gcs_core.threads.split` (a batch too small to split runs in this thread)."""
    if n_runs < 2 * MIN_RUNS_PER_THREAD:
        advance(0, n_runs, k0, k1, *args)
        return
    threads.split(n_runs, lambda r0, r1: advance(r0, r1, k0, k1, *args), MIN_RUNS_PER_THREAD)
