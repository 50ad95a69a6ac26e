"""``lgpc dashboard`` as a user runs it: bad input is one clear line, exit 2; it serves and stops cleanly."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import urllib.request
from collections.abc import Iterator
from pathlib import Path

import pytest

from learner.dashboard.command import TOKEN_ENV, choose_token, is_loopback, listen
from learner.errors import LearnerError
from tests.unit.learner.campaign_fakes import run_campaign, small_config


@pytest.fixture(scope="module")
def store_path(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("dashboard-cli") / "campaign.sqlite"
    _, store, _ = run_campaign(small_config(), 1, path)
    store.close()
    return path


def _lgpc(*args: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "learner.cli", *args], capture_output=True, text=True, timeout=120, env=env
    )


def _one_clear_line(done: subprocess.CompletedProcess[str], *fragments: str) -> None:
    assert done.returncode == 2, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in done.stderr, done.stderr
    assert lines[0].startswith("lgpc dashboard: error: ")
    for fragment in fragments:
        assert fragment in lines[0]


@pytest.fixture
def busy_port() -> Iterator[int]:
    holder = socket.socket()
    holder.bind(("127.0.0.1", 0))
    holder.listen(1)
    yield holder.getsockname()[1]
    holder.close()


def test___store_that_does_not_exist___one_line_exit_2(tmp_path: Path) -> None:
    _one_clear_line(_lgpc("dashboard", "--store", str(tmp_path / "none.sqlite")), "does not exist")


def test___loop_that_does_not_answer___one_line_exit_2(store_path: Path, busy_port: int) -> None:
    silent = socket.socket()
    silent.bind(("127.0.0.1", 0))
    try:
        endpoint = f"tcp://127.0.0.1:{silent.getsockname()[1]}"
        done = _lgpc("dashboard", "--store", str(store_path), "--loop", endpoint, "--loop-timeout", "0.5")
    finally:
        silent.close()
    _one_clear_line(done, endpoint, "did not answer a status request within 0.5 s")


def test___port_in_use___one_line_exit_2(store_path: Path, busy_port: int) -> None:
    done = _lgpc("dashboard", "--store", str(store_path), "--port", str(busy_port))
    _one_clear_line(done, f"port {busy_port}", "in use", "--port 0")


def test___non_loopback_host_without_token___is_refused(store_path: Path) -> None:
    env = {k: v for k, v in os.environ.items() if k != TOKEN_ENV}
    done = _lgpc("dashboard", "--store", str(store_path), "--host", "0.0.0.0", env=env)
    _one_clear_line(done, "not a loopback address", TOKEN_ENV)


def test___choose_token___rules() -> None:
    assert choose_token("127.0.0.1", False, {}) is None
    generated = choose_token("127.0.0.1", True, {})
    assert generated is not None and len(generated) >= 20
    assert choose_token("127.0.0.1", True, {}) != generated
    assert choose_token("0.0.0.0", False, {TOKEN_ENV: "x" * 16}) == "x" * 16
    with pytest.raises(LearnerError, match="not a loopback address"):
        choose_token("192.168.1.5", True, {})
    with pytest.raises(LearnerError, match="shorter than 16"):
        choose_token("127.0.0.1", True, {TOKEN_ENV: "short"})


def test___is_loopback___names_and_addresses() -> None:
    assert (
        is_loopback("localhost")
        and is_loopback("127.0.0.1")
        and is_loopback("127.1.2.3")
        and is_loopback("::1")
    )
    assert not is_loopback("0.0.0.0") and not is_loopback("rig-a") and not is_loopback("10.0.0.1")


def test___listen___bad_port_and_busy_port_are_learner_errors(busy_port: int) -> None:
    with pytest.raises(LearnerError, match=r"0\.\.65535"):
        listen("127.0.0.1", 70000)
    with pytest.raises(LearnerError, match="in use"):
        listen("127.0.0.1", busy_port)


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT])
def test___serving___prints_its_url_answers_and_stops_on_a_signal(store_path: Path, signum: int) -> None:
    process = subprocess.Popen(
        [sys.executable, "-m", "learner.cli", "dashboard", "--store", str(store_path), "--port", "0"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert process.stdout is not None
        line = process.stdout.readline()
        assert "read-only" in line, line
        url = line.split(" on ", 1)[1].split(" ", 1)[0]
        with urllib.request.urlopen(url + "api/snapshot", timeout=30) as response:
            snapshot = json.loads(response.read())
        assert snapshot["campaign"]["stopped"]["reason"] == "reached 3 generations"
        process.send_signal(signum)
        _, err = process.communicate(timeout=30)
    finally:
        if process.poll() is None:
            process.kill()
            process.wait(10)
    assert process.returncode == 0, err
    assert "Traceback" not in err and "dashboard stopped" in err


def test___non_positive_loop_timeout___one_line_exit_2(store_path: Path) -> None:
    done = _lgpc("dashboard", "--store", str(store_path), "--loop-timeout", "0")
    _one_clear_line(done, "--loop-timeout and --loop-poll are seconds above 0")
