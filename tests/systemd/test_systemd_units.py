"""The shipped systemd units and example rig file: they load, verify, and match deploy.md."""

from __future__ import annotations

import os
import shutil
import subprocess
import sysconfig
from pathlib import Path

import pytest

from hw_drivers.nidaqmx_daq import NidaqmxDaq
from protocol.rig import RigConfig

REPO = Path(__file__).resolve().parents[2]
SYSTEMD = REPO / "systemd"
RIG_PATH = "/etc/lgpc/rig.toml"
LOOP_PATH = "/etc/lgpc/loop.toml"


def _unit(name: str) -> dict[str, dict[str, list[str]]]:
    """Sections -> key -> every value (systemd allows repeated keys), comments dropped."""
    sections: dict[str, dict[str, list[str]]] = {}
    current: dict[str, list[str]] = {}
    for raw in (SYSTEMD / name).read_text().splitlines():
        line = raw.strip()
        if not line or line.startswith(("#", ";")):
            continue
        if line.startswith("["):
            current = sections.setdefault(line.strip("[]"), {})
            continue
        key, _, value = line.partition("=")
        current.setdefault(key.strip(), []).append(value.strip())
    return sections


def _lgpc_executable() -> str | None:
    found = shutil.which("lgpc")
    if found:
        return found
    candidate = Path(sysconfig.get_path("scripts")) / "lgpc"
    return str(candidate) if candidate.exists() else None


def test___rig_example___validates_and_builds_a_nidaqmx_daq() -> None:
    rig = RigConfig.from_toml(SYSTEMD / "rig.example.toml")
    assert len(rig.sensors) == 16
    assert rig.q.kind == "pitot" and rig.q.pitot is not None
    assert rig.n_analog == 18
    assert rig.auxiliary_index("reservoir_pressure") == 17
    assert rig.valve_lines == [f"Dev1/port0/line{i}" for i in range(4)]
    assert NidaqmxDaq(rig).n_analog == 18


def test___loop_unit___notify_watchdog_realtime_limits_and_valves_off_after_stop() -> None:
    service = _unit("lgpc-loop.service")["Service"]
    assert service["Type"] == ["notify"]
    assert service["NotifyAccess"] == ["main"]
    assert service["WatchdogSec"] == ["3s"]
    assert service["Restart"] == ["on-failure"]
    assert service["LimitMEMLOCK"] == ["infinity"]
    assert int(service["LimitRTPRIO"][0]) >= 80
    assert service["TimerSlackNSec"] == ["1"]
    assert service["CPUAffinity"] == ["0 1"]
    assert "CPUSchedulingPolicy" not in service
    (start,) = service["ExecStart"]
    assert start.split() == [
        "/usr/local/bin/lgpc",
        "loop",
        "--config",
        LOOP_PATH,
        "--rig",
        RIG_PATH,
        "--daq",
        "nidaqmx",
    ]
    (stop_post,) = service["ExecStopPost"]
    assert stop_post.split() == ["/usr/local/bin/lgpc", "valves-off", "--rig", RIG_PATH]


def _seconds(value: str) -> float:
    assert value.endswith("s") and value[:-1].isdigit(), value
    return float(value[:-1])


def test___loop_example___validates_and_agrees_with_the_unit() -> None:
    from rt_loop.daemon.config import load_loop_config

    config = load_loop_config(SYSTEMD / "loop.example.toml")
    service = _unit("lgpc-loop.service")["Service"]
    assert config.daq == "nidaqmx"
    assert str(config.rig_file) == RIG_PATH
    unit_cpus = [int(c) for c in service["CPUAffinity"][0].split()]
    assert config.cpu in unit_cpus and len(unit_cpus) >= 2, "the companion needs a CPU beside the loop's"
    assert config.rt_priority <= int(service["LimitRTPRIO"][0])
    assert config.shutdown_timeout_s < _seconds(service["TimeoutStopSec"][0])
    state = Path("/var/lib") / service["StateDirectory"][0]
    assert config.spool_dir.parent == state and config.trace_dir.parent == state
    learner = _unit("lgpc-learner@.service")["Service"]
    assert f"LGPC_LOOP_ENDPOINT={config.endpoint}" in learner["Environment"]


def test___learner_unit___template_after_loop_off_its_core() -> None:
    unit = _unit("lgpc-learner@.service")
    assert unit["Unit"]["Wants"] == unit["Unit"]["After"] == ["lgpc-loop.service"]
    service = unit["Service"]
    assert service["Restart"] == ["on-failure"]
    assert service["CPUAffinity"] == ["0"]
    (start,) = service["ExecStart"]
    assert start.startswith("/usr/local/bin/lgpc learn --loop ")


def test___units___pass_systemd_analyze_verify_without_warnings() -> None:
    if shutil.which("systemd-analyze") is None:
        pytest.skip("no systemd-analyze; run tests/systemd/verify_units.sh (it installs systemd)")
    lgpc = _lgpc_executable()
    if lgpc is None:
        pytest.skip("no lgpc executable; `pip install -e .` then rerun")
    env = {**os.environ, "LGPC_BIN": lgpc}
    done = subprocess.run(
        ["bash", str(REPO / "tests" / "systemd" / "verify_units.sh")],
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    assert "units verified" in done.stdout
