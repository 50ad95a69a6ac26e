"""``lgpc rig`` against real loop processes (simulated DAQ): every subcommand, refusals included."""

from __future__ import annotations

import json
import re
import tomllib
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from learner.cli import main
from learner.client import LoopClient
from protocol.rig import RigConfig
from tests.system.loop_process import LoopProcess, loop_process

pytestmark = pytest.mark.system

FAST = ["--window-s", "0.5", "--settle-s", "0.1"]


def rig_toml(min_v_of_tap3: float = -10.0) -> str:
    """A rig file of 16 [[sensors]] tables with comments (the loop's default calibration otherwise)."""
    parts = ['# test rig\nname = "test-rig"\n\n']
    for i in range(16):
        low = min_v_of_tap3 if i == 2 else -10.0
        parts.append(
            f'# tap s{i + 1}\n[[sensors]]\nphysical_channel = "Dev1/ai{i}"\ngain_pa_per_v = 100.0\n'
            f"min_v = {low}\n\n"
        )
    return "".join(parts)


@pytest.fixture(scope="module")
def rig_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("rig") / "rig.toml"
    path.write_text(rig_toml())
    return path


@pytest.fixture(scope="module")
def loop(tmp_path_factory: pytest.TempPathFactory, rig_file: Path) -> Iterator[LoopProcess]:
    folder = tmp_path_factory.mktemp("loop")
    with loop_process(folder, "--unpaced", "--rig", str(rig_file), "--window-s", "0.5") as running:
        yield running


def lgpc(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    status = main(list(argv))
    captured = capsys.readouterr()
    return status, captured.out, captured.err


def test___status___state_lease_and_timing_without_the_lease(
    loop: LoopProcess, capsys: pytest.CaptureFixture[str]
) -> None:
    status, out, err = lgpc(capsys, "rig", "status", "--loop", loop.endpoint)
    assert status == 0, err
    assert f"loop {loop.endpoint}: IDLE" in out and "lease: free" in out and "unpaced clock" in out
    assert "all ticks since start:" in out


def test___run_expression___prints_j_duty_timing_and_a_trace_that_exists(
    loop: LoopProcess, capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    status, out, err = lgpc(capsys, "rig", "run", "H(h5/h8 - 0.622)", "--loop", loop.endpoint, *FAST)
    assert status == 0, err
    j = float(out.split("J = ")[1].split()[0])
    assert 0.5 < j < 0.9, out
    assert "duty: top 40.0 %, bottom 40.0 %, left 40.0 %, right 40.0 %" in out
    assert "timing: 1000 ticks (unpaced clock)" in out and "\nvalid\n" in out
    trace = out.split("trace: ")[1].split()[0]
    assert Path(trace).is_file()
    result_id = out.split("result id: ")[1].split()[0]
    copy = tmp_path / "copy.h5"
    fetched, out, err = lgpc(capsys, "rig", "trace", result_id, "--out", str(copy), "--loop", loop.endpoint)
    assert fetched == 0 and f"wrote {copy}" in out, err
    assert copy.read_bytes() == Path(trace).read_bytes()
    again, _, err = lgpc(capsys, "rig", "trace", result_id, "--out", str(copy), "--loop", loop.endpoint)
    assert again == 2 and "exists" in err, "never overwritten"
    missing, _, err = lgpc(
        capsys, "rig", "trace", "nope", "--out", str(tmp_path / "n.h5"), "--loop", loop.endpoint
    )
    assert missing == 2 and "no_trace" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "n.h5").exists() and not (tmp_path / "n.h5.part").exists()
    again, out, _ = lgpc(capsys, "rig", "status", "--loop", loop.endpoint)
    assert again == 0 and "lease: free" in out, "the session gave the lease back"


def test___run_laws_json___picks_the_lowest_mean_j_or_the_hash_given(
    loop: LoopProcess, capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    from learner.rig.laws import law_from_text

    laws = [law_from_text("H(h7 + h7)"), law_from_text("H(h5/h8 - 0.622)")]
    entries = [
        {
            "law_hash": law.content_hash(),
            "law": law.model_dump(mode="json"),
            "mean_j": j,
            "exact_expression": text,
            "simplified_expression": None,
        }
        for law, j, text in zip(laws, (0.7, 0.66), ("H(h7 + h7)", "H(h5/h8 - 0.622)"), strict=True)
    ]
    path = tmp_path / "laws.json"
    path.write_text(json.dumps({"meta": {}, "laws": entries}))
    status, out, err = lgpc(capsys, "rig", "run", str(path), "--loop", loop.endpoint, "--no-trace", *FAST)
    assert status == 0, err
    assert "H(h5/h8 - 0.622)" in out and "top 40.0 %" in out and "trace: none" in out
    pick = laws[0].content_hash()[:10]
    status, out, err = lgpc(capsys, "rig", "run", str(path), "--pick", pick, "--loop", loop.endpoint, *FAST)
    assert status == 0, err
    assert "top 33.3 %" in out


@pytest.mark.parametrize("suffix", [".csv", ".npy"])
def test___replay_file___drives_its_commands(
    loop: LoopProcess, capsys: pytest.CaptureFixture[str], tmp_path: Path, suffix: str
) -> None:
    commands = np.zeros((10, 4), dtype=np.uint8)
    commands[:3, 0] = 1
    commands[:5, 1:] = 1
    path = tmp_path / f"commands{suffix}"
    if suffix == ".npy":
        np.save(path, commands)
    else:
        path.write_text("top,bottom,left,right\n" + "\n".join(",".join(map(str, row)) for row in commands))
    status, out, err = lgpc(capsys, "rig", "replay", str(path), "--loop", loop.endpoint, *FAST)
    assert status == 0, err
    assert "duty: top 30.0 %, bottom 50.0 %, left 50.0 %, right 50.0 %" in out, out


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ("1,0,0,0\n0,2,0,0\n", "row 2 column 2 is 2.0; a command is 0 (OFF) or 1 (ON)"),
        ("1,0,0\n", "shape (1, 3)"),
        ("1,0,0,0\n1,0\n", "same number on every row"),
    ],
)
def test___bad_replay_file___one_line_and_nothing_sent(
    loop: LoopProcess, capsys: pytest.CaptureFixture[str], tmp_path: Path, content: str, message: str
) -> None:
    path = tmp_path / "bad.csv"
    path.write_text(content)
    status, _, err = lgpc(capsys, "rig", "replay", str(path), "--loop", loop.endpoint)
    assert status == 2 and message in err and len(err.strip().splitlines()) == 1


def test___zero___prints_then_writes_the_zeros_with_a_backup(
    loop: LoopProcess, capsys: pytest.CaptureFixture[str], rig_file: Path
) -> None:
    original = rig_file.read_text()
    status, out, err = lgpc(
        capsys, "rig", "zero", "--rig", str(rig_file), "--seconds", "0.5", "--loop", loop.endpoint
    )
    assert status == 0, err
    assert "not written; give --write" in out and rig_file.read_text() == original
    assert out.count("wind_off_zero_v 0.000000 -> ") == 16
    status, out, err = lgpc(
        capsys, "rig", "zero", "--rig", str(rig_file), "--seconds", "0.5", "--write", "--loop", loop.endpoint
    )
    assert status == 0, err
    backups = list(rig_file.parent.glob("rig.toml.*.bak"))
    assert len(backups) == 1 and backups[0].read_text() == original
    written = rig_file.read_text()
    assert "# tap s16" in written, "comments are kept"
    zeros = [s.wind_off_zero_v for s in RigConfig.model_validate(tomllib.loads(written)).sensors]
    # wind on in the simulation: mean Cp about -0.2 at q 137.8 Pa, gain 100 Pa/V -> about -0.28 V
    assert all(-0.4 < zero < -0.15 for zero in zeros), zeros
    rig_file.write_text(original)


def test___zero_with_another_rig_file___refused(
    loop: LoopProcess, capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    other = tmp_path / "other.toml"
    other.write_text(rig_toml().replace("gain_pa_per_v = 100.0", "gain_pa_per_v = 90.0"))
    status, _, err = lgpc(
        capsys, "rig", "zero", "--rig", str(other), "--seconds", "0.5", "--loop", loop.endpoint
    )
    assert status == 2 and "is not the loop's rig file" in err and not list(tmp_path.glob("*.bak"))


def test___check___all_taps_ok_on_the_simulated_rig(
    loop: LoopProcess, capsys: pytest.CaptureFixture[str], rig_file: Path
) -> None:
    status, out, err = lgpc(
        capsys, "rig", "check", "--rig", str(rig_file), "--seconds", "0.5", "--loop", loop.endpoint
    )
    assert status == 0, err
    assert "all 16 taps ok" in out and out.count(" ok\n") == 16


def test___lease_held_by_a_campaign___refused_until_taken_over(
    loop: LoopProcess, capsys: pytest.CaptureFixture[str]
) -> None:
    with LoopClient("test-campaign", timeout_s=10) as campaign:
        campaign.connect(loop.endpoint)
        campaign.hello()
        status, out, _ = lgpc(capsys, "rig", "status", "--loop", loop.endpoint)
        assert status == 0 and "lease: test-campaign" in out
        for command in (["run", "H(h7 + h7)"], ["abort"], ["reset"], ["check"]):
            status, _, err = lgpc(capsys, "rig", *command, "--loop", loop.endpoint)
            assert status == 2 and "the loop's lease is held by 'test-campaign'" in err, command
            assert len(err.strip().splitlines()) == 1
        status, out, err = lgpc(capsys, "rig", "abort", "--take-lease", "--loop", loop.endpoint)
        assert status == 0 and "aborted: nothing" in out, err


def test___unreachable_loop___one_line(capsys: pytest.CaptureFixture[str]) -> None:
    for command in (["status"], ["run", "H(h7)"]):
        status, _, err = lgpc(capsys, "rig", *command, "--loop", "tcp://127.0.0.1:9", "--timeout", "0.3")
        assert status == 2 and "no answer from tcp://127.0.0.1:9 within 0.3 s" in err
        assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    status, _, err = lgpc(capsys, "rig", "status", "--loop", "localhost:5")
    assert status == 2 and "give a ZeroMQ address" in err


def test___bad_law___one_line_before_contacting_the_loop(capsys: pytest.CaptureFixture[str]) -> None:
    status, _, err = lgpc(capsys, "rig", "run", "H(h5/h99)", "--loop", "tcp://127.0.0.1:9")
    assert status == 2 and "unknown name 'h99'" in err and len(err.strip().splitlines()) == 1


def test___watch___refreshes_the_status(loop: LoopProcess, capsys: pytest.CaptureFixture[str]) -> None:
    status, out, err = lgpc(
        capsys, "rig", "watch", "--count", "2", "--interval", "0.05", "--loop", loop.endpoint
    )
    assert status == 0, err
    assert out.count(f"loop {loop.endpoint}: ") == 2


def test___saturated_tap___flagged_then_fault_refuses_and_reset_clears(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rig = tmp_path / "rig.toml"
    rig.write_text(rig_toml(min_v_of_tap3=-0.2))  # the simulated tap s3 reads about -0.25 V
    with loop_process(tmp_path, "--unpaced", "--rig", str(rig)) as saturated:
        status, out, err = lgpc(
            capsys, "rig", "check", "--rig", str(rig), "--seconds", "0.5", "--loop", saturated.endpoint
        )
        assert status == 1, err
        assert "flagged: s3 saturated" in out and "the loop marked the measurement invalid" in out
        for _ in range(2):  # two more invalid results in a row: FAULT
            status, _, err = lgpc(
                capsys, "rig", "run", "H(h7 + h7)", "--baseline", "--loop", saturated.endpoint, *FAST
            )
            assert status == 2 and "the baseline is invalid: " in err and "saturated sensor" in err
        status, out, _ = lgpc(capsys, "rig", "status", "--loop", saturated.endpoint)
        assert status == 0 and "FAULT: " in out
        status, _, err = lgpc(capsys, "rig", "run", "H(h7 + h7)", "--loop", saturated.endpoint)
        assert status == 2 and "the loop is in FAULT (" in err and "`lgpc rig reset`" in err
        status, out, err = lgpc(capsys, "rig", "reset", "--loop", saturated.endpoint)
        assert status == 0 and "FAULT" in out and out.strip().endswith("IDLE"), err
        status, _, err = lgpc(capsys, "rig", "reset", "--loop", saturated.endpoint)
        assert status == 2 and "not in FAULT (state IDLE)" in err


def test___paced_loop___run_and_status(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    tolerant = ["--set", "max_missed_per_window=1000000", "--set", "fault_missed_per_window=1000000"]
    with loop_process(tmp_path, "--window-s", "0.3", *tolerant) as paced:  # a shared machine misses
        status, out, err = lgpc(
            capsys,
            "rig",
            "run",
            "H(h7 + h7)",
            "--loop",
            paced.endpoint,
            "--window-s",
            "0.3",
            "--settle-s",
            "0.1",
            "--no-trace",
        )
        assert status == 0, err
        assert "software clock" in out and "top 33.3 %" in out and "\nvalid\n" in out
        status, out, _ = lgpc(capsys, "rig", "status", "--loop", paced.endpoint)
        assert status == 0 and "software clock" in out
        assert "window ticks since start: 1600 ticks" in out  # 0.5 s baseline + 0.3 s law
        assert re.search(r"baseline: \w+, \d+ s old", out), out
        assert re.search(r"last window \(eval-\w+\): 600 ticks \(software clock\)", out), out
        commands = tmp_path / "c.csv"
        commands.write_text("1\n1\n0\n0\n")
        status, out, err = lgpc(
            capsys,
            "rig",
            "replay",
            str(commands),
            "--loop",
            paced.endpoint,
            "--window-s",
            "0.3",
            "--settle-s",
            "0.1",
            "--no-trace",
        )
        assert status == 0 and "top 50.0 %" in out, err
        status, out, err = lgpc(capsys, "rig", "check", "--seconds", "0.5", "--loop", paced.endpoint)
        assert status == 0 and "all 16 taps ok" in out, err + out
        status, out, err = lgpc(capsys, "rig", "watch", "--count", "1", "--loop", paced.endpoint)
        assert status == 0 and "software clock" in out, err
