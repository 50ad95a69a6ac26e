"""Energetics of one evaluation: C_mu, drag coefficient, and the terms of A_e and P_s (paper eq. 4.1).

A_e = dC_D S U^3 / (S_jet mean V^3) and P_s = (dC_D - (S_jet/S) mean (V/U)^3) / C_D^u, with
dC_D = C_D^u - C_D^f and C_D = cd_u (cd_a + cd_b J) (sim_plant_model.md section 2). The paper
writes |dC_D| for its drag reductions; the sign is kept here, so a forcing that raises the
drag (J > 1) gets a negative efficiency and saving instead of a spurious gain.
"""

from __future__ import annotations

from collections.abc import Sequence

from sim_plant.config import PlantConfig


def energetics(config: PlantConfig, j: float, m: float, v3: float) -> dict[str, float]:
    """Window energetics from J and the window means of sum_e w_e (V_e/U)^2 and ^3.

    ``actuation_efficiency`` (A_e) is left out when the jets did not blow (0/0).
    """
    jet_power = config.jet_area_ratio * v3
    cd_forced = config.drag_coefficient(j)
    cd_unforced = config.drag_coefficient(1.0)
    delta = cd_unforced - cd_forced
    out = {
        "c_mu": config.jet_area_ratio * m,
        "drag_coefficient": cd_forced,
        "drag_coefficient_unforced": cd_unforced,
        "delta_drag_coefficient": delta,
        "jet_power_coefficient": jet_power,
        "power_saving": (delta - jet_power) / cd_unforced,
    }
    if jet_power > 0.0:
        out["actuation_efficiency"] = delta / jet_power
    return out


def calibrated_energetics(
    config: PlantConfig, j: float, duty_cycle: Sequence[float], velocity_ratio: float
) -> dict[str, float]:
    """Energetics of a rig window from each edge's duty cycle and a jet-velocity calibration.

    A line ON blows at V_jet = ``velocity_ratio`` U, OFF not at all, so the window means are
    sum_e w_e d_e (V_jet/U)^2 and ^3 (the valve's rise and fall times are neglected).
    """
    blowing = sum(w * d for w, d in zip(config.edge_weights, duty_cycle, strict=True))
    return energetics(config, j, blowing * velocity_ratio**2, blowing * velocity_ratio**3)
