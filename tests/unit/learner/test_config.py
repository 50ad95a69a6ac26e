"""Campaign configuration: the paper's defaults, unknown keys and bad values named, TOML round trip."""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

import pytest

from learner.config import CampaignConfig, toml_dumps, validate_config
from learner.errors import ConfigError
from learner.presets import load_config, preset_config, preset_data, preset_names, preset_toml
from protocol.law import OPERATOR_NAMES


def test___simff_defaults___are_the_paper_table() -> None:
    config = preset_config("SIMFF")
    evolution = config.evolution
    assert (evolution.population, evolution.tournament, evolution.elitism) == (50, 7, 1)
    assert (evolution.replication, evolution.crossover, evolution.mutation) == (0.1, 0.5, 0.4)
    laws = config.laws
    assert (laws.min_instructions, laws.max_instructions, laws.n_constants) == (5, 30, 6)
    assert (laws.constant_low, laws.constant_high) == (-1.0, 1.0)
    assert laws.operators == list(OPERATOR_NAMES) == ["+", "-", "*", "/", "sin", "cos", "tanh", "log10"]
    timeline = config.timeline
    assert (timeline.settle_s, timeline.window_s, timeline.rest_s) == (0.5, 10.0, 1.0)
    assert timeline.baseline_every_generation
    refinements = config.refinements
    assert (refinements.reevaluate_top, refinements.reevaluations) == (5, 5)
    assert refinements.pre_evaluation and refinements.pre_evaluation_s == 1.0
    assert config.traces.short_s == 1.0


@pytest.mark.parametrize(
    ("data", "named"),
    [
        ({"populaton": 3}, "evolution.populaton: unknown key"),
        ({"laws": {"inputz": ["h1"]}}, "laws.inputz: unknown key"),
        ({"timeline": {"window": 3}}, "timeline.window: unknown key"),
        ({"refinements": {"pre_evaluate": False}}, "refinements.pre_evaluate: unknown key"),
        ({"stopping": {"max_generations": 3}}, "stopping.max_generations: unknown key"),
        ({"colour": "red"}, "colour: unknown key"),
        ({"seeding": {"expressions": [{"expresion": "h1"}]}}, "seeding.expressions.0.expresion: unknown key"),
    ],
)
def test___unknown_key___is_an_error_naming_it(data: dict[str, Any], named: str) -> None:
    base = preset_data("SIMFF")
    if "populaton" in data:
        base["evolution"] = data
    else:
        base.update(data)
    with pytest.raises(ConfigError) as info:
        validate_config(base)
    assert named in str(info.value)


@pytest.mark.parametrize(
    ("section", "values", "message"),
    [
        ("evolution", {"crossover": 0.6}, "must sum to 1"),
        ("evolution", {"tournament": 60}, "tournament (60) exceeds population (50)"),
        ("evolution", {"elitism": 50}, "elitism (50) must be below population"),
        ("evolution", {"population": 1}, "evolution.population"),
        ("laws", {"min_instructions": 40}, "min_instructions (40) exceeds max_instructions (30)"),
        ("laws", {"inputs": ["h10"]}, "inputs[0]: unknown input 'h10'"),
        ("laws", {"operators": ["exp"]}, "operators[0] = 'exp' is not an operator"),
        ("laws", {"n_outputs": 2}, "laws.n_outputs"),
        ("timeline", {"baseline_window_s": 5.0}, "baseline_window_s (5.0) is shorter than window_s"),
        ("timeline", {"window_s": -1.0}, "timeline.window_s"),
        ("stopping", {"generations": 0}, "no stopping criterion bounds the campaign"),
        ("refinements", {"harmonic_equivalence": "maybe"}, "refinements.harmonic_equivalence"),
        (
            "plant",
            {"overrides": {"ps_barr": 4.0}},
            "plant.overrides: ps_barr: unknown key; did you mean ps_bar?",
        ),
    ],
)
def test___bad_value___is_an_error_saying_what_to_change(
    section: str, values: dict[str, Any], message: str
) -> None:
    data = preset_data("SIMFF")
    data[section] = {**data.get(section, {}), **values}
    with pytest.raises(ConfigError) as info:
        validate_config(data)
    assert message in str(info.value)


@pytest.mark.parametrize("name", preset_names())
def test___preset_toml___round_trips_to_the_same_config(name: str) -> None:
    text = preset_toml(name)
    assert validate_config(tomllib.loads(text)) == preset_config(name)


def test___toml_dumps___writes_nested_tables_and_arrays_of_tables() -> None:
    data = {"a": 1, "b": {"c": [1.5, "x"], "d": True}, "e": [{"f": "g"}, {"f": "h"}]}
    assert tomllib.loads(toml_dumps(data)) == data


def test___config_file___overrides_the_preset(tmp_path: Path) -> None:
    path = tmp_path / "c.toml"
    path.write_text('preset = "SIMO"\n[evolution]\npopulation = 20\n')
    config = load_config(path)
    assert config.preset == "SIMO" and config.evolution.population == 20
    assert config.laws.min_instructions == 20


def test___conflicting_presets___are_an_error(tmp_path: Path) -> None:
    path = tmp_path / "c.toml"
    path.write_text('preset = "SIMO"\n')
    with pytest.raises(ConfigError, match="conflicts with preset"):
        load_config(path, "SIMFF")


def test___missing_or_broken_file___is_a_clear_error(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="does not exist"):
        load_config(tmp_path / "nope.toml", "SIMFF")
    bad = tmp_path / "bad.toml"
    bad.write_text("[evolution\n")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_config(bad, "SIMFF")


def test___unknown_preset___lists_the_known_ones() -> None:
    with pytest.raises(ConfigError, match="use one of SIPF, SIMFF"):
        load_config(None, "SIMXX")


def test___fingerprint___ignores_stopping_but_not_evolution() -> None:
    config = preset_config("SIMFF")
    longer = config.model_copy(update={"stopping": config.stopping.model_copy(update={"generations": 9})})
    assert longer.fingerprint() == config.fingerprint()
    bigger = CampaignConfig.model_validate(
        {**config.model_dump(), "evolution": {**config.evolution.model_dump(), "population": 40}}
    )
    assert bigger.fingerprint() != config.fingerprint()
