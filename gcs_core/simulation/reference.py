"""The reference step loop of the batched simulator, in numpy, vectorised over the runs.

The oracle of the compiled kernel (``kernel.py``): the same step, the same float64 arithmetic in
the same order, written as whole-batch numpy expressions instead of a loop over runs
(``tests/core/test_simulation_kernel.py`` compares them feature by feature to 1e-12).  It is
what ``simulate_batch(..., engine="numpy")`` runs; nothing else uses it, because it is one to
two orders of magnitude slower.
"""

from __future__ import annotations

import numpy as np

from .segments import blend_weights

__all__ = ["reference_loop", "dead_zone", "backlash_step"]

#: The clip ufunc itself (``np.clip`` adds ~3 µs of Python wrapping per call in the step loop).
_clip = getattr(np, "_core", np.core).umath.clip if hasattr(np, "_core") else np.clip


def dead_zone(x, width):
    """Dead zone of half-width ``width``: 0 inside, x ∓ width outside."""
    return np.sign(x) * np.maximum(np.abs(x) - width, 0.0)


def backlash_step(y_prev, x, width):
    """One step of a backlash (play) of total ``width``: the output moves only when the input
    pushes it, staying within ±width/2 of the input."""
    return np.clip(y_prev, x - 0.5 * width, x + 0.5 * width)


def _limits(b, b_prev, rate_dt, lim):
    """Rate limit (|Δβ| ≤ rate_dt per step) then position limit ±lim; (β, at the limit)."""
    if rate_dt < np.inf:
        b = np.clip(b, b_prev - rate_dt, b_prev + rate_dt)
    b = np.clip(b, -lim, lim)
    return b, np.abs(b) >= lim


def reference_loop(loop) -> tuple:
    """Run the step loop of a :class:`~gcs_core.simulation.simulator.StepLoop` (every run at once)
    and fill its record arrays.  Returns (max_beta, max_rate, max_dyn, sat_steps, diverged,
    diverged_at, div_idx), each (n_runs,), as the compiled ``simulator._kernel_loop`` does."""
    o = loop.opts
    seg_of_step, n_steps, t, theta_ref, alpha_w = (loop.seg_of_step, loop.n_steps, loop.t, loop.theta_ref,
                                                   loop.alpha_w)
    gains, dist, trim, ctrl = loop.gains, loop.dist, loop.trim, loop.digital
    if loop.controller is not None:
        cu, cu_last = loop.controller
        h0, h1 = cu.xi
    faults, sensor_bias, n_d, f_d, pad = loop.faults, loop.sensor_bias, loop.n_d, loop.f_d, loop.pad
    progress = loop.progress
    r_theta, r_alpha, r_meas, r_cmd, r_noz = loop.rec
    has_act, has_rate, sampled, m_tick = o["has_act"], o["has_rate"], o["sampled"], o["m_tick"]
    nonlinear_out, online, rec_every, check_every = o["nonlinear"], o["online"], o["rec_every"], o["check_every"]
    i_theta, i_alpha, lim, rate_lim, rate_dt = o["i_theta"], o["i_alpha"], o["lim"], o["rate_lim"], o["rate_dt"]
    backlash, dead, theta_div = o["backlash"], o["dead"], o["theta_div"]
    ia = 0  # actuator position state
    n_runs = n_d.size
    rr = np.arange(n_runs)
    same_delay = bool(np.all(n_d == n_d[0]) and np.all(f_d == f_d[0]))
    rec_idx = np.arange(0, n_steps + 1, rec_every)
    n_rec = rec_idx.size
    has_bias = bool(np.any(sensor_bias))
    fault_active = faults.active
    Ubuf = np.zeros((n_steps + 1 + pad, n_runs))  # command history u_c, read back n_d steps
    x = np.zeros((n_runs, loop.nx))
    xc = loop.xc.copy()
    meas0 = np.zeros((n_runs, 2))  # [θ_m, ω_m] reading at k
    u_c = loop.u_c.copy()
    Ubuf[pad] = u_c
    beta_act = np.zeros(n_runs)
    beta = np.zeros(n_runs)
    beta_bl = np.zeros(n_runs)  # backlash output memory
    delta0 = np.zeros(n_runs)
    max_beta = np.zeros(n_runs)
    max_rate = np.zeros(n_runs)
    max_dyn = np.zeros(n_runs)
    sat_steps = np.zeros(n_runs)
    diverged = np.zeros(n_runs, dtype=bool)
    diverged_at = np.full(n_runs, np.nan)
    div_idx = np.full(n_runs, -1)
    nl_prev = False
    next_rec = 1

    def _nozzle(b):
        nonlocal beta_bl
        if not nonlinear_out:
            return b
        beta_bl = backlash_step(beta_bl, dead_zone(b, dead), backlash)
        return beta_bl

    cur = -1
    with np.errstate(over="ignore", invalid="ignore"):
        for k in range(n_steps):
            j = seg_of_step[k]
            if j != cur:
                cur = j
                first, last = loop.segment_blocks(j)
                k_first = k
                span = int(np.count_nonzero(seg_of_step == j)) - 1
                batched = not loop.shared
                if loop.progress is not None:
                    progress(k / n_steps)
            # the segment's matrices at this step: first step's interpolated to the last step's
            wb = float(blend_weights(k - k_first, span, loop.blend_every[j]))
            Phi = first.Phi + wb * (last.Phi - first.Phi)
            G0 = first.G0 + wb * (last.G0 - first.G0)
            G1 = first.G1 + wb * (last.G1 - first.G1)
            Cm = first.C[:, :2] + wb * (last.C[:, :2] - first.C[:, :2])
            if batched:
                PhiT = np.swapaxes(Phi, 1, 2)
                g_ud0, g_ud1, g_d0, g_d1 = G0[:, :, 0], G1[:, :, 0], G0[:, :, 1], G1[:, :, 1]
                g_w0, g_w1, g_t0, g_t1 = G0[:, :, 2], G1[:, :, 2], G0[:, :, 3], G1[:, :, 3]
                CmT = np.swapaxes(Cm, 1, 2)
            else:
                PhiT = Phi[0].T
                g_ud0, g_ud1, g_d0, g_d1 = G0[0, :, 0], G1[0, :, 0], G0[0, :, 1], G1[0, :, 1]
                g_w0, g_w1, g_t0, g_t1 = G0[0, :, 2], G1[0, :, 2], G0[0, :, 3], G1[0, :, 3]
                CmT = Cm[0].T
            if not sampled:
                fPhiT = (cu.Phi0[j] + wb * (cu_last.Phi0[j] - cu.Phi0[j]))[1:, 1:].T  # chain block (ξ decoupled)
                uI, uP0, uP1, uI0, uI1, uD0, uD1 = (row[1:] for row in cu.U[j] + wb * (cu_last.U[j] - cu.U[j]))
                Cn = cu.Cn[j] + wb * (cu_last.Cn[j] - cu.Cn[j])
                dch, Cf = Cn[0], Cn[1:]  # the chain's feedthrough and output row
            # delay line: u_d at k and k+1
            if same_delay:
                n0, f0 = int(n_d[0]), float(f_d[0])
                b0 = pad + k - n0
                b1 = min(b0 + 1, pad + k)
                if f0:
                    ud0 = (1 - f0) * Ubuf[b0] + f0 * Ubuf[b0 - 1]
                    ud1 = (1 - f0) * Ubuf[b1] + f0 * Ubuf[b1 - 1]
                else:
                    ud0 = Ubuf[b0]
                    ud1 = Ubuf[b1]
            else:
                b0 = pad + k - n_d
                b1 = np.minimum(b0 + 1, pad + k)
                ud0 = (1 - f_d) * Ubuf[b0, rr] + f_d * Ubuf[b0 - 1, rr]
                ud1 = (1 - f_d) * Ubuf[b1, rr] + f_d * Ubuf[b1 - 1, rr]
            if sampled:
                ud1 = ud0  # ZOH command: G0 + G1 is the ZOH input matrix
            if not has_act:  # ideal actuator: the nonlinearity acts on u_d before the plant
                b_new, at_lim = _limits(ud1, beta_act, rate_dt, lim)
                b_noz = _nozzle(b_new)
                d1 = b_noz - ud1
                delta0 = (b_noz - ud0) if sampled else (beta - ud0)  # ZOH: β held over the step
                sat_steps += at_lim
                nl_prev = True
            # ---- P block ----
            if batched:
                x = np.einsum("ri,rij->rj", x, PhiT) + ud0[:, None] * g_ud0 + ud1[:, None] * g_ud1
            else:
                x = x @ PhiT + ud0[:, None] * g_ud0 + ud1[:, None] * g_ud1
            if alpha_w is not None:
                x += alpha_w[:, k, None] * g_w0 + alpha_w[:, k + 1, None] * g_w1
            if dist is not None:
                x += dist[:, k, None] * g_t0 + dist[:, k + 1, None] * g_t1
            if nl_prev:
                x += delta0[:, None] * g_d0
            # ---- nonlinearity on the actuator output ----
            if has_act:
                b_lin = x[:, ia].copy()  # the linear prediction, kept for the plant correction
                if has_rate:
                    b_new = _clip(b_lin, beta_act - rate_dt, beta_act + rate_dt)
                    _clip(b_new, -lim, lim, out=b_new)
                    clamped = bool((b_new != b_lin).any()) or bool(np.abs(x[:, ia + 1]).max() > rate_lim)
                else:
                    b_new = _clip(b_lin, -lim, lim)
                    clamped = bool((b_new != b_lin).any())
                if clamped:
                    at_lim = np.abs(b_new) >= lim
                    sat_steps += at_lim
                    if has_rate:
                        np.clip(x[:, ia + 1], -rate_lim, rate_lim, out=x[:, ia + 1])
                    push = at_lim & (x[:, ia + 1] * b_new > 0)
                    x[push, ia + 1] = 0.0
                    x[:, ia] = b_new
                b_noz = _nozzle(b_new)
                nl_prev = nonlinear_out
                if clamped or nonlinear_out:
                    d1 = b_noz - b_lin
                    x += d1[:, None] * g_d1
                    delta0 = b_noz - b_new
            else:
                x += d1[:, None] * g_d1
            beta_act = b_new
            if online:
                np.maximum(max_beta, np.abs(b_noz), out=max_beta)
                np.maximum(max_rate, np.abs(b_noz - beta), out=max_rate)
                if trim is not None:
                    np.maximum(max_dyn, np.abs(b_noz - trim[0, k + 1]), out=max_dyn)
            beta = b_noz
            # ---- sensors and faults ----
            if batched:
                meas1 = np.einsum("ri,rij->rj", x, CmT)
            else:
                meas1 = x @ CmT
            if has_bias:
                meas1 += sensor_bias
            if fault_active:
                meas1[:, 0] = faults.read(k + 1, "attitude", meas1[:, 0])
                meas1[:, 1] = faults.read(k + 1, "rate_gyro", meas1[:, 1])
            # ---- controller (sampled: gcs_core.digital at the tick; continuous: gains of step
            # k + 1 and the unit matrices of simulator._c_units) ----
            kp, ki, kd, on = gains[k + 1]
            if sampled:
                if (k + 1) % m_tick == 0:
                    u_k = np.stack([np.full(n_runs, theta_ref[k + 1]), meas1[:, 0], meas1[:, 1]], axis=1)
                    xc, u_c = ctrl.step(xc, u_k, (k + 1) // m_tick)
            else:
                e0 = theta_ref[k] - meas0[:, 0]
                e1 = theta_ref[k + 1] - meas1[:, 0]
                xi = xc[:, 0].copy()
                xf = ((((xc[:, 1:] @ fPhiT + (ki * xi)[:, None] * uI) + e0[:, None] * (kp * uP0 + ki * uI0))
                       + e1[:, None] * (kp * uP1 + ki * uI1)) + kd * (meas0[:, 1, None] * uD0 + meas1[:, 1, None] * uD1))
                xc[:, 0] = xi + on * (h0 * e0 + h1 * e1)
                xc[:, 1:] = xf
                u_c = ((dch * (ki * xc[:, 0]) + xc[:, 1:] @ Cf) + dch * (kp * e1)) - dch * (kd * meas1[:, 1])
                meas0 = meas1
            Ubuf[pad + k + 1] = u_c
            # ---- record ----
            if next_rec < n_rec and rec_idx[next_rec] == k + 1:
                i = next_rec
                r_theta[i] = x[:, i_theta]
                r_alpha[i] = x[:, i_alpha]
                r_meas[i] = meas1
                r_cmd[i] = u_c
                r_noz[i] = b_noz
                next_rec += 1
            # ---- divergence ----
            if (k + 1) % check_every == 0 or k + 1 == n_steps:
                th = x[:, i_theta]
                bad = ~np.isfinite(x).all(axis=1) | (np.abs(th) > theta_div)
                new = bad & ~diverged
                if new.any():
                    diverged |= new
                    diverged_at[new] = t[k + 1]
                    div_idx[new] = max(next_rec - 2, 0)
                    Ubuf[:, new] = 0.0
                if diverged.any():  # stop the diverged runs (kept at rest, finite)
                    x[diverged] = 0.0
                    xc[diverged] = 0.0
                    meas0[diverged] = 0.0
                    u_c = np.where(diverged, 0.0, u_c)
                    Ubuf[pad + k + 1, diverged] = 0.0
                    delta0 = np.where(diverged, 0.0, delta0)
                    beta_act = np.where(diverged, 0.0, beta_act)
                    beta = np.where(diverged, 0.0, beta)
    return max_beta, max_rate, max_dyn, sat_steps, diverged, diverged_at, div_idx
