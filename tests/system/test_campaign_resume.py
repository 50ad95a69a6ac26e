"""Killing a real ``lgpc campaign`` with SIGKILL at several points, then resuming it with the same command."""

from __future__ import annotations

import signal
import subprocess
from pathlib import Path

import pytest

from learner.store import CampaignStore
from tests.system.campaign_helpers import count_evaluations, kill_when, lgpc_command, write_config
from tests.unit.learner.campaign_fakes import snapshot

pytestmark = pytest.mark.system


def campaign(config: Path, store: Path) -> list[str]:
    return lgpc_command(
        "campaign",
        "--preset",
        "SIMFF",
        "--config",
        str(config),
        "--store",
        str(store),
        "--seed",
        "17",
        "--no-progress",
        "--no-render",
    )


def test___killed_at_several_points___resumes_to_the_uninterrupted_campaign(tmp_path: Path) -> None:
    config = write_config(tmp_path, window_s=4.0, generations=6, population=30)
    reference = tmp_path / "reference.sqlite"
    done = subprocess.run(campaign(config, reference), capture_output=True, timeout=300)
    assert done.returncode == 0, done.stderr.decode()[-2000:]
    total = count_evaluations(reference)
    assert total > 80

    store = tmp_path / "killed.sqlite"
    counts = []
    for fraction in (0.0, 0.1, 0.45, 0.8):
        process = subprocess.Popen(
            campaign(config, store), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
        )
        counts.append(kill_when(process, store, max(1, int(fraction * total)) if fraction else 0))
        assert process.returncode == -9
    assert counts == sorted(counts) and counts[-1] < total
    terminated = subprocess.Popen(campaign(config, store), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    kill_when(terminated, store, int(0.9 * total), signum=signal.SIGTERM)
    _, err = terminated.communicate(timeout=60)
    message = err.decode()[-3000:]
    assert terminated.returncode == 130 and b"run the same command again to resume" in err, message
    resumed = subprocess.run(campaign(config, store), capture_output=True, timeout=300)
    assert resumed.returncode == 0, resumed.stderr.decode()[-2000:]

    expected, got = CampaignStore(reference, create=False), CampaignStore(store, create=False)
    try:
        assert snapshot(got) == snapshot(expected)
        runs = [tuple(row) for row in got.query("SELECT status FROM runs ORDER BY run")]
        assert len(runs) >= 4 and runs[-1] == ("stopped",)
    finally:
        expected.close()
        got.close()
