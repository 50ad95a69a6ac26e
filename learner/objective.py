"""What a campaign minimises: J (the paper), J + gamma C_mu, or the net power saving P_s.

C_mu and P_s of one evaluation come from the simulated plant's energetics when the
result carries them (``diagnostics``), else from a jet-velocity calibration and the
result's own duty cycles and dynamic pressure: a valve line ON blows at the calibrated
V_jet, OFF not at all, so mean (V_e/U)^n = d_e (V_jet/U)^n (paper section 2.2:
C_mu = S_jet mean(V_jet^2) / (S U^2), V_jet measured a posteriori).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from learner.config import EnergyConfig
from learner.errors import ConfigError
from protocol.results import EvaluationResult

OBJECTIVES = ("J", "J + gamma*C_mu", "P_s")
"""The ``objective`` values; the ranking cost of each is :func:`cost`."""


@dataclass(frozen=True)
class EnergyTerms:
    """C_mu and P_s of one evaluation, and where they came from ('plant' or 'calibration')."""

    c_mu: float
    power_saving: float
    source: str


def _plant(overrides: dict[str, Any]) -> Any:
    from sim_plant.config import PlantConfig

    return PlantConfig().with_overrides(**overrides)


def energy_terms(
    result: EvaluationResult, energy: EnergyConfig, plant_overrides: dict[str, Any] | None = None
) -> EnergyTerms | None:
    """C_mu and P_s of ``result`` by ``energy.c_mu_source``; None when that source has nothing.

    ``energy`` is the campaign's ``[energy]`` section; the slot geometry, edge weights and the drag
    model C_D = cd_u (cd_a + cd_b J) are the plant note's (``plant.overrides`` applied).
    """
    source = energy.c_mu_source
    diagnostics = result.diagnostics
    if source in ("auto", "plant") and "c_mu" in diagnostics and "power_saving" in diagnostics:
        return EnergyTerms(float(diagnostics["c_mu"]), float(diagnostics["power_saving"]), "plant")
    if source == "plant" or energy.jet_velocity_m_s <= 0.0 or result.q_pa <= 0.0:
        return None
    from sim_plant.energetics import calibrated_energetics

    ratio = energy.jet_velocity_m_s / math.sqrt(2.0 * result.q_pa / energy.air_density_kg_m3)
    j = 1.0 if result.j is None else result.j
    terms = calibrated_energetics(_plant(plant_overrides or {}), j, result.duty_cycle, ratio)
    c_mu, power_saving = terms["c_mu"], terms["power_saving"]
    return EnergyTerms(c_mu, power_saving, "calibration")


def cost(objective: str, j: float, terms: EnergyTerms | None, gamma: float) -> float:
    """The ranking cost (lower is better): J, J + gamma C_mu, or 1 - P_s (1 for no effect, like J)."""
    if objective == "J":
        return j
    if terms is None:
        raise ConfigError(f"objective {objective!r} needs C_mu and P_s, which this evaluation lacks")
    if objective == "J + gamma*C_mu":
        return j + gamma * terms.c_mu
    return 1.0 - terms.power_saving


def describe(objective: str, gamma: float) -> str:
    """One line for reports and logs."""
    if objective == "J":
        return "J (the paper's cost)"
    if objective == "J + gamma*C_mu":
        return f"J + gamma C_mu with gamma = {gamma:g}"
    return "1 - P_s (net power saving, paper eq. 4.1)"
