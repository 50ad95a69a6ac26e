"""Helpers of the campaign system tests: run ``lgpc`` as a real process, watch its store."""

from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

TINY_CAMPAIGN = """
[evolution]
population = {population}
tournament = 5
[timeline]
settle_s = 0.1
window_s = {window_s}
baseline_window_s = {window_s}
rest_s = {rest_s}
[refinements]
reevaluate_top = 3
reevaluations = 3
[stopping]
generations = {generations}
"""


def write_config(
    folder: Path, window_s: float = 2.0, rest_s: float = 0.5, generations: int = 4, population: int = 16
) -> Path:
    """A small SIMFF override file."""
    path = folder / "campaign.toml"
    path.write_text(
        TINY_CAMPAIGN.format(window_s=window_s, rest_s=rest_s, generations=generations, population=population)
    )
    return path


def lgpc_command(*args: str) -> list[str]:
    """``lgpc ARGS`` as this interpreter runs it."""
    return [sys.executable, "-m", "learner.cli", *args]


def count_evaluations(store: Path) -> int:
    """Committed evaluations (0 while the store has no table yet)."""
    if not store.exists():
        return 0
    try:
        with sqlite3.connect(f"file:{store}?mode=ro", uri=True, timeout=5.0) as db:
            return int(db.execute("SELECT COUNT(*) FROM evaluations").fetchone()[0])
    except sqlite3.OperationalError:
        return 0


def kill_when(
    process: subprocess.Popen[bytes],
    store: Path,
    at_least: int,
    timeout_s: float = 120.0,
    signum: int = signal.SIGKILL,
) -> int:
    """SIGKILL ``process`` once the store exists and holds ``at_least`` evaluations; return the count."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if process.poll() is not None:
            raise AssertionError(
                f"the campaign ended (status {process.returncode}) before {at_least} evaluations"
            )
        count = count_evaluations(store)
        if count >= at_least and store.exists():
            os.kill(process.pid, signum)
            process.wait(30)
            return count
        time.sleep(0.001)
    process.kill()
    raise AssertionError(f"no {at_least} evaluations within {timeout_s} s")


def wait_for(predicate: object, timeout_s: float, interval_s: float = 0.005) -> None:
    """Poll ``predicate()`` until true; AssertionError after ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    while not predicate():  # type: ignore[operator]
        if time.monotonic() > deadline:
            raise AssertionError(f"condition not met within {timeout_s} s")
        time.sleep(interval_s)
