"""The plant kernels: one 0.5 ms sample of the reduced-order model (sim_plant_model.md).

``plant_step`` advances one sample of a ``PlantState`` (sim_plant.state): valve delay line
-> 4 actuator sub-steps per edge (explicit Euler, the note's order, factors h/tau used
literally) -> reservoir -> wake (Euler-Maruyama) -> taps -> tube FIR -> electronic noise.
It applies the commands in ``latch`` and writes the 16 recorded Cp into ``cp`` and the
diagnostics (``layout.D_*``) into ``diag``. Single-input mode keeps one actuator state for
the four edges (the fast path); multiple-input mode keeps four.

Noise: 10 xorshift64* words per sample, 4 normal draws each (see ``rng``), always in the
same order whatever the mode or the bistable switch: word 0 = wake (a_r, a_i, x_b, drift),
word 1 = (y_w, common tap noise, 2 unused), words 2-5 = tap noises s1..s16, words 6-9 =
electronic noise s1..s16.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from sim_plant import layout as L
from sim_plant._jit import keep_alive, plant_jit, plant_jit_inline
from sim_plant.rng import LANE_MASK, XORSHIFT_MULTIPLIER, xorshift_next
from sim_plant.state import PlantState

TINY_STATE = 1e-300
"""An actuator state smaller than this in magnitude is set to exactly 0 after each sample.

After a valve closes its states decay geometrically towards 0 and would otherwise pass
through the subnormal range (below 2.2e-308), where every floating-point operation costs
about a hundred cycles (a valves-OFF stretch ticked at 16 us instead of 0.5 us). Below
1e-300 they add nothing to any output at double precision, so results are unchanged; the
same rule holds in every runner (batch, open loop, the loop paced or not), unlike a
flush-to-zero CPU mode, which would also change the law kernel's arithmetic.
"""
_S16 = np.uint64(16)
_S32 = np.uint64(32)
_S48 = np.uint64(48)


@plant_jit_inline
def _floored(value: float) -> float:
    """``value``, or exactly 0 when it is below ``TINY_STATE`` in magnitude (no subnormals; NaN stays)."""
    return 0.0 if abs(value) < TINY_STATE else value


@plant_jit_inline
def _actuator_edge(
    pf: NDArray[np.float64], xf: NDArray[np.float64], base: int, b: float, p0: float, nsub: int
) -> float:
    """Advance one edge's actuator over ``nsub`` sub-steps; return sum of x p_l over them."""
    i = xf[base + L.E_I]
    x = xf[base + L.E_X]
    pl = xf[base + L.E_PL]
    v = xf[base + L.E_V]
    xi = xf[base + L.E_XI]
    q = xf[base + L.E_Q]
    dl = xf[base + L.E_DEL]
    u = xf[base + L.E_U]
    ud = xf[base + L.E_UD]
    k_c = pf[L.P_K_C]
    k_cc = pf[L.P_K_CC]
    x_on = pf[L.P_X_ON]
    inv_span = pf[L.P_INV_X_SPAN]
    k_x = pf[L.P_K_X]
    k_xc = pf[L.P_K_XC]
    k_r = pf[L.P_K_R]
    rho_v = pf[L.P_RHO_V]
    v_ref = pf[L.P_V_REF]
    k_j = pf[L.P_K_J]
    va2 = pf[L.P_VA2]
    inv_vbr2 = pf[L.P_INV_VBR2]
    k_front = pf[L.P_K_FRONT]
    k_det = pf[L.P_K_DET]
    q_thr = pf[L.P_Q_THR]
    k_q = pf[L.P_K_Q]
    k_qr = pf[L.P_K_QR]
    inv_u2 = pf[L.P_INV_U2]
    w_qs = pf[L.P_W_QS]
    k_del = pf[L.P_K_DEL]
    k_u = pf[L.P_K_U]
    k_ud = pf[L.P_K_UD]
    h = pf[L.P_H]
    qsum = 0.0
    if (
        b == 0.0
        and i == 0.0
        and x == 0.0
        and v == 0.0
        and xi == 0.0
        and q == 1.0
        and dl == 0.0
        and u == 0.0
        and ud == 0.0
        and x_on >= 0.0
        and q_thr >= 0.0
    ):
        # Valve closed and everything at rest: every update below leaves its state exactly
        # as it is except the line pressure, so only that is computed (bit-identical).
        for _ in range(nsub):
            pl += k_r * ((p0 - pl) - 0.0)
            if pl < 0.0:
                pl = 0.0
        xf[base + L.E_PL] = pl
        return 0.0
    for _ in range(nsub):
        if b > i:
            i += k_c * (b - i)
        else:
            i += k_cc * (b - i)
        xt = (i - x_on) * inv_span
        if xt < 0.0:
            xt = 0.0
        elif xt > 1.0:
            xt = 1.0
        if xt > x:
            x += k_x * (xt - x)
        else:
            x += k_xc * (xt - x)
        pl += k_r * ((p0 - pl) - rho_v * x * pl)
        if pl < 0.0:
            pl = 0.0
        if x == 0.0:
            v += k_j * (0.0 - v)
        else:
            v += k_j * (v_ref * x * math.sqrt(pl) - v)
        v2 = v * v
        vb = v2 * inv_vbr2
        a_star = v2 / ((v2 + va2) * (1.0 + vb * vb))
        if xi < a_star:
            xi = min(xi + k_front * v, a_star)
        else:
            xi -= k_det * (xi - a_star)
        if x > q_thr:
            q -= k_q * q
        else:
            q += k_qr * (1.0 - q)
        f = v2 * inv_u2 * (xi * xi * xi) * (w_qs + (1.0 - w_qs) * q)
        dl += k_del * (f - dl)
        ud += k_u * (f - u) - k_ud * ud
        u += h * ud
        qsum += x * pl
    i = _floored(i)
    x = _floored(x)
    v = _floored(v)
    xi = _floored(xi)
    dl = _floored(dl)
    u = _floored(u)
    ud = _floored(ud)
    xf[base + L.E_I] = i
    xf[base + L.E_X] = x
    xf[base + L.E_PL] = pl
    xf[base + L.E_V] = v
    xf[base + L.E_XI] = xi
    xf[base + L.E_Q] = q
    xf[base + L.E_DEL] = dl
    xf[base + L.E_U] = u
    xf[base + L.E_UD] = ud
    return qsum


@plant_jit_inline
def _draw(table: NDArray[np.float64], word: np.uint64, lane: int) -> float:
    """Normal draw of one 16-bit lane of an output word."""
    return float(table[(word >> np.uint64(16 * lane)) & LANE_MASK])


@plant_jit_inline
def advance(
    pf: NDArray[np.float64],
    shapes: NDArray[np.float64],
    table: NDArray[np.float64],
    xf: NDArray[np.float64],
    xi: NDArray[np.int64],
    rng: NDArray[np.uint64],
    u: NDArray[np.uint8],
    y: NDArray[np.float64],
    diag: NDArray[np.float64],
) -> None:
    """The body of ``plant_step`` on the arrays it reads and writes (inlined; call ``plant_step``)."""
    multi = xi[L.I_MULTI] != 0
    n_lanes = 4 if multi else 1
    nsub = xi[L.I_NSUB]

    # Mechanical valve delay: the coil sees the command handed valve_delay samples ago.
    delay = xi[L.I_VALVE_DELAY]
    b0 = 0.0
    b1 = 0.0
    b2 = 0.0
    b3 = 0.0
    if delay == 0:
        b0 = float(u[0])
        if multi:
            b1 = float(u[1])
            b2 = float(u[2])
            b3 = float(u[3])
    else:
        pos = xi[L.I_VALVE_POS]
        ring = L.I_VALVE_RING + pos * 4
        b0 = float(xi[ring])
        xi[ring] = u[0]
        if multi:
            b1 = float(xi[ring + 1])
            b2 = float(xi[ring + 2])
            b3 = float(xi[ring + 3])
            xi[ring + 1] = u[1]
            xi[ring + 2] = u[2]
            xi[ring + 3] = u[3]
        pos += 1
        if pos >= delay:
            pos = 0
        xi[L.I_VALVE_POS] = pos

    # Actuator sub-steps (P0 of the previous sample), then the reservoir.
    p0 = xf[L.X_P0]
    inv_u2 = pf[L.P_INV_U2]
    inv_u = pf[L.P_INV_U]
    if multi:
        w0 = pf[L.P_W_E0]
        w1 = pf[L.P_W_E1]
        w2 = pf[L.P_W_E2]
        w3 = pf[L.P_W_E3]
        q0 = _actuator_edge(pf, xf, L.X_EDGES, b0, p0, nsub)
        q1 = _actuator_edge(pf, xf, L.X_EDGES + L.EDGE_STRIDE, b1, p0, nsub)
        q2 = _actuator_edge(pf, xf, L.X_EDGES + 2 * L.EDGE_STRIDE, b2, p0, nsub)
        q3 = _actuator_edge(pf, xf, L.X_EDGES + 3 * L.EDGE_STRIDE, b3, p0, nsub)
        qflow = (w0 * q0 + w1 * q1 + w2 * q2 + w3 * q3) * pf[L.P_INV_NSUB]
        m_sum = 0.0
        v3_sum = 0.0
        d_sum = 0.0
        for e in range(4):
            base = L.X_EDGES + e * L.EDGE_STRIDE
            ve = xf[base + L.E_V]
            we = pf[L.P_W_E0 + e]
            m_sum += we * (ve * ve * inv_u2)
            v3_sum += we * (ve * ve * inv_u2) * (ve * inv_u)
            d_sum += we * xf[base + L.E_DEL]
            diag[L.D_V0 + e] = ve
            diag[L.D_X0 + e] = xf[base + L.E_X]
        big_d = d_sum
        m = m_sum
        v3 = v3_sum
    else:
        q0 = _actuator_edge(pf, xf, L.X_EDGES, b0, p0, nsub)
        w_sum = pf[L.P_W_SUM]
        qflow = w_sum * q0 * pf[L.P_INV_NSUB]
        ve = xf[L.X_EDGES + L.E_V]
        big_d = w_sum * xf[L.X_EDGES + L.E_DEL]
        m = w_sum * (ve * ve * inv_u2)
        v3 = w_sum * (ve * ve * inv_u2) * (ve * inv_u)
        xe = xf[L.X_EDGES + L.E_X]
        for e in range(4):
            diag[L.D_V0 + e] = ve
            diag[L.D_X0 + e] = xe
    p0 += pf[L.P_K_S] * (pf[L.P_PS] - p0) - pf[L.P_BETA_DT] * qflow
    xf[L.X_P0] = p0

    # Noise words for this sample.
    word = rng[0]
    word = xorshift_next(word)
    w_wake = word * XORSHIFT_MULTIPLIER
    word = xorshift_next(word)
    w_aux = word * XORSHIFT_MULTIPLIER

    # Wake.
    dt = pf[L.P_DT]
    ar = xf[L.X_AR]
    ai = xf[L.X_AI]
    y_prev = xf[L.X_YOUT]
    s = pf[L.P_SIGMA_A] - pf[L.P_G_MF] * big_d - pf[L.P_L_A] * (ar * ar + ai * ai)
    w_s = pf[L.P_W_S]
    k_p = pf[L.P_K_P]
    noise_a = pf[L.P_NOISE_A]
    ar_new = ar + dt * (s * ar - w_s * ai + k_p * y_prev * ar) + noise_a * _draw(table, w_wake, 0)
    ai_new = ai + dt * (s * ai + w_s * ar - k_p * y_prev * ai) + noise_a * _draw(table, w_wake, 1)
    ar = ar_new
    ai = ai_new
    ms = xf[L.X_MS] + pf[L.P_K_MS] * (m - xf[L.X_MS])
    yfd = xf[L.X_YFD] + dt * ((m - ms) - pf[L.P_W_F_Q] * xf[L.X_YFD] - pf[L.P_W_F2] * xf[L.X_YF])
    yf = xf[L.X_YF] + dt * yfd
    y_out = pf[L.P_G_F] * pf[L.P_W_F_Q] * yfd
    xbd = (
        xf[L.X_XBD]
        + dt * (-pf[L.P_ZW_B2] * xf[L.X_XBD] - pf[L.P_W_B2] * xf[L.X_XB])
        + pf[L.P_NOISE_B] * _draw(table, w_wake, 2)
    )
    xb = xf[L.X_XB] + dt * xbd
    drift = xf[L.X_DR] - pf[L.P_K_DR] * xf[L.X_DR] + pf[L.P_NOISE_D] * _draw(table, w_wake, 3)
    bistable = xi[L.I_BISTABLE] != 0
    yw = xf[L.X_YW]
    if bistable:
        lateral = 0.0
        if multi:
            lateral = (
                xf[L.X_EDGES + 2 * L.EDGE_STRIDE + L.E_DEL] - xf[L.X_EDGES + 3 * L.EDGE_STRIDE + L.E_DEL]
            )
        yw += dt * (pf[L.P_ALPHA_W] * (yw - yw * yw * yw) - pf[L.P_K_W] * lateral) + pf[L.P_NOISE_W] * _draw(
            table, w_aux, 0
        )
    a2 = ar * ar + ai * ai
    c_b = pf[L.P_C_B0] * (1.0 + pf[L.P_CA_OVER_A2] * (a2 - pf[L.P_A2_REF]) + pf[L.P_C_F] * y_out * y_out)
    if big_d != 0.0:
        c_b -= pf[L.P_C_BT] * math.sqrt(-math.expm1(-(big_d * big_d) * pf[L.P_INV_DSAT2]))
    c_b += drift
    if bistable:
        c_b += pf[L.P_CBW] * (yw * yw - pf[L.P_Y2_REF])
    xf[L.X_AR] = ar
    xf[L.X_AI] = ai
    xf[L.X_MS] = ms
    xf[L.X_YFD] = yfd
    xf[L.X_YF] = yf
    xf[L.X_YOUT] = y_out
    xf[L.X_XBD] = xbd
    xf[L.X_XB] = xb
    xf[L.X_DR] = drift
    xf[L.X_YW] = yw

    # Fast response r_e = u_e - delta_e, delayed by n_fd samples.
    n_fd = xi[L.I_N_FD]
    r0 = 0.0
    r1 = 0.0
    r2 = 0.0
    r3 = 0.0
    if n_fd == 0:
        for e in range(n_lanes):
            base = L.X_EDGES + e * L.EDGE_STRIDE
            re = xf[base + L.E_U] - xf[base + L.E_DEL]
            if e == 0:
                r0 = re
            elif e == 1:
                r1 = re
            elif e == 2:
                r2 = re
            else:
                r3 = re
    else:
        pos = xi[L.I_RFD_POS]
        ring = L.X_RFD_RING + pos * 4
        for e in range(n_lanes):
            base = L.X_EDGES + e * L.EDGE_STRIDE
            re = xf[base + L.E_U] - xf[base + L.E_DEL]
            old = xf[ring + e]
            xf[ring + e] = re
            if e == 0:
                r0 = old
            elif e == 1:
                r1 = old
            elif e == 2:
                r2 = old
            else:
                r3 = old
        pos += 1
        if pos >= n_fd:
            pos = 0
        xi[L.I_RFD_POS] = pos

    # Taps: the coloured noise n_i first (table draws), then the pressure at each tap
    # (a branch-free loop), written twice into the doubled FIR ring.
    n_alpha = pf[L.P_N_ALPHA]
    n_bc = pf[L.P_N_BETA_C] * _draw(table, w_aux, 1)
    n_bi = pf[L.P_N_BETA_I]
    for wq in range(4):
        word = xorshift_next(word)
        w_tap = word * XORSHIFT_MULTIPLIER
        for lane in range(4):
            i = wq * 4 + lane
            xf[L.X_NOISE + i] = n_alpha * xf[L.X_NOISE + i] + n_bc + n_bi * _draw(table, w_tap, lane)
    n_fir = xi[L.I_N_FIR]
    fpos = xi[L.I_FIR_POS]
    row_a = L.X_FIR + fpos * 16
    row_b = L.X_FIR + (fpos + n_fir) * 16
    xbn = xbd * pf[L.P_INV_W_B]
    yw_term = yw if bistable else 0.0
    if multi:
        for i in range(16):
            cp = (
                shapes[L.S_CC, i] * c_b
                + shapes[L.S_BB, i] * xbn
                + shapes[L.S_BZ, i] * ar
                + shapes[L.S_BY, i] * ai
                + shapes[L.S_BF, i] * y_out
                + shapes[L.S_AN, i] * xf[L.X_NOISE + i]
                + shapes[L.S_KE0, i] * r0
                + shapes[L.S_KE0 + 1, i] * r1
                + shapes[L.S_KE0 + 2, i] * r2
                + shapes[L.S_KE0 + 3, i] * r3
                + shapes[L.S_BW, i] * yw_term
            )
            xf[row_a + i] = cp
            xf[row_b + i] = cp
    else:
        for i in range(16):
            cp = (
                shapes[L.S_CC, i] * c_b
                + shapes[L.S_BB, i] * xbn
                + shapes[L.S_BZ, i] * ar
                + shapes[L.S_BY, i] * ai
                + shapes[L.S_BF, i] * y_out
                + shapes[L.S_AN, i] * xf[L.X_NOISE + i]
                + shapes[L.S_KS, i] * r0
                + shapes[L.S_BW, i] * yw_term
            )
            xf[row_a + i] = cp
            xf[row_b + i] = cp

    # Tube and sensor FIR over the last n_fir samples, then electronic noise.
    if xi[L.I_FIR_SYMMETRIC] != 0:
        # Linear phase (b_j = b_{n-1-j}, n odd): fold the pairs, half the multiplications.
        half = n_fir // 2
        centre = L.X_FIR + (fpos + n_fir - half) * 16
        b_mid = pf[L.P_FIR0 + half]
        for i in range(16):
            y[i] = b_mid * xf[centre + i]
        for j in range(half):
            bj = pf[L.P_FIR0 + j]
            new_row = L.X_FIR + (fpos + n_fir - j) * 16
            old_row = L.X_FIR + (fpos + 1 + j) * 16
            for i in range(16):
                y[i] += bj * (xf[new_row + i] + xf[old_row + i])
    else:
        for i in range(16):
            y[i] = 0.0
        for j in range(n_fir):
            bj = pf[L.P_FIR0 + j]
            row = L.X_FIR + (fpos + n_fir - j) * 16
            for i in range(16):
                y[i] += bj * xf[row + i]
    fpos += 1
    if fpos >= n_fir:
        fpos = 0
    xi[L.I_FIR_POS] = fpos
    e_noise = pf[L.P_E_NOISE]
    mean_cp = 0.0
    for wq in range(4):
        word = xorshift_next(word)
        w_el = word * XORSHIFT_MULTIPLIER
        for lane in range(4):
            i = wq * 4 + lane
            y[i] += e_noise * _draw(table, w_el, lane)
            mean_cp += y[i]
    rng[0] = word
    xi[L.I_STEPS] += 1

    diag[L.D_CB] = c_b
    diag[L.D_D] = big_d
    diag[L.D_A2] = a2
    diag[L.D_P0] = p0
    diag[L.D_M] = m
    diag[L.D_V3] = v3
    diag[L.D_CMU] = pf[L.P_JET_RATIO] * m
    diag[L.D_YOUT] = y_out
    diag[L.D_MEAN_CP] = mean_cp / 16.0
    diag[L.D_YW] = yw
    keep_alive(pf, shapes, table, xf, xi, rng, u, y, diag)


@plant_jit
def plant_step(state: PlantState) -> None:
    """Advance the plant one sample with ``state.latch``; Cp into ``state.cp``, diagnostics ``state.diag``."""
    pf = state.pf
    shapes = state.shapes
    table = state.table
    xf = state.xf
    xi = state.xi
    rng = state.rng
    u = state.latch
    y = state.cp
    diag = state.diag
    advance(pf, shapes, table, xf, xi, rng, u, y, diag)
    keep_alive(pf, shapes, table, xf, xi, rng, u, y, diag, state)


@plant_jit
def plant_run(
    state: PlantState, commands: NDArray[np.uint8], cp_out: NDArray[np.float64], diag_out: NDArray[np.float64]
) -> None:
    """Step once per row of ``commands`` (n x 4, as handed to the plant), recording every sample."""
    u = state.latch
    y = state.cp
    diag = state.diag
    for k in range(commands.shape[0]):
        for e in range(4):
            u[e] = commands[k, e]
        plant_step(state)
        for i in range(16):
            cp_out[k, i] = y[i]
        for j in range(L.N_DIAG):
            diag_out[k, j] = diag[j]
    keep_alive(state, commands, cp_out, diag_out, u, y, diag)
