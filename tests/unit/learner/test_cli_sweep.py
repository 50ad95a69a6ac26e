"""``lgpc sweep``: the periodic-forcing reference from the command line, its CSV, figure and errors."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest

from learner.cli import main


def test___sweep___writes_csv_and_figure_and_says_where(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out_csv, png = tmp_path / "sweep.csv", tmp_path / "sweep.png"
    code = main(
        [
            "sweep",
            "--cases",
            "all",
            "--st-min",
            "6",
            "--st-max",
            "8",
            "--seeds",
            "1",
            "--rest-s",
            "0.1",
            "--settle-s",
            "0",
            "--window-s",
            "0.3",
            "--baseline-window-s",
            "0.3",
            "--csv",
            str(out_csv),
            "--figure",
            str(png),
            "--set",
            "ps_bar=4.5",
        ]
    )
    assert code == 0
    printed = capsys.readouterr().out
    assert "best: St_H" in printed
    assert f"results go to {out_csv.resolve()}" in printed
    assert "unforced (valves OFF, same timeline and seeds): mean Cp = -" in printed
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with open(out_csv) as handle:
        assert len(list(csv.DictReader(handle))) == 3 + 2


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--seeds", "0"], "at least 1"),
        (["--variant", "nope"], "unknown plant variant"),
        (["--set", "nonsense"], "NAME=VALUE"),
        (["--set", "tau_c_s=-1"], "--set tau_c_s: Input should be greater than 0 (got -1)"),
        (
            ["--set", "e_n=0.009"],
            "--set e_n: unknown key; did you mean electronic_noise_cp (the model's e_n)?",
        ),
        (["--cases", "all", "--duties", "120"], "not in (0, 1)"),
        (["--cases", "all", "--st-min", "3", "--st-max", "1"], "empty"),
    ],
)
def test___bad_sweep_arguments___one_line_exit_2(
    argv: list[str], message: str, capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    assert main(["sweep", *argv, "--csv", str(tmp_path / "x.csv")]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1 and "http" not in err
    assert not (tmp_path / "x.csv").exists()


@pytest.mark.parametrize(
    ("table", "message"),
    [
        ("[plant]\nps_bar = -2\n", "plant file"),
        ("[plant.variants.low]\nps_barr = 1.8\n", "plant.variants.low.ps_barr: unknown key"),
        ("[plant.variants.low]\nps_bar = 'x'\n", "plant.variants.low.ps_bar: Input should be a valid number"),
    ],
)
def test___bad_plant_file___names_the_key_in_one_line(
    table: str, message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    plant = tmp_path / "plant.toml"
    plant.write_text(table)
    argv = ["sweep", "--plant-config", str(plant), "--variant", "low", "--csv", str(tmp_path / "x.csv")]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1 and "http" not in err
