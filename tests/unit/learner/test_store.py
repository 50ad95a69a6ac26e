"""The campaign store: identity, commits keyed by index, traces, clear errors for bad files."""

from __future__ import annotations

import sqlite3
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from learner.errors import StoreError
from learner.evaluators.base import Completed, EvaluationTask, Timeline
from learner.store import CampaignStore
from learner.traces import encode_trace
from tests.unit.learner.campaign_fakes import fake_result

TIMELINE = Timeline(0.1, 1.0, 1.0, 1.0)


def completed(index: int, with_trace: bool = True) -> Completed:
    task = EvaluationTask(index=index, kind="baseline", seed=index, timeline=TIMELINE)
    trace = encode_trace(np.full((10, 16), -0.2)) if with_trace else None
    return Completed(index, fake_result(task, None), trace, None, "test")


def context(index: int) -> dict[str, Any]:
    return {"kind": "baseline", "purpose": "baseline", "generation": 0, "seed": index}


def test___store___is_sqlite_in_wal_mode(tmp_path: Path) -> None:
    store = CampaignStore(tmp_path / "c.sqlite")
    assert store.query("PRAGMA journal_mode")[0][0] == "wal"
    assert store.initialise({"campaign_seed": "1"}) is True
    assert store.initialise({"campaign_seed": "2"}) is False
    assert store.meta()["campaign_seed"] == "1"


def test___commit___keeps_results_and_traces_by_index(tmp_path: Path) -> None:
    store = CampaignStore(tmp_path / "c.sqlite")
    store.commit_evaluations([(completed(0), context(0)), (completed(1, False), context(1))])
    recorded = store.recorded_evaluations()
    assert sorted(recorded) == [0, 1]
    assert recorded[0].result().kind == "baseline"
    blob = store.trace(0)
    assert blob is not None and np.allclose(blob.cp_array(), -0.2)
    assert store.trace(1) is None


def test___an_index_delivered_twice___is_committed_once_and_the_first_kept(tmp_path: Path) -> None:
    store = CampaignStore(tmp_path / "c.sqlite")
    store.commit_evaluations([(completed(0), context(0))])
    store.commit_evaluations([(completed(0, with_trace=False), context(0) | {"purpose": "again"})])
    assert len(store.recorded_evaluations()) == 1
    assert store.query("SELECT purpose FROM evaluations")[0][0] == "baseline"
    assert store.trace(0) is not None


def test___a_failed_commit___leaves_nothing_behind(tmp_path: Path) -> None:
    store = CampaignStore(tmp_path / "c.sqlite")
    store.commit_evaluations([(completed(0), context(0))])
    with pytest.raises(sqlite3.IntegrityError):
        store.commit_evaluations([(completed(5), context(5)), (completed(6), context(6) | {"kind": None})])
    assert sorted(store.recorded_evaluations()) == [0]
    assert store.trace(5) is None


def test___missing_or_foreign_files___are_clear_errors(tmp_path: Path) -> None:
    with pytest.raises(StoreError, match="does not exist"):
        CampaignStore(tmp_path / "none.sqlite", create=False)
    with pytest.raises(StoreError, match="directory"):
        CampaignStore(tmp_path / "no" / "such" / "c.sqlite")
    junk = tmp_path / "junk.sqlite"
    junk.write_bytes(b"this is not sqlite" * 100)
    with pytest.raises(StoreError, match="not a campaign store"):
        CampaignStore(junk)
    other = tmp_path / "other.sqlite"
    sqlite3.connect(other).execute("CREATE TABLE t (x)").connection.close()
    with pytest.raises(StoreError, match="not a campaign store"):
        CampaignStore(other, create=False)


def test___elapsed_time___sums_over_runs(tmp_path: Path) -> None:
    store = CampaignStore(tmp_path / "c.sqlite")
    store.begin_run("first", "fake")
    store.touch_run("stopped")
    store.close()
    store = CampaignStore(tmp_path / "c.sqlite")
    first = store.query("SELECT elapsed_s FROM runs")[0][0]
    assert first > 0
    store.begin_run("second", "fake")
    assert store.elapsed_s() >= first
    assert [tuple(r) for r in store.query("SELECT command FROM runs ORDER BY run")] == [
        ("first",),
        ("second",),
    ]


class _InterruptAfterBegin:
    """A connection that raises KeyboardInterrupt (SIGTERM's handler) right after BEGIN runs."""

    def __init__(self, db: sqlite3.Connection) -> None:
        self.db = db
        self.armed = True

    def execute(self, sql: str, *parameters: Any) -> Any:
        cursor = self.db.execute(sql, *parameters)
        if sql == "BEGIN IMMEDIATE" and self.armed:
            self.armed = False
            raise KeyboardInterrupt
        return cursor

    def __getattr__(self, name: str) -> Any:
        return getattr(self.db, name)


def test___interrupt_right_after_begin___rolled_back_and_the_run_status_still_written(tmp_path: Path) -> None:
    store = CampaignStore(tmp_path / "c.sqlite")
    store.begin_run("first", "fake")
    real = store._db
    store._db = _InterruptAfterBegin(real)  # type: ignore[assignment]
    with pytest.raises(KeyboardInterrupt):
        store.touch_run()
    store._db = real
    store.touch_run("interrupted")
    assert [tuple(r) for r in store.query("SELECT status FROM runs")] == [("interrupted",)]
    store.close()
