"""Packing the configuration: the per-tap shapes and derived coefficients of the note."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim_plant import layout as L
from sim_plant.config import PlantConfig


def test___mean_map___is_rescaled_to_mean_minus_cb0_with_low_pressure_on_top() -> None:
    c = L.mean_map(PlantConfig())
    assert c.mean() == pytest.approx(-0.20)
    assert c[0] < c[3]  # s1 (top) below s4 (bottom): the paper's top-down asymmetry


def test___fast_response_weights___follow_the_distance_to_each_edge() -> None:
    wr = L.fast_response_weights(PlantConfig())
    assert wr[0, 0] == pytest.approx(0.6 * math.exp(-0.1 / 0.12))
    assert wr[3, 1] == pytest.approx(1.0 * math.exp(-0.1 / 0.12))
    half = 0.350 / (2 * 0.297)
    assert wr[12, 2] == pytest.approx(0.8 * math.exp(-(half - 0.45 * 0.350 / 0.297) / 0.12))
    assert wr[12, 2] > wr[12, 3]  # s13 sits at +y, near the left edge


def test___shapes___carry_the_gains_of_the_note() -> None:
    config = PlantConfig()
    shapes = L.pack_shapes(config)
    z = np.asarray(config.tap_z)
    y = np.asarray(config.tap_y)
    np.testing.assert_allclose(shapes[L.S_BZ], 0.006 * 2 * (z - 0.5))
    np.testing.assert_allclose(shapes[L.S_BY], 0.03 * y / 0.3)
    level = 0.6 + 0.8 * np.exp(-((z / 0.45) ** 2)) * (1 - 0.6 * (2 * y) ** 2)
    level[2] *= 1.5
    level[3] *= 0.8
    np.testing.assert_allclose(shapes[L.S_AN], 0.03 * level)
    np.testing.assert_allclose(shapes[L.S_KS], shapes[L.S_KE0 : L.S_KE0 + 4].sum(axis=0), rtol=1e-12)


def test___parameters___are_the_literal_euler_factors() -> None:
    p = L.pack_parameters(PlantConfig())
    assert p[L.P_K_X] == pytest.approx(1.25)
    assert p[L.P_K_J] == pytest.approx(1.25)
    assert p[L.P_K_FRONT] == pytest.approx(0.125e-3 / (math.pi * 9e-3 / 2))
    beta = (4.0 / 1.4 - 1) * 2.25 / 0.15
    assert p[L.P_BETA_DT] == pytest.approx(0.5e-3 * beta)
    assert p[L.P_N_ALPHA] == pytest.approx(math.exp(-2 * math.pi * 80 * 0.5e-3))
    assert p[L.P_FIR0 + 7] == pytest.approx(0.316374)


def test___symmetric_fir___is_flagged_for_the_folded_path() -> None:
    _, xi = L.initial_state(PlantConfig(), False)
    assert xi[L.I_FIR_SYMMETRIC] == 1
    _, xi = L.initial_state(PlantConfig(fir_taps=(0.2, 0.5, 0.3)), False)
    assert xi[L.I_FIR_SYMMETRIC] == 0
