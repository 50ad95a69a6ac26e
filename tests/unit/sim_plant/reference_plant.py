"""ref_plant: a plain-Python twin of the plant, written line by line from sim_plant_model.md.

It shares nothing with sim_plant's layout or derived coefficients: it reads the
``PlantConfig`` fields and the note's formulas directly. Normal draws are taken from a
flat array in the kernel's documented order (40 per sample: 0-3 wake, 4 y_w, 5 common
tap noise, 6-7 unused, 8-23 tap noises, 24-39 electronic noise).
"""

from __future__ import annotations

import math

import numpy as np

from sim_plant.config import PlantConfig

DRAWS_PER_SAMPLE = 40


class RefPlant:
    """The note's equations in the note's order, one sample at a time."""

    def __init__(self, c: PlantConfig, multi: bool) -> None:
        self.c = c
        self.multi = multi
        ne = 4 if multi else 1
        self.edges = [
            {
                "i": 0.0,
                "x": 0.0,
                "pl": c.ps_bar,
                "V": 0.0,
                "xi": 0.0,
                "q": 1.0,
                "delta": 0.0,
                "u": 0.0,
                "ud": 0.0,
            }
            for _ in range(ne)
        ]
        self.valve_line = [[0] * ne for _ in range(c.valve_delay_samples)]
        self.r_line = [[0.0] * ne for _ in range(c.n_fd)]
        self.P0 = c.ps_bar
        self.ar = math.sqrt(c.sigma_a / c.l_a)
        self.ai = 0.0
        self.Ms = self.yf = self.yfd = self.yout = 0.0
        self.xb = self.xbd = self.d = 0.0
        self.yw = c.y_w0 if c.bistable else 0.0
        self.n = [0.0] * 16
        self.hist = [[0.0] * 16 for _ in range(len(c.fir_taps))]
        perim = 2 * (c.width_m + c.height_m)
        self.w = [c.width_m / perim, c.width_m / perim, c.height_m / perim, c.height_m / perim]
        y = np.array(c.tap_y)
        z = np.array(c.tap_z)
        raw = -(c.cm_0 + c.cm_z * (z - 0.5) + c.cm_y * y**2)
        self.cmap = raw * (-c.c_b0 / raw.mean())
        self.phi_b = np.exp(-(((z - c.phi_b_z0) / c.phi_b_width) ** 2)) * (1 - c.phi_b_y * (2 * y) ** 2)
        self.phi_z = 2 * (z - 0.5)
        self.phi_y = y / c.phi_y_scale
        self.phi_f = c.phi_f_base + c.phi_f_amp * np.exp(-((z / c.phi_f_width) ** 2))
        self.phi_w = y / c.phi_w_scale
        WH = c.width_m / c.height_m
        dist = np.stack(
            [1 - z, z, c.width_m / (2 * c.height_m) - y * WH, c.width_m / (2 * c.height_m) + y * WH], 1
        )
        self.Wr = np.exp(-dist / c.lambda_r) * np.array(c.wr_edge_gains)
        level = c.an_base + c.an_amp * np.exp(-((z / c.an_width) ** 2)) * (1 - c.an_y * (2 * y) ** 2)
        self.an = level * np.array(c.noise_tap_factors)

    def step(self, u: list[int], g: np.ndarray) -> tuple[np.ndarray, dict[str, float]]:
        c = self.c
        ne = len(self.edges)
        cmd = [float(u[e]) for e in range(ne)]
        if c.valve_delay_samples:
            b = [float(v) for v in self.valve_line.pop(0)]
            self.valve_line.append([int(v) for v in cmd])
        else:
            b = cmd
        h = c.dt_s / c.n_substeps
        Q = 0.0
        l_arc = math.pi * c.coanda_radius_m / 2
        w_r = 2 * math.pi * c.f_r_hz
        wsum = [sum(self.w)] if ne == 1 else self.w
        for _ in range(c.n_substeps):
            qs = 0.0
            for e, s in enumerate(self.edges):
                if b[e] > s["i"]:
                    s["i"] += (h / c.tau_c_s) * (b[e] - s["i"])
                else:
                    s["i"] += (h / c.tau_cc_s) * (b[e] - s["i"])
                xt = min(max((s["i"] - c.x_on) / c.x_span, 0.0), 1.0)
                if xt > s["x"]:
                    s["x"] += (h / c.tau_x_s) * (xt - s["x"])
                else:
                    s["x"] += (h / c.tau_xc_s) * (xt - s["x"])
                s["pl"] += (h / c.tau_r_s) * ((self.P0 - s["pl"]) - c.rho_v * s["x"] * s["pl"])
                s["pl"] = max(s["pl"], 0.0)
                s["V"] += (h / c.tau_j_s) * (c.v_ref_m_s * s["x"] * math.sqrt(s["pl"]) - s["V"])
                V = s["V"]
                astar = V**2 / ((V**2 + c.v_a_m_s**2) * (1 + (V / c.v_br_m_s) ** 4))
                if s["xi"] < astar:
                    s["xi"] = min(s["xi"] + h * c.k_f * V / l_arc, astar)
                else:
                    s["xi"] += -(h / c.tau_det_s) * (s["xi"] - astar)
                if s["x"] > c.q_open_threshold:
                    s["q"] += -(h / c.tau_q_s) * s["q"]
                else:
                    s["q"] += (h / c.tau_qr_s) * (1 - s["q"])
                F = (V / c.u_inf_m_s) ** 2 * s["xi"] ** 3 * (c.w_qs + (1 - c.w_qs) * s["q"])
                s["delta"] += (h / c.tau_del_s) * (F - s["delta"])
                s["ud"] += h * w_r**2 * (F - s["u"]) - h * 2 * c.zeta_r * w_r * s["ud"]
                s["u"] += h * s["ud"]
                qs += wsum[e] * s["x"] * s["pl"]
            Q += qs / c.n_substeps
        beta = (c.ps_nom_bar / c.p0c_bar - 1) * (1 + c.rho_v) / c.tau_s_s
        self.P0 += (c.dt_s / c.tau_s_s) * (c.ps_bar - self.P0) - c.dt_s * beta * Q
        D = sum(wsum[e] * s["delta"] for e, s in enumerate(self.edges))
        M = sum(wsum[e] * (s["V"] / c.u_inf_m_s) ** 2 for e, s in enumerate(self.edges))
        dt = c.dt_s
        scale = 2 * math.pi * c.u_inf_m_s / c.height_m
        w_s, w_f, w_b = scale * c.st_s, scale * c.st_f, scale * c.st_b
        A2 = self.ar**2 + self.ai**2
        sA = c.sigma_a - c.g_mf * D - c.l_a * A2
        y = self.yout
        ar = (
            self.ar
            + dt * (sA * self.ar - w_s * self.ai + c.k_p * y * self.ar)
            + math.sqrt(2 * c.d_a * dt) * g[0]
        )
        ai = (
            self.ai
            + dt * (sA * self.ai + w_s * self.ar - c.k_p * y * self.ai)
            + math.sqrt(2 * c.d_a * dt) * g[1]
        )
        self.ar, self.ai = ar, ai
        self.Ms += (dt / c.tau_ms_s) * (M - self.Ms)
        self.yfd += dt * ((M - self.Ms) - (w_f / c.q_f) * self.yfd - w_f**2 * self.yf)
        self.yf += dt * self.yfd
        self.yout = c.g_f * (w_f / c.q_f) * self.yfd
        self.xbd += (
            dt * (-2 * c.zeta_b * w_b * self.xbd - w_b**2 * self.xb)
            + c.sigma_b * math.sqrt(4 * c.zeta_b * w_b**3 * dt) * g[2]
        )
        self.xb += dt * self.xbd
        self.d += -(dt / c.tau_dr_s) * self.d + c.sigma_d * math.sqrt(2 * dt / c.tau_dr_s) * g[3]
        if c.bistable:
            lateral = self.edges[2]["delta"] - self.edges[3]["delta"] if ne == 4 else 0.0
            self.yw += (
                dt * (c.alpha_w * (self.yw - self.yw**3) - c.k_w * lateral) + math.sqrt(2 * c.d_w * dt) * g[4]
            )
        A2 = self.ar**2 + self.ai**2
        Cb = (
            c.c_b0 * (1 + c.c_a * (A2 - c.a2_ref) / c.a2_ref + c.c_f * self.yout**2)
            - c.c_bt * math.sqrt(-math.expm1(-((D / c.d_sat) ** 2)))
            + self.d
        )  # 1 - exp(-x), accurately
        if c.bistable:
            Cb += c.c_b0 * c.c_w * (self.yw**2 - c.y2_ref)
        r_now = [s["u"] - s["delta"] for s in self.edges]
        if c.n_fd:
            r = self.r_line.pop(0)
            self.r_line.append(r_now)
        else:
            r = r_now
        r_full = r if ne == 4 else r * 4
        r0 = sum(self.w[e] * r_full[e] for e in range(4))
        alpha = math.exp(-2 * math.pi * c.f_cn_hz * dt)
        cp = np.zeros(16)
        for i in range(16):
            self.n[i] = alpha * self.n[i] + math.sqrt(1 - alpha**2) * (
                math.sqrt(c.rho_n) * g[5] + math.sqrt(1 - c.rho_n) * g[8 + i]
            )
            cp[i] = (
                self.cmap[i] * Cb / c.c_b0
                + c.a_b * self.phi_b[i] * self.xbd / w_b
                + c.a_z * self.phi_z[i] * self.ar
                + c.a_y * self.phi_y[i] * self.ai
                + c.a_f * self.phi_f[i] * self.yout
                + c.a_fr * (c.g_r * r0 + sum(self.Wr[i, e] * r_full[e] for e in range(4)))
                + c.a_n * self.an[i] * self.n[i]
            )
            if c.bistable:
                cp[i] += c.a_w * self.yw * self.phi_w[i]
        self.hist.insert(0, list(cp))
        self.hist.pop()
        rec = np.zeros(16)
        for j, bj in enumerate(c.fir_taps):
            rec += bj * np.array(self.hist[j])
        rec += c.electronic_noise_cp * g[24:40]
        return rec, {"c_b": Cb, "d": D, "p0_bar": self.P0, "m": M, "a2": A2}
