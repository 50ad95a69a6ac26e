"""The ``lgpc`` command line: presets, clear errors (no traceback), export, status, hand-over to the loop."""

from __future__ import annotations

import json
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from learner.cli import main

TINY = """
[evolution]
population = 8
tournament = 3
[timeline]
settle_s = 0.05
window_s = 0.2
baseline_window_s = 0.2
rest_s = 0.1
[refinements]
reevaluate_top = 2
reevaluations = 2
[stopping]
generations = 2
"""


def test___config___prints_the_full_default_toml(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["config", "--preset", "siso"]) == 0
    data = tomllib.loads(capsys.readouterr().out)
    assert data["preset"] == "SISO" and data["laws"]["inputs"][-1] == "s'4"
    assert data["evolution"]["population"] == 50


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("[evolution]\npopulaton = 3\n", "evolution.populaton: unknown key"),
        ("[timeline]\nwindow_s = -1\n", "timeline.window_s: Input should be greater than 0"),
        ("[laws]\ninputs = ['h99']\n", "unknown input 'h99'"),
        ("[evolution\n", "not valid TOML"),
    ],
)
def test___bad_config___is_one_clear_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], text: str, message: str
) -> None:
    config = tmp_path / "c.toml"
    config.write_text(text)
    status = main(
        ["campaign", "--preset", "SIMFF", "--config", str(config), "--store", str(tmp_path / "s.sqlite")]
    )
    err = capsys.readouterr().err
    assert status == 2 and message in err and "Traceback" not in err


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["campaign", "--preset", "NOPE", "--store", "{tmp}/s.sqlite"], "unknown preset 'NOPE'"),
        (["campaign", "--config", "{tmp}/none.toml", "--store", "{tmp}/s.sqlite"], "does not exist"),
        (["campaign", "--preset", "SIMFF", "--store", "{tmp}/no/dir/s.sqlite"], "does not exist; create it"),
        (["campaign", "--store", "{tmp}/s.sqlite"], "give --preset NAME or --config FILE"),
        (["export", "{tmp}/none.sqlite", "--out", "{tmp}/x"], "does not exist"),
        (["status", "{tmp}/none.sqlite"], "does not exist"),
        (
            ["learn", "--loop", "localhost:5", "--preset", "SIMFF", "--store", "{tmp}/s.sqlite"],
            "ZeroMQ address",
        ),
        (
            ["campaign", "--preset", "SIMFF", "--workers", "0", "--store", "{tmp}/s.sqlite"],
            "at least 1 worker",
        ),
    ],
)
def test___bad_arguments___are_one_clear_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], argv: list[str], message: str
) -> None:
    status = main([part.format(tmp=tmp_path) for part in argv])
    err = capsys.readouterr().err
    assert status == 2 and message in err and "Traceback" not in err


def test___unreachable_loop___is_a_clear_error(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    config = tmp_path / "c.toml"
    config.write_text(TINY)
    status = main(
        [
            "learn",
            "--loop",
            "tcp://127.0.0.1:9",
            "--preset",
            "SIMFF",
            "--config",
            str(config),
            "--store",
            str(tmp_path / "s.sqlite"),
            "--connect-timeout",
            "0.3",
            "--no-progress",
        ]
    )
    err = capsys.readouterr().err
    assert status == 2 and "did not answer within 0.3 s" in err and "Traceback" not in err


def test___campaign_export_and_status___work_together(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    config = tmp_path / "c.toml"
    config.write_text(TINY)
    store = tmp_path / "s.sqlite"
    argv = [
        "campaign",
        "--preset",
        "SIMFF",
        "--config",
        str(config),
        "--store",
        str(store),
        "--seed",
        "4",
        "--no-progress",
    ]
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "reached 2 generations" in out and "best laws of generation 2" in out
    assert main(argv) == 0, "running it again resumes the finished campaign"
    assert main(["export", str(store), "--out", str(tmp_path / "x")]) == 0
    header = (tmp_path / "x" / "evaluations.csv").read_text().splitlines()[0].split(",")
    assert {"idx", "law_hash", "j", "seed", "valid", "duty_cycle_line0"} <= set(header)
    laws = json.loads((tmp_path / "x" / "laws.json").read_text())
    assert laws["laws"] and all(law["exact_expression"] for law in laws["laws"])
    assert (tmp_path / "x" / "rankings.csv").is_file() and (tmp_path / "x" / "individuals.csv").is_file()
    capsys.readouterr()
    assert main(["status", str(store)]) == 0
    out = capsys.readouterr().out
    assert "seed 4" in out and "generation 2: best J" in out and "2 runs" in out
    assert re.search(
        r"generation 1: best J [0-9.]+, \d+ evaluations so far; \d+ distinct commands, \d+ constant", out
    )
    assert "timing of every window: " in out and "windows rejected" in out
    assert "       timing: " in out and "lateness p99.9 <= " in out


def test___report___without_the_reports_module_is_a_clear_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    store = tmp_path / "s.sqlite"
    store.write_bytes(b"")
    monkeypatch.setitem(sys.modules, "learner.report", None)
    assert main(["report", str(store)]) == 2
    assert "reports are not available" in capsys.readouterr().err


def test___loop_and_valves_off___hand_over_to_the_loop_process() -> None:
    code = "import sys; from learner.cli import main; main(sys.argv[1:])"
    result = subprocess.run(
        [sys.executable, "-c", code, "valves-off", "--help"], capture_output=True, text=True, timeout=60
    )
    assert result.returncode == 0 and "valves-off" in result.stdout


def test___learner_package___imports_nothing_heavy() -> None:
    code = (
        "import sys, learner, learner.cli; "
        "heavy = ('sympy', 'matplotlib', 'dask', 'distributed', 'numba'); "
        "print(sorted(m for m in heavy if m in sys.modules))"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert result.stdout.strip() == "[]"
