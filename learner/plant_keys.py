"""Every simulated-plant parameter with the model's symbol, unit and meaning (``lgpc config --plant``).

The names are those of sim_plant.config.PlantConfig (the keys of a ``[plant]`` table);
docs/sim_plant.md carries the same table (``plant_keys_markdown``), checked by a test.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from learner.validation import PLANT_KEYS_HINT, format_validation_error

if TYPE_CHECKING:
    from pydantic import ValidationError

PLANT_KEYS: dict[str, tuple[str, str, str]] = {
    # name: (symbol in the model, unit, meaning)
    "u_inf_m_s": ("U", "m/s", "free-stream velocity"),
    "height_m": ("H", "m", "body height"),
    "width_m": ("W", "m", "body width"),
    "dt_s": ("dt", "s", "sample period (one step; 2 kHz)"),
    "n_substeps": ("", "-", "actuator/Coanda Euler sub-steps per sample (h = dt / n)"),
    "valve_delay_samples": ("", "samples", "mechanical valve delay inside the plant"),
    "tau_c_s": ("tau_c", "s", "coil current rise time constant"),
    "tau_cc_s": ("tau_cc", "s", "coil current fall time constant"),
    "x_on": ("x_on", "-", "coil current at which the valve starts to open"),
    "x_span": ("x_span", "-", "coil current span from closed to fully open"),
    "tau_x_s": ("tau_x", "s", "valve opening time constant"),
    "tau_xc_s": ("tau_xc", "s", "valve closing time constant"),
    "tau_r_s": ("tau_r", "s", "manifold line-pressure time constant"),
    "rho_v": ("rho_v", "-", "line discharge coefficient through the open valve"),
    "v_ref_m_s": ("V_ref", "m/s per sqrt(bar)", "jet velocity per sqrt of line pressure"),
    "tau_j_s": ("tau_j", "s", "jet velocity time constant"),
    "v_a_m_s": ("V_a", "m/s", "jet velocity of half Coanda attachment"),
    "v_br_m_s": ("V_br", "m/s", "jet velocity where attachment breaks down"),
    "coanda_radius_m": ("", "m", "Coanda surface radius; the arc l = pi r / 2"),
    "k_f": ("k_f", "-", "attachment-front speed factor"),
    "tau_det_s": ("tau_det", "s", "detachment time constant"),
    "q_open_threshold": ("", "-", "valve opening above which the unsteady effectiveness q decays"),
    "tau_q_s": ("tau_q", "s", "decay time of q while the valve is open"),
    "tau_qr_s": ("tau_qr", "s", "recovery time of q while the valve is closed"),
    "w_qs": ("w_qs", "-", "quasi-steady share of the deflection drive"),
    "tau_del_s": ("tau_del", "s", "shear-layer deflection time constant"),
    "f_r_hz": ("f_r", "Hz", "fast near-edge pressure response frequency"),
    "zeta_r": ("zeta_r", "-", "fast response damping ratio"),
    "ps_bar": ("Ps", "bar", "supply pressure (the paper's P0^i)"),
    "ps_nom_bar": ("Ps_nom", "bar", "nominal supply pressure that fixes beta"),
    "p0c_bar": ("P0c", "bar", "reservoir pressure under continuous blowing"),
    "tau_s_s": ("tau_s", "s", "reservoir recharge time constant"),
    "slit_width_m": ("", "m", "jet slit width (S_jet / S)"),
    "st_s": ("St_s", "-", "shedding Strouhal number"),
    "st_f": ("St_f", "-", "forced symmetric response Strouhal number"),
    "st_b": ("St_b", "-", "bubble pumping Strouhal number"),
    "sigma_a": ("sigma_A", "1/s", "shedding growth rate"),
    "l_a": ("l_A", "1/s", "shedding saturation (Landau) coefficient"),
    "d_a": ("D_A", "1/s", "shedding noise intensity"),
    "g_mf": ("g_mf", "1/s", "mean-field damping of shedding by the deflection D"),
    "k_p": ("k_p", "1/s", "parametric 2:1 coupling of shedding to y_out"),
    "tau_ms_s": ("tau_Ms", "s", "time constant of the slow mean M_s of M"),
    "q_f": ("Q_f", "-", "quality factor of the forced response"),
    "g_f": ("G_f", "-", "gain of the forced response y_out"),
    "zeta_b": ("zeta_b", "-", "bubble pumping damping ratio"),
    "sigma_b": ("sigma_b", "-", "bubble pumping noise amplitude"),
    "sigma_d": ("sigma_d", "-", "slow drift amplitude of C_b"),
    "tau_dr_s": ("tau_dr", "s", "slow drift time constant"),
    "bistable": ("", "bool", "enable the lateral bistability y_w (multiple-input laws)"),
    "alpha_w": ("alpha_w", "1/s", "bistable well strength"),
    "d_w": ("D_w", "1/s", "bistable noise intensity"),
    "k_w": ("k_w", "1/s", "push of left/right deflection difference on y_w"),
    "y_w0": ("", "-", "start of y_w (+1 or -1)"),
    "c_w": ("c_w", "-", "bistable contribution to C_b"),
    "y2_ref": ("Y2_ref", "-", "unforced mean of y_w^2 (calibrated)"),
    "a_w": ("a_w", "Cp", "bistable tap amplitude"),
    "c_b0": ("C_b0", "-", "unforced base suction (-mean Cp)"),
    "c_a": ("c_A", "-", "shedding-amplitude contribution to C_b"),
    "a2_ref": ("A2_ref", "-", "reference |A|^2 of the unforced shedding"),
    "c_f": ("c_f", "-", "forced-response contribution to C_b"),
    "c_bt": ("C_bt", "-", "largest suction reduction by deflection"),
    "d_sat": ("D_sat", "-", "deflection at which the reduction saturates"),
    "cd_u": ("", "-", "drag model C_D = cd_u (cd_a + cd_b J): scale"),
    "cd_a": ("", "-", "drag model: share independent of J"),
    "cd_b": ("", "-", "drag model: share proportional to J"),
    "tap_y": ("y/W", "-", "lateral positions of taps s1..s16 (+y left)"),
    "tap_z": ("z/H", "-", "heights of taps s1..s16 from the lower edge"),
    "cm_0": ("", "Cp", "mean map c_i: constant part"),
    "cm_z": ("", "Cp", "mean map c_i: slope in z"),
    "cm_y": ("", "Cp", "mean map c_i: curvature in y"),
    "phi_b_z0": ("", "-", "bubble shape phi_b: centre height"),
    "phi_b_width": ("", "-", "bubble shape phi_b: width in z"),
    "phi_b_y": ("", "-", "bubble shape phi_b: lateral fall-off"),
    "phi_y_scale": ("", "-", "lateral shedding shape phi_y = y / scale"),
    "phi_f_base": ("", "-", "pumping shape phi_f: base"),
    "phi_f_amp": ("", "-", "pumping shape phi_f: amplitude"),
    "phi_f_width": ("", "-", "pumping shape phi_f: width in z"),
    "phi_w_scale": ("", "-", "bistable shape phi_w = y / scale"),
    "wr_edge_gains": ("", "-", "fast-response weights of the edges top, bottom, left, right"),
    "lambda_r": ("lambda_r", "-", "fast-response decay length (in H)"),
    "n_fd": ("n_fd", "samples", "extra delay of the fast response r_e"),
    "an_base": ("", "-", "noise level a_n,i: base"),
    "an_amp": ("", "-", "noise level a_n,i: amplitude"),
    "an_width": ("", "-", "noise level a_n,i: width in z"),
    "an_y": ("", "-", "noise level a_n,i: lateral fall-off"),
    "noise_tap_factors": ("", "-", "per-tap noise factors (s3 1.5, s4 0.8)"),
    "f_cn_hz": ("f_cn", "Hz", "corner frequency of the tap noise"),
    "rho_n": ("rho_n", "-", "share of the noise common to all taps"),
    "a_b": ("a_b", "Cp", "bubble pumping tap amplitude"),
    "a_z": ("a_z", "Cp", "vertical shedding tap amplitude"),
    "a_y": ("a_y", "Cp", "lateral shedding tap amplitude"),
    "a_f": ("a_f", "Cp", "forced response tap amplitude"),
    "a_fr": ("a_fr", "Cp", "fast-response tap gain"),
    "g_r": ("g_r", "-", "common share of the fast response"),
    "a_n": ("a_n", "Cp", "tap noise amplitude"),
    "fir_taps": ("", "-", "tube and sensor FIR filter taps (unit DC gain)"),
    "electronic_noise_cp": ("e_n", "Cp", "white electronic noise std per tap"),
}


def plant_symbols() -> dict[str, str]:
    """Lower-case model symbols to key names (``e_n`` -> ``electronic_noise_cp``), where they differ."""
    out: dict[str, str] = {}
    for name, (symbol, _, _) in PLANT_KEYS.items():
        if symbol and symbol.lower() != name and "/" not in symbol:
            out.setdefault(symbol.lower(), name)
    return out


def _default(value: Any) -> str:
    if isinstance(value, tuple):
        return "[" + ", ".join(f"{v:g}" for v in value) + "]"
    if isinstance(value, bool):
        return "true" if value else "false"
    return f"{value:g}" if isinstance(value, float) else str(value)


def plant_defaults() -> dict[str, Any]:
    """Each key's default value."""
    from sim_plant.config import PlantConfig

    return {name: field.default for name, field in PlantConfig.model_fields.items()}


def plant_keys_toml() -> str:
    """Every plant key as ``name = default  # [unit] symbol: meaning`` lines of a ``[plant]`` table."""
    lines = [
        "# Simulated-plant parameters (sim_plant.config.PlantConfig): set any of them under [plant]",
        "# of `lgpc sweep --plant-config FILE`, a variant [plant.variants.NAME], or a campaign's",
        "# [plant.overrides]. Units in brackets; symbols of the model (docs/sim_plant.md).",
        "[plant]",
    ]
    for name, value in plant_defaults().items():
        symbol, unit, meaning = PLANT_KEYS[name]
        named = f"{symbol}: " if symbol else ""
        text = _default(value)
        lines.append(f"{name} = {text}  # [{unit}] {named}{meaning}")
    return "\n".join(lines) + "\n"


def plant_keys_markdown() -> str:
    """The docs/sim_plant.md table: key, symbol, unit, default, meaning."""
    rows = ["| key | symbol | unit | default | meaning |", "|---|---|---|---|---|"]
    for name, value in plant_defaults().items():
        symbol, unit, meaning = PLANT_KEYS[name]
        rows.append(f"| `{name}` | {symbol or '-'} | {unit} | {_default(value)} | {meaning} |")
    return "\n".join(rows) + "\n"


def format_plant_error(exc: ValidationError, prefix: str = "", separator: str = ".") -> str:
    """A plant ValidationError as one line, unknown keys matched to a key or a model symbol."""
    return format_validation_error(exc, prefix, separator, PLANT_KEYS_HINT, PLANT_KEYS, plant_symbols())
