"""``python -m rt_loop``: argument parsing, configuration errors, valves-off."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from hw_drivers.base import DaqNotFoundError
from protocol.rig import RigConfig
from rt_loop.daemon.main import EXIT_CONFIG, EXIT_DAQ, EXIT_OK, main


def test___print_config___merges_flags_and_sets(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code = main(
        [
            "loop",
            "--unpaced",
            "--no-realtime",
            "--rest-s",
            "0",
            "--window-s",
            "2",
            "--seed",
            "4",
            "--spool-dir",
            str(tmp_path),
            "--set",
            "queue_depth=6",
            "--set",
            "feedback_sensors=[1,4]",
            "--print-config",
        ]
    )
    assert code == EXIT_OK
    printed = json.loads(capsys.readouterr().out)
    loop = printed["loop"]
    assert loop["paced"] is False and loop["realtime"] is False and loop["rest_s"] == 0.0
    assert loop["window_s"] == 2.0 and loop["sim_seed"] == 4 and loop["queue_depth"] == 6
    assert loop["feedback_sensors"] == [1, 4] and loop["spool_dir"] == str(tmp_path)
    assert len(printed["rig"]["sensors"]) == 16


@pytest.mark.parametrize(
    "argv",
    [
        ["loop", "--set", "queue_depth=1", "--print-config"],
        ["loop", "--set", "no_such_key=1", "--print-config"],
        ["loop", "--set", "novalue", "--print-config"],
        ["loop", "--config", "/nonexistent/lgpc.toml", "--print-config"],
        ["loop", "--daq", "nidaqmx", "--unpaced", "--print-config"],
    ],
)
def test___bad_configuration___exits_2_with_a_message(
    argv: list[str], capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(argv) == EXIT_CONFIG
    assert "configuration error" in capsys.readouterr().err


def test___bad_rig_file___exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rig = tmp_path / "rig.toml"
    rig.write_text('valve_lines = ["Dev1/port0/line0"]\n')
    assert main(["loop", "--rig", str(rig), "--print-config"]) == EXIT_CONFIG
    assert "valve lines" in capsys.readouterr().err


def test___valves_off_on_the_simulated_daq___succeeds(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["valves-off", "--daq", "sim"]) == EXIT_OK
    assert "OFF (sim)" in capsys.readouterr().out


def test___unknown_command___is_an_argparse_error() -> None:
    with pytest.raises(SystemExit) as exit_info:
        main(["launch"])
    assert exit_info.value.code == 2


def test___nidaqmx_without_the_driver___exits_3_and_suggests_sim(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    pytest.importorskip("nidaqmx")
    from hw_drivers import nidaqmx_daq

    try:
        nidaqmx_daq.drive_valves_off(RigConfig.model_validate({}))
    except DaqNotFoundError:
        pass
    else:
        pytest.skip("an NI-DAQmx driver is installed here; this test needs a machine without one")
    assert main(["valves-off", "--daq", "nidaqmx"]) == EXIT_DAQ
    assert "--daq sim" in capsys.readouterr().err
    loop = subprocess.run(
        [
            sys.executable,
            "-m",
            "rt_loop",
            "loop",
            "--daq",
            "nidaqmx",
            "--no-realtime",
            "--spool-dir",
            str(tmp_path),
            "--endpoint",
            "tcp://127.0.0.1:*",
        ],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert loop.returncode == EXIT_DAQ
    assert "--daq sim" in loop.stderr


@pytest.mark.parametrize("flag", ["--spool-dir", "--trace-dir"])
def test___unwritable_spool_or_trace_dir___exits_2_before_ready_naming_it(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], flag: str
) -> None:
    blocker = tmp_path / "plain-file"
    blocker.write_text("a file, not a directory")
    ready = tmp_path / "ready"
    other = "--trace-dir" if flag == "--spool-dir" else "--spool-dir"
    code = main(
        [
            "loop",
            "--unpaced",
            "--no-realtime",
            "--endpoint",
            "tcp://127.0.0.1:*",
            flag,
            str(blocker / "sub"),
            other,
            str(tmp_path / "ok"),
            "--ready-file",
            str(ready),
        ]
    )
    assert code == EXIT_CONFIG and not ready.exists()
    err = capsys.readouterr().err
    assert f"{blocker / 'sub'} is not writable" in err and flag in err
