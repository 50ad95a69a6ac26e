"""PlantConfig: the note's defaults, validation with clear messages, named variants from data."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from pydantic import ValidationError

from sim_plant.config import PlantCatalog, PlantConfig, load_plant_config


def test___defaults___are_the_notes_values() -> None:
    c = PlantConfig()
    assert (c.u_inf_m_s, c.height_m, c.width_m, c.dt_s, c.n_substeps) == (15.0, 0.297, 0.350, 0.5e-3, 4)
    assert (c.tau_c_s, c.tau_cc_s, c.tau_x_s, c.tau_xc_s) == (0.2e-3, 0.3e-3, 0.1e-3, 0.25e-3)
    assert (c.x_on, c.x_span, c.tau_r_s, c.rho_v, c.v_ref_m_s, c.tau_j_s) == (
        0.25,
        0.5,
        2e-3,
        1.25,
        21.0,
        0.1e-3,
    )
    assert (c.v_a_m_s, c.v_br_m_s, c.coanda_radius_m, c.k_f, c.tau_det_s) == (15.0, 60.0, 9e-3, 1.0, 0.8e-3)
    assert (c.tau_q_s, c.tau_qr_s, c.w_qs, c.tau_del_s, c.f_r_hz, c.zeta_r) == (
        0.6e-3,
        0.5e-3,
        0.05,
        4e-3,
        360.0,
        0.12,
    )
    assert (c.ps_bar, c.ps_nom_bar, c.p0c_bar, c.tau_s_s) == (4.0, 4.0, 1.4, 0.15)
    assert (c.sigma_a, c.l_a, c.d_a, c.g_mf, c.k_p) == (10.0, 10.0, 3.0, 4.0, 52.0)
    assert (c.tau_ms_s, c.q_f, c.g_f, c.zeta_b, c.sigma_b, c.sigma_d, c.tau_dr_s) == (
        0.1,
        0.7,
        1.0,
        0.25,
        1.0,
        0.001,
        5.0,
    )
    assert (c.bistable, c.alpha_w, c.d_w, c.k_w, c.c_w, c.a_w) == (False, 10.0, 0.9, 60.0, 0.06, 0.03)
    assert (c.c_b0, c.c_a, c.a2_ref, c.c_f, c.c_bt, c.d_sat) == (0.20, 0.12, 1.25, 0.3, 0.0713, 0.057)
    assert (c.a_b, c.a_z, c.a_y, c.a_f, c.a_fr, c.g_r, c.a_n) == (0.07, 0.006, 0.03, 0.02, 2.0, 0.25, 0.03)
    assert (c.lambda_r, c.n_fd, c.f_cn_hz, c.rho_n, c.electronic_noise_cp) == (0.12, 1, 80.0, 0.3, 0.0045)
    assert c.valve_delay_samples == 2
    assert len(c.fir_taps) == 15 and math.isclose(sum(c.fir_taps), 1.0, abs_tol=1e-9)
    assert c.noise_tap_factors[2] == 1.5 and c.noise_tap_factors[3] == 0.8
    assert c.tap_z[:4] == (0.90, 0.63, 0.37, 0.10) and c.tap_y[12:] == (0.45, 0.45, -0.45, -0.45)


def test___derived_quantities___match_the_note() -> None:
    c = PlantConfig()
    assert c.jet_area_ratio == pytest.approx(0.01245, abs=5e-6)
    assert sum(c.edge_weights) == pytest.approx(1.0)
    assert c.strouhal(1000.0 / 3.0) == pytest.approx(6.6)
    assert c.drag_coefficient(1.0) == pytest.approx(0.30)


def test___unknown_key___is_rejected_with_its_name() -> None:
    with pytest.raises(ValidationError, match="tau_c_ms"):
        PlantConfig(tau_c_ms=1.0)  # type: ignore[call-arg]


def test___config___is_frozen() -> None:
    with pytest.raises(ValidationError):
        PlantConfig().ps_bar = 3.0  # type: ignore[misc]


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"tau_c_s": 0.0}, "greater than 0"),
        ({"tau_c_s": -1e-3}, "greater than 0"),
        ({"rho_n": 1.5}, "less than or equal to 1"),
        ({"ps_bar": float("nan")}, "finite"),
        ({"tap_y": (0.0,) * 15}, "one per tap"),
        ({"fir_taps": (0.5, -0.5)}, "non-zero DC gain"),
        ({"p0c_bar": 5.0}, "must exceed p0c_bar"),
        ({"tau_x_s": 0.05e-3}, "unstable"),
        ({"f_r_hz": 5000.0}, "too high"),
        ({"n_substeps": 0}, "greater than or equal to 1"),
        ({"valve_delay_samples": -1}, "greater than or equal to 0"),
    ],
)
def test___invalid_value___is_rejected_with_a_message(overrides: dict[str, object], message: str) -> None:
    with pytest.raises(ValidationError, match=message):
        PlantConfig(**overrides)


def test___with_overrides___validates_and_keeps_the_rest() -> None:
    c = PlantConfig().with_overrides(ps_bar=3.0)
    assert c.ps_bar == 3.0 and c.tau_c_s == 0.2e-3
    with pytest.raises(ValidationError, match="psbar"):
        PlantConfig().with_overrides(psbar=3.0)


def test___catalog___resolves_declared_and_builtin_variants() -> None:
    catalog = PlantCatalog.from_mapping({"d_a": 2.0, "variants": {"low_supply": {"ps_bar": 1.8}}})
    assert catalog.resolve("low_supply").ps_bar == 1.8
    assert catalog.resolve("low_supply").d_a == 2.0
    assert catalog.resolve("bistable").bistable is True
    assert catalog.resolve().d_a == 2.0
    assert "low_supply" in catalog.names and "default" in catalog.names


def test___catalog___unknown_variant_lists_the_known_ones() -> None:
    with pytest.raises(KeyError, match="known variants: bistable, default"):
        PlantCatalog().resolve("nope")


def test___catalog___invalid_variant_is_rejected_at_load() -> None:
    with pytest.raises(ValidationError, match="plant variant 'bad' is invalid"):
        PlantCatalog(variants={"bad": {"tau_c_s": -1.0}})


def test___toml___variant_is_loaded_without_code(tmp_path: Path) -> None:
    path = tmp_path / "plant.toml"
    path.write_text("[plant]\nsigma_d = 0.002\n[plant.variants.strong]\nps_bar = 6.0\nbistable = true\n")
    config = load_plant_config(path, "strong")
    assert (config.ps_bar, config.bistable, config.sigma_d) == (6.0, True, 0.002)
    assert load_plant_config(None) == PlantConfig()
