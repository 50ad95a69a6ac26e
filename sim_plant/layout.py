"""Flat-array layout of the plant: parameter, state and diagnostic indices, and packing.

The kernels receive plain arrays (never the pydantic model). Index constants are module
globals, which numba freezes at compile time. ``pack_parameters`` turns a ``PlantConfig``
into the derived coefficients the kernels use (h/tau factors, noise amplitudes, per-tap
shape coefficients), so that no exp or sqrt of a constant is taken per sample.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from sim_plant.config import N_EDGES, N_TAPS, PlantConfig

MAX_FIR_TAPS: int = 64
MAX_DELAY: int = 32

# --- parameters (float64) --------------------------------------------------------------
P_K_C = 0
P_K_CC = 1
P_X_ON = 2
P_INV_X_SPAN = 3
P_K_X = 4
P_K_XC = 5
P_K_R = 6
P_RHO_V = 7
P_V_REF = 8
P_K_J = 9
P_VA2 = 10
P_INV_VBR2 = 11
P_K_FRONT = 12
P_K_DET = 13
P_Q_THR = 14
P_K_Q = 15
P_K_QR = 16
P_INV_U = 17
P_INV_U2 = 18
P_W_QS = 19
P_K_DEL = 20
P_K_U = 21
P_K_UD = 22
P_H = 23
P_INV_NSUB = 24
P_K_S = 25
P_PS = 26
P_BETA_DT = 27
P_W_E0 = 28
P_W_E1 = 29
P_W_E2 = 30
P_W_E3 = 31
P_W_SUM = 32
P_JET_RATIO = 33
P_DT = 34
P_W_S = 35
P_SIGMA_A = 36
P_L_A = 37
P_G_MF = 38
P_K_P = 39
P_NOISE_A = 40
P_K_MS = 41
P_W_F2 = 42
P_W_F_Q = 43
P_G_F = 44
P_ZW_B2 = 45
P_W_B2 = 46
P_NOISE_B = 47
P_INV_W_B = 48
P_K_DR = 49
P_NOISE_D = 50
P_ALPHA_W = 51
P_K_W = 52
P_NOISE_W = 53
P_CBW = 54
P_Y2_REF = 55
P_C_B0 = 56
P_CA_OVER_A2 = 57
P_A2_REF = 58
P_C_F = 59
P_C_BT = 60
P_INV_DSAT2 = 61
P_N_ALPHA = 62
P_N_BETA_C = 63
P_N_BETA_I = 64
P_E_NOISE = 65
P_FIR0 = 66  # FIR taps, up to MAX_FIR_TAPS
N_PARAMS = P_FIR0 + MAX_FIR_TAPS

# --- per-tap shape rows (float64, N_SHAPES x 16) --------------------------------------
S_CC = 0  # c_i / C_b0
S_BB = 1  # a_b phi_b
S_BZ = 2  # a_z phi_z
S_BY = 3  # a_y phi_y
S_BF = 4  # a_f phi_f
S_BW = 5  # a_w phi_w
S_AN = 6  # a_n a_n,i
S_KS = 7  # single input: a_fr (g_r sum_e w_e + sum_e Wr_i,e)
S_KE0 = 8  # multiple input, edge e: a_fr (g_r w_e + Wr_i,e), rows 8..11
N_SHAPES = 12

# --- integer configuration and positions (int64) ---------------------------------------
I_MULTI = 0
I_BISTABLE = 1
I_NSUB = 2
I_VALVE_DELAY = 3
I_N_FD = 4
I_N_FIR = 5
I_VALVE_POS = 6
I_RFD_POS = 7
I_FIR_POS = 8
I_STEPS = 9
I_FIR_SYMMETRIC = 10
I_VALVE_RING = 16  # MAX_DELAY x 4 commands
N_INT_STATE = I_VALVE_RING + MAX_DELAY * N_EDGES

# --- float state (float64) -------------------------------------------------------------
E_I, E_X, E_PL, E_V, E_XI, E_Q, E_DEL, E_U, E_UD = range(9)
EDGE_STRIDE = 9
X_EDGES = 0  # 4 x EDGE_STRIDE
X_AR = X_EDGES + N_EDGES * EDGE_STRIDE
X_AI = X_AR + 1
X_MS = X_AR + 2
X_YF = X_AR + 3
X_YFD = X_AR + 4
X_YOUT = X_AR + 5
X_XB = X_AR + 6
X_XBD = X_AR + 7
X_DR = X_AR + 8
X_YW = X_AR + 9
X_P0 = X_AR + 10
X_NOISE = X_AR + 16  # n_i, 16 taps
X_RFD_RING = X_NOISE + N_TAPS  # MAX_DELAY x 4 fast responses
X_FIR = X_RFD_RING + MAX_DELAY * N_EDGES  # 2 MAX_FIR_TAPS x 16 history (doubled ring)
N_FLOAT_STATE = X_FIR + 2 * MAX_FIR_TAPS * N_TAPS

# --- diagnostics written every step (float64) ------------------------------------------
D_CB = 0  # base suction C_b
D_D = 1  # mean deflection D
D_A2 = 2  # |A|^2
D_P0 = 3  # reservoir pressure, bar
D_M = 4  # sum_e w_e (V_e/U)^2 (C_mu = jet_ratio M)
D_V3 = 5  # sum_e w_e (V_e/U)^3
D_CMU = 6  # instantaneous C_mu
D_YOUT = 7  # forced symmetric response y_out
D_V0 = 8  # jet velocity per edge, m/s (8..11)
D_X0 = 12  # valve opening per edge (12..15)
D_MEAN_CP = 16  # mean of the 16 recorded Cp
D_YW = 17  # lateral bistable state (0 when off)
N_DIAG = 18

DIAG_NAMES: tuple[str, ...] = (
    "c_b",
    "d",
    "a2",
    "p0_bar",
    "m",
    "v3",
    "c_mu",
    "y_out",
    "v_top_m_s",
    "v_bottom_m_s",
    "v_left_m_s",
    "v_right_m_s",
    "x_top",
    "x_bottom",
    "x_left",
    "x_right",
    "mean_cp",
    "y_w",
)


def pack_parameters(config: PlantConfig) -> NDArray[np.float64]:
    """Derived coefficients of ``config`` for the kernels (h/tau factors, noise amplitudes)."""
    p = np.zeros(N_PARAMS, dtype=np.float64)
    c = config
    h = c.substep_s
    dt = c.dt_s
    p[P_K_C] = h / c.tau_c_s
    p[P_K_CC] = h / c.tau_cc_s
    p[P_X_ON] = c.x_on
    p[P_INV_X_SPAN] = 1.0 / c.x_span
    p[P_K_X] = h / c.tau_x_s
    p[P_K_XC] = h / c.tau_xc_s
    p[P_K_R] = h / c.tau_r_s
    p[P_RHO_V] = c.rho_v
    p[P_V_REF] = c.v_ref_m_s
    p[P_K_J] = h / c.tau_j_s
    p[P_VA2] = c.v_a_m_s**2
    p[P_INV_VBR2] = 1.0 / c.v_br_m_s**2
    p[P_K_FRONT] = h * c.k_f / (math.pi * c.coanda_radius_m / 2.0)
    p[P_K_DET] = h / c.tau_det_s
    p[P_Q_THR] = c.q_open_threshold
    p[P_K_Q] = h / c.tau_q_s
    p[P_K_QR] = h / c.tau_qr_s
    p[P_INV_U] = 1.0 / c.u_inf_m_s
    p[P_INV_U2] = 1.0 / c.u_inf_m_s**2
    p[P_W_QS] = c.w_qs
    p[P_K_DEL] = h / c.tau_del_s
    w_r = 2.0 * math.pi * c.f_r_hz
    p[P_K_U] = h * w_r**2
    p[P_K_UD] = h * 2.0 * c.zeta_r * w_r
    p[P_H] = h
    p[P_INV_NSUB] = 1.0 / c.n_substeps
    p[P_K_S] = dt / c.tau_s_s
    p[P_PS] = c.ps_bar
    beta = (c.ps_nom_bar / c.p0c_bar - 1.0) * (1.0 + c.rho_v) / c.tau_s_s
    p[P_BETA_DT] = dt * beta
    weights = c.edge_weights
    p[P_W_E0 : P_W_E3 + 1] = weights
    p[P_W_SUM] = ((weights[0] + weights[1]) + weights[2]) + weights[3]
    p[P_JET_RATIO] = c.jet_area_ratio
    scale = 2.0 * math.pi * c.u_inf_m_s / c.height_m
    w_s, w_f, w_b = scale * c.st_s, scale * c.st_f, scale * c.st_b
    p[P_DT] = dt
    p[P_W_S] = w_s
    p[P_SIGMA_A] = c.sigma_a
    p[P_L_A] = c.l_a
    p[P_G_MF] = c.g_mf
    p[P_K_P] = c.k_p
    p[P_NOISE_A] = math.sqrt(2.0 * c.d_a * dt)
    p[P_K_MS] = dt / c.tau_ms_s
    p[P_W_F2] = w_f**2
    p[P_W_F_Q] = w_f / c.q_f
    p[P_G_F] = c.g_f
    p[P_ZW_B2] = 2.0 * c.zeta_b * w_b
    p[P_W_B2] = w_b**2
    p[P_NOISE_B] = c.sigma_b * math.sqrt(4.0 * c.zeta_b * w_b**3 * dt)
    p[P_INV_W_B] = 1.0 / w_b
    p[P_K_DR] = dt / c.tau_dr_s
    p[P_NOISE_D] = c.sigma_d * math.sqrt(2.0 * dt / c.tau_dr_s)
    p[P_ALPHA_W] = c.alpha_w
    p[P_K_W] = c.k_w
    p[P_NOISE_W] = math.sqrt(2.0 * c.d_w * dt)
    p[P_CBW] = c.c_b0 * c.c_w
    p[P_Y2_REF] = c.y2_ref
    p[P_C_B0] = c.c_b0
    p[P_CA_OVER_A2] = c.c_a / c.a2_ref
    p[P_A2_REF] = c.a2_ref
    p[P_C_F] = c.c_f
    p[P_C_BT] = c.c_bt
    p[P_INV_DSAT2] = 1.0 / c.d_sat**2
    alpha = math.exp(-2.0 * math.pi * c.f_cn_hz * dt)
    p[P_N_ALPHA] = alpha
    p[P_N_BETA_C] = math.sqrt(1.0 - alpha**2) * math.sqrt(c.rho_n)
    p[P_N_BETA_I] = math.sqrt(1.0 - alpha**2) * math.sqrt(1.0 - c.rho_n)
    p[P_E_NOISE] = c.electronic_noise_cp
    p[P_FIR0 : P_FIR0 + len(c.fir_taps)] = c.fir_taps
    return p


def mean_map(config: PlantConfig) -> NDArray[np.float64]:
    """c_i: -(cm_0 + cm_z (z - 0.5) + cm_y y^2), rescaled multiplicatively to mean -C_b0."""
    y = np.asarray(config.tap_y, dtype=np.float64)
    z = np.asarray(config.tap_z, dtype=np.float64)
    raw = -(config.cm_0 + config.cm_z * (z - 0.5) + config.cm_y * y**2)
    mean = float(np.mean(raw))
    if mean == 0.0:
        raise ValueError("the tap mean map averages to 0; it cannot be rescaled to mean -C_b0")
    return raw * (-config.c_b0 / mean)


def fast_response_weights(config: PlantConfig) -> NDArray[np.float64]:
    """Wr_i,e = exp(-dist_i,e / lambda_r) gain_e, dist to [top, bottom, left, right] in H."""
    y = np.asarray(config.tap_y, dtype=np.float64)
    z = np.asarray(config.tap_z, dtype=np.float64)
    half = config.width_m / (2.0 * config.height_m)
    ratio = config.width_m / config.height_m
    dist = np.stack([1.0 - z, z, half - y * ratio, half + y * ratio], axis=1)
    return np.exp(-dist / config.lambda_r) * np.asarray(config.wr_edge_gains, dtype=np.float64)


def pack_shapes(config: PlantConfig) -> NDArray[np.float64]:
    """Per-tap coefficient rows (N_SHAPES x 16) of section 3 of the note."""
    c = config
    y = np.asarray(c.tap_y, dtype=np.float64)
    z = np.asarray(c.tap_z, dtype=np.float64)
    shapes = np.zeros((N_SHAPES, N_TAPS), dtype=np.float64)
    shapes[S_CC] = mean_map(c) / c.c_b0
    phi_b = np.exp(-(((z - c.phi_b_z0) / c.phi_b_width) ** 2)) * (1.0 - c.phi_b_y * (2.0 * y) ** 2)
    shapes[S_BB] = c.a_b * phi_b
    shapes[S_BZ] = c.a_z * 2.0 * (z - 0.5)
    shapes[S_BY] = c.a_y * y / c.phi_y_scale
    shapes[S_BF] = c.a_f * (c.phi_f_base + c.phi_f_amp * np.exp(-((z / c.phi_f_width) ** 2)))
    shapes[S_BW] = c.a_w * y / c.phi_w_scale
    level = c.an_base + c.an_amp * np.exp(-((z / c.an_width) ** 2)) * (1.0 - c.an_y * (2.0 * y) ** 2)
    shapes[S_AN] = c.a_n * level * np.asarray(c.noise_tap_factors, dtype=np.float64)
    wr = fast_response_weights(c)
    weights = np.asarray(c.edge_weights, dtype=np.float64)
    for e in range(N_EDGES):
        shapes[S_KE0 + e] = c.a_fr * (c.g_r * weights[e] + wr[:, e])
    shapes[S_KS] = c.a_fr * (c.g_r * float(np.sum(weights)) + wr.sum(axis=1))
    return np.ascontiguousarray(shapes)


def initial_state(config: PlantConfig, multi_input: bool) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """The note's initial state: zeros except P0 = p_l = Ps, q = 1, a_r = sqrt(sigma_A/l_A), y_w0."""
    xf = np.zeros(N_FLOAT_STATE, dtype=np.float64)
    xi = np.zeros(N_INT_STATE, dtype=np.int64)
    for e in range(N_EDGES):
        base = X_EDGES + e * EDGE_STRIDE
        xf[base + E_PL] = config.ps_bar
        xf[base + E_Q] = 1.0
    xf[X_AR] = math.sqrt(max(config.sigma_a, 0.0) / config.l_a)
    xf[X_YW] = config.y_w0 if config.bistable else 0.0
    xf[X_P0] = config.ps_bar
    xi[I_MULTI] = 1 if multi_input else 0
    xi[I_BISTABLE] = 1 if config.bistable else 0
    xi[I_NSUB] = config.n_substeps
    xi[I_VALVE_DELAY] = config.valve_delay_samples
    xi[I_N_FD] = config.n_fd
    xi[I_N_FIR] = len(config.fir_taps)
    taps = config.fir_taps
    xi[I_FIR_SYMMETRIC] = 1 if len(taps) % 2 == 1 and taps == tuple(reversed(taps)) else 0
    return xf, xi
