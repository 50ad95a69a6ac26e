"""Energy-aware objectives: J, J + gamma C_mu and 1 - P_s, with C_mu from the plant or a calibration."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from learner.config import CampaignConfig, EnergyConfig, merge_tables, validate_config
from learner.engine import Campaign
from learner.errors import ConfigError
from learner.evaluators.base import EvaluationTask, Timeline
from learner.evaluators.inprocess import InProcessEvaluator
from learner.objective import EnergyTerms, cost, energy_terms
from learner.presets import preset_data
from learner.store import CampaignStore
from protocol.results import EvaluationResult
from sim_plant.config import PlantConfig
from tests.unit.learner.campaign_fakes import SMALL, FakeEvaluator, fake_result, run_campaign, table


def result(duty: float, j: float = 0.7, diagnostics: dict[str, float] | None = None) -> EvaluationResult:
    task = EvaluationTask(index=1, kind="baseline", seed=1, timeline=Timeline(0.1, 1.0, 1.0, 1.0))
    base = fake_result(task, j)
    return base.model_copy(update={"duty_cycle": [duty] * 4, "diagnostics": diagnostics or {}})


def config(objective: str, **energy: object) -> CampaignConfig:
    data = merge_tables(preset_data("SIMFF"), SMALL)
    data = merge_tables(data, {"objective": objective, "energy": energy, "stopping": {"generations": 2}})
    return validate_config(data)


def test___plant_energetics___are_taken_as_the_result_carries_them() -> None:
    terms = energy_terms(result(0.3, diagnostics={"c_mu": 0.0096, "power_saving": 0.15}), EnergyConfig())
    assert terms == EnergyTerms(0.0096, 0.15, "plant")


def test___calibration___gives_c_mu_and_p_s_from_duty_cycles_and_the_jet_velocity() -> None:
    plant = PlantConfig()
    u_inf = math.sqrt(2.0 * 137.8 / 1.225)
    energy = EnergyConfig(jet_velocity_m_s=2.0 * u_inf)
    terms = energy_terms(result(0.5, j=0.7), energy)
    assert terms is not None and terms.source == "calibration"
    assert terms.c_mu == pytest.approx(plant.jet_area_ratio * 0.5 * 4.0)
    delta = plant.drag_coefficient(1.0) - plant.drag_coefficient(0.7)
    expected = (delta - plant.jet_area_ratio * 0.5 * 8.0) / plant.drag_coefficient(1.0)
    assert terms.power_saving == pytest.approx(expected)
    assert energy_terms(result(0.0, j=1.0), energy) == EnergyTerms(0.0, 0.0, "calibration")


def test___without_calibration_or_plant_data___there_is_no_c_mu() -> None:
    assert energy_terms(result(0.5), EnergyConfig()) is None
    plant_only = EnergyConfig(c_mu_source="plant", jet_velocity_m_s=20.0)
    assert energy_terms(result(0.5), plant_only) is None
    diagnostics = {"c_mu": 0.01, "power_saving": 0.1}
    calibration = EnergyConfig(c_mu_source="calibration", jet_velocity_m_s=15.0)
    assert energy_terms(result(0.5, diagnostics=diagnostics), calibration).source == "calibration"  # type: ignore[union-attr]


def test___costs___of_the_three_objectives() -> None:
    terms = EnergyTerms(0.01, 0.2, "plant")
    assert cost("J", 0.66, None, 10.0) == 0.66
    assert cost("J + gamma*C_mu", 0.66, terms, 10.0) == pytest.approx(0.76)
    assert cost("P_s", 0.66, terms, 10.0) == pytest.approx(0.8)
    with pytest.raises(ConfigError, match="needs C_mu"):
        cost("P_s", 0.66, None, 10.0)


def test___calibration_source_without_velocity___is_a_config_error() -> None:
    with pytest.raises(ConfigError, match="jet_velocity_m_s > 0"):
        config("J", c_mu_source="calibration")
    with pytest.raises(ConfigError, match="objective"):
        config("C_mu")


@pytest.mark.parametrize("objective", ["J", "J + gamma*C_mu", "P_s"])
def test___ranking_cost___is_the_mean_objective_of_each_laws_evaluations(
    tmp_path: Path, objective: str
) -> None:
    campaign_config = config(objective, gamma=25.0)
    store = CampaignStore(tmp_path / "c.sqlite")
    Campaign(campaign_config, 4, store, InProcessEvaluator(), render_expressions=False).run()
    rows = table(store, "SELECT generation, merge_key, cost FROM rankings WHERE status = 'evaluated'")
    assert rows
    for generation, merge_key, ranked in rows:
        query = "SELECT result_json FROM evaluations WHERE merge_key = ? AND valid = 1 AND generation <= ?"
        results = [json.loads(row[0]) for row in store.query(query, (merge_key, generation))]
        d = [r["diagnostics"] for r in results]
        if objective == "J":
            values = [r["j"] for r in results]
        elif objective == "P_s":
            values = [1.0 - x["power_saving"] for x in d]
        else:
            values = [r["j"] + 25.0 * x["c_mu"] for r, x in zip(results, d, strict=True)]
        assert ranked == pytest.approx(sum(values) / len(values), rel=1e-12)


def test___energy_objective_on_a_rig_without_calibration___stops_before_any_law(tmp_path: Path) -> None:
    evaluator = FakeEvaluator()
    with pytest.raises(ConfigError, match="jet_velocity_m_s"):
        run_campaign(config("P_s"), 3, tmp_path / "c.sqlite", evaluator)
    assert all(task.kind == "baseline" for task in evaluator.sent)


def test___energy_objective_on_a_rig___uses_the_jet_velocity_calibration(tmp_path: Path) -> None:
    energy = EnergyConfig(jet_velocity_m_s=22.0)
    _, store, _ = run_campaign(config("J + gamma*C_mu", jet_velocity_m_s=22.0), 3, tmp_path / "c.sqlite")
    row = table(
        store,
        "SELECT r.cost, r.n_evaluations, r.merge_key FROM rankings r WHERE r.status = 'evaluated'"
        " AND r.n_evaluations = 1 AND r.generation = 1 LIMIT 1",
    )[0]
    ((text,),) = [
        tuple(r) for r in store.query("SELECT result_json FROM evaluations WHERE merge_key = ?", (row[2],))
    ]
    evaluated = EvaluationResult.model_validate_json(text)
    terms = energy_terms(evaluated, energy)
    assert terms is not None and terms.source == "calibration"
    assert evaluated.j is not None
    assert row[0] == pytest.approx(evaluated.j + 10.0 * terms.c_mu)
