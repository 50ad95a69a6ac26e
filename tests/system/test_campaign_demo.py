"""``lgpc demo`` end to end: loop process, short SIMFF campaign over ZeroMQ, J vs J*, valves OFF (slow)."""

from __future__ import annotations

import subprocess

import pytest

from tests.system.campaign_helpers import lgpc_command

pytestmark = [pytest.mark.slow, pytest.mark.system]


def test___demo___runs_the_campaign_through_the_loop_and_stops_it_cleanly() -> None:
    done = subprocess.run(
        lgpc_command(
            "demo", "--population", "10", "--generations", "2", "--sweep-seeds", "1", "--no-progress"
        ),
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    out = done.stdout
    assert "J* (best periodic forcing" in out and "best laws of generation 2" in out
    assert "J - J* =" in out and "valves OFF" in out and "exit status 0" in out
