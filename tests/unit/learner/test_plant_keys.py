"""Plant keys explain themselves: every key documented with symbol, unit and meaning; one-line errors."""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest

from learner.cli import main
from learner.errors import ConfigError
from learner.plant_config import resolve_plant
from learner.plant_keys import PLANT_KEYS, plant_keys_markdown, plant_keys_toml
from learner.presets import load_config
from sim_plant.config import PlantCatalog, PlantConfig

ROOT = Path(__file__).resolve().parents[3]


def test___every_plant_key___has_symbol_unit_and_meaning() -> None:
    assert set(PLANT_KEYS) == set(PlantConfig.model_fields)
    assert all(unit and meaning for _, unit, meaning in PLANT_KEYS.values())


def test___docs_sim_plant___carry_the_generated_table() -> None:
    assert plant_keys_markdown() in (ROOT / "docs" / "sim_plant.md").read_text()


def test___lgpc_config_plant___is_a_valid_plant_table_of_the_defaults(
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert main(["config", "--plant"]) == 0
    out = capsys.readouterr().out
    assert out == plant_keys_toml()
    assert "electronic_noise_cp = 0.0045  # [Cp] e_n: white electronic noise std per tap" in out
    assert PlantCatalog.from_mapping(tomllib.loads(out)["plant"]).resolve() == PlantConfig()


def test___campaign_plant___names_a_file_and_a_variant(tmp_path: Path) -> None:
    (tmp_path / "plant.toml").write_text("[plant]\nps_bar = 3.0\n[plant.variants.low]\nps_bar = 1.8\n")
    config = tmp_path / "c.toml"
    config.write_text('[plant]\nfile = "plant.toml"\nvariant = "low"\n[plant.overrides]\ntau_c_s = 0.00025\n')
    plant = load_config(config, "SIMFF").plant
    assert plant.overrides == {"ps_bar": 1.8, "tau_c_s": 0.00025} and plant.file is None
    assert "plant.toml variant low" in plant.source
    bistable = tmp_path / "b.toml"
    bistable.write_text('[plant]\nvariant = "bistable"\n')
    assert load_config(bistable, "SIMFF").plant.overrides == {"bistable": True}


@pytest.mark.parametrize(
    ("table", "message"),
    [
        ('[plant]\nfile = "plant.toml"\nvariant = "nope"\n', "unknown plant variant 'nope'"),
        ('[plant]\nfile = "missing.toml"\n', "plant file"),
        ("[plant.overrides]\ne_n = 1\n", "e_n: unknown key; did you mean electronic_noise_cp"),
        ("[plant]\nvariants = {}\n", "plant.variants: unknown key; did you mean variant?"),
        ("[plant.overrides]\ntau_c_s = -1\n", "tau_c_s: Input should be greater than 0 (got -1)"),
    ],
)
def test___bad_plant_in_a_campaign___one_line_naming_the_key(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], table: str, message: str
) -> None:
    (tmp_path / "plant.toml").write_text("[plant]\nps_bar = 3.0\n")
    config = tmp_path / "c.toml"
    config.write_text(table)
    status = main(
        ["campaign", "--preset", "SIMFF", "--config", str(config), "--store", str(tmp_path / "s.sqlite")]
    )
    err = capsys.readouterr().err
    assert status == 2 and message in err, err
    assert len(err.strip().splitlines()) == 1 and "http" not in err and "pydantic" not in err


def test___variant_errors___name_the_variant_key(tmp_path: Path) -> None:
    path = tmp_path / "p.toml"
    path.write_text("[plant.variants.low]\nps_barr = 1.8\n")
    with pytest.raises(ConfigError, match=r"plant.variants.low.ps_barr: unknown key; did you mean ps_bar\?"):
        resolve_plant(path, "low")
