"""Energetics: C_D from J and the A_e / P_s terms of the paper's equation 4.1."""

from __future__ import annotations

import pytest

from sim_plant.config import PlantConfig
from sim_plant.energetics import energetics


def test___paper_optimum___reproduces_its_a_e_and_p_s() -> None:
    """With J = 0.664 and the jet power implied by A_e = 2.841, P_s comes out at the paper's 0.146."""
    config = PlantConfig()
    delta = 0.30 - config.drag_coefficient(0.664)
    jet_power = delta / 2.841
    e = energetics(config, 0.664, m=9.609e-3 / config.jet_area_ratio, v3=jet_power / config.jet_area_ratio)
    assert e["c_mu"] == pytest.approx(9.609e-3)
    assert e["drag_coefficient"] == pytest.approx(0.30 * (0.33 + 0.67 * 0.664))
    assert e["drag_coefficient_unforced"] == pytest.approx(0.30)
    assert e["actuation_efficiency"] == pytest.approx(2.841)
    assert e["power_saving"] == pytest.approx(0.146, abs=0.001)
    assert e["jet_power_coefficient"] == pytest.approx(jet_power)


def test___no_blowing___has_no_efficiency_and_zero_saving() -> None:
    e = energetics(PlantConfig(), 1.0, 0.0, 0.0)
    assert "actuation_efficiency" not in e
    assert e["power_saving"] == 0.0 and e["c_mu"] == 0.0


def test___drag_increase___gives_negative_efficiency() -> None:
    e = energetics(PlantConfig(), 1.4, 0.7, 0.5)
    assert e["delta_drag_coefficient"] < 0 and e["actuation_efficiency"] < 0 and e["power_saving"] < 0
