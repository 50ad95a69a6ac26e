"""Damaged, empty and duplicated stores: one clear line, exit 2, no traceback, the file untouched."""

from __future__ import annotations

import hashlib
import random
import shutil
import sqlite3
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from learner.cli.app import run
from learner.errors import ConfigError, EvaluatorError, StoreError
from learner.evaluators.base import Companion, Completed, EvaluationTask, Timeline
from learner.export import salvage_campaign
from learner.store import CampaignStore
from learner.traces import encode_trace
from tests.unit.learner.campaign_fakes import FakeEvaluator, fake_result, run_campaign, small_config

TIMELINE = Timeline(0.1, 1.0, 1.0, 1.0)


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.fixture(scope="module")
def healthy(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A finished campaign with traces that span many pages, checkpointed into one file."""
    path = tmp_path_factory.mktemp("healthy") / "c.sqlite"
    config = small_config(traces={"short_s": 0.5}, stopping={"generations": 2})
    _, store, _ = run_campaign(config, 3, path)
    store.close()
    db = sqlite3.connect(path)
    db.execute("PRAGMA wal_checkpoint(TRUNCATE)")
    db.execute("PRAGMA journal_mode=DELETE")
    db.close()
    return path


def _pages(path: Path, table: str, kind: str | None = None) -> list[int]:
    db = sqlite3.connect(f"file:{path}?mode=ro", uri=True)
    try:
        sql = "SELECT pageno FROM dbstat WHERE name = ?" + ("" if kind is None else " AND pagetype = ?")
        return [row[0] for row in db.execute(sql, (table,) if kind is None else (table, kind))]
    finally:
        db.close()


def _root(path: Path, table: str) -> int:
    db = sqlite3.connect(f"file:{path}?mode=ro", uri=True)
    try:
        return int(db.execute("SELECT rootpage FROM sqlite_master WHERE name = ?", (table,)).fetchone()[0])
    finally:
        db.close()


def _garbage(path: Path, page: int, n_bytes: int = 4096) -> None:
    with path.open("r+b") as handle:
        handle.seek((page - 1) * 4096)
        handle.write(random.Random(page).randbytes(n_bytes))


def _damaged_copy(healthy: Path, tmp_path: Path, how: str) -> Path:
    """The issue's reproducers: garbage on the meta page, on a root page, 8 KB in trace pages."""
    path = tmp_path / f"{how}.sqlite"
    shutil.copy(healthy, path)
    if how == "trace_pages":
        overflow = _pages(healthy, "traces", "overflow")
        assert len(overflow) > 4, "the fixture needs traces that span pages"
        _garbage(path, overflow[len(overflow) // 2], 8192)
    else:
        _garbage(path, _root(healthy, how))
    return path


DAMAGE = ["meta", "individuals", "evaluations", "trace_pages"]


@pytest.mark.parametrize("how", DAMAGE)
def test___damaged_store___is_refused_before_anything_touches_it(
    healthy: Path, tmp_path: Path, how: str
) -> None:
    path = _damaged_copy(healthy, tmp_path, how)
    before = _digest(path)
    for create in (True, False):
        with pytest.raises(StoreError, match="is damaged") as caught:
            CampaignStore(path, create=create)
        assert str(path) in str(caught.value) and "export --salvage" in str(caught.value)
    assert _digest(path) == before


COMMANDS: dict[str, Callable[[Path, Path], list[str]]] = {
    "status": lambda store, out: ["status", str(store)],
    "export": lambda store, out: ["export", str(store), "--out", str(out)],
    "report": lambda store, out: ["report", str(store), "--out", str(out)],
    "learn": lambda store, out: ["learn", "--loop", "tcp://127.0.0.1:9", "--store", str(store),
                                 "--connect-timeout", "0.2"],
    "campaign": lambda store, out: ["campaign", "--store", str(store)],
}


@pytest.mark.parametrize("how", DAMAGE)
@pytest.mark.parametrize("command", sorted(COMMANDS))
def test___every_command_on_a_damaged_store___one_line_exit_2_file_unchanged(
    healthy: Path, tmp_path: Path, how: str, command: str, capsys: pytest.CaptureFixture[str]
) -> None:
    path = _damaged_copy(healthy, tmp_path, how)
    before = _digest(path)
    assert run(COMMANDS[command](path, tmp_path / "out")) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "Traceback" not in err
    assert str(path) in err and ("damaged" in err or "not a campaign store" in err)
    assert _digest(path) == before


@pytest.mark.parametrize("command", ["status", "export", "report"])
def test___reading_a_0_byte_file___exit_2_and_it_stays_0_bytes(
    tmp_path: Path, command: str, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "empty.sqlite"
    path.touch()
    assert run(COMMANDS[command](path, tmp_path / "out")) == 2
    assert "empty (0 bytes)" in capsys.readouterr().err
    assert path.stat().st_size == 0


def test___status_and_export___leave_a_healthy_store_byte_identical(
    healthy: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "c.sqlite"
    shutil.copy(healthy, path)
    before = _digest(path)
    assert run(["status", str(path)]) == 0
    assert run(["export", str(path), "--out", str(tmp_path / "out")]) == 0
    assert "best laws" in capsys.readouterr().out
    assert _digest(path) == before


@pytest.mark.parametrize("how", DAMAGE)
def test___salvage___exports_every_row_that_still_reads(healthy: Path, tmp_path: Path, how: str) -> None:
    path = _damaged_copy(healthy, tmp_path, how)
    before = _digest(path)
    salvaged = salvage_campaign(path, tmp_path / "out")
    assert _digest(path) == before
    kept = {table: counts[0] for table, counts in salvaged.counts.items()}
    intact = sqlite3.connect(healthy)
    total = {t: intact.execute(f"SELECT COUNT(*) FROM {t}").fetchone()[0] for t in kept}
    intact.close()
    damaged_table = {"trace_pages": "traces"}.get(how, how)
    for table, n in kept.items():
        if table != damaged_table:
            assert n == total[table], table
    assert kept[damaged_table] < total[damaged_table]
    assert CampaignStore(salvaged.path, create=False).meta() or damaged_table == "meta"


def test___salvage_command___writes_the_csv_files_of_what_it_saved(
    healthy: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = _damaged_copy(healthy, tmp_path, "trace_pages")
    out = tmp_path / "out"
    assert run(["export", str(path), "--out", str(out), "--salvage"]) == 0
    printed = capsys.readouterr().out
    assert "traces:" in printed and "unreadable" in printed
    assert (out / "salvaged.sqlite").is_file() and (out / "evaluations.csv").is_file()
    assert run(["export", str(path), "--out", str(out), "--salvage"]) == 2
    assert "already exists" in capsys.readouterr().err


def test___store_of_an_older_version___gains_result_ids_on_open(tmp_path: Path) -> None:
    path = tmp_path / "old.sqlite"
    store = CampaignStore(path)
    store.commit_evaluations([(_completed(0, "r0"), _context(0))])
    store.close()
    db = sqlite3.connect(path)
    db.executescript(
        "DROP INDEX evaluations_by_result_id; DROP INDEX companion_results_by_result_id;"
        "ALTER TABLE evaluations DROP COLUMN result_id; ALTER TABLE companion_results DROP COLUMN result_id;"
    )
    db.close()
    store = CampaignStore(path)
    store.commit_evaluations([(_completed(1, "r1"), _context(1))])
    store.commit_evaluations([(_completed(2, "r1"), _context(2))])
    assert sorted(store.recorded_evaluations()) == [0, 1]
    assert store.result_ids() == {"r1"}


# ----- a result delivered twice is stored once ---------------------------------------------


def _completed(index: int, result_id: str | None, companions: tuple[Companion, ...] = ()) -> Completed:
    task = EvaluationTask(index=index, kind="baseline", seed=index, timeline=TIMELINE)
    trace = encode_trace(np.full((10, 16), -0.2))
    return Completed(index, fake_result(task, None), trace, None, "loop", companions, result_id)


def _companion(result_id: str) -> Companion:
    task = EvaluationTask(index=99, kind="baseline", seed=99, timeline=TIMELINE)
    return Companion("tcp://rig", fake_result(task, None), result_id)


def _context(index: int) -> dict[str, object]:
    return {"kind": "baseline", "purpose": "baseline", "generation": 0, "seed": index}


def test___companions_delivered_again___each_result_id_is_stored_once(tmp_path: Path) -> None:
    store = CampaignStore(tmp_path / "c.sqlite")
    a, b, c = _companion("rb-a"), _companion("rb-b"), _companion("rb-c")
    store.commit_evaluations([(_completed(0, "r0", (a, a, b)), _context(0))])
    store.commit_evaluations([(_completed(1, "r1", (b, a, c)), _context(1))])
    rows = [tuple(r) for r in store.query("SELECT eval_idx, position, result_id FROM companion_results")]
    assert sorted(rows) == [(0, 0, "rb-a"), (0, 1, "rb-b"), (1, 0, "rb-c")]


def test___a_law_result_delivered_after_a_loop_restart___is_not_recorded_again(tmp_path: Path) -> None:
    store = CampaignStore(tmp_path / "c.sqlite")
    store.commit_evaluations([(_completed(0, "r0"), _context(0))])
    store.commit_evaluations([(_completed(3, "r0"), _context(3)), (_completed(4, "r4"), _context(4))])
    assert sorted(store.recorded_evaluations()) == [0, 4]
    assert store.result_ids() == {"r0", "r4"}


# ----- stops caused by the rig, and failed starts, can be resumed ----------------------------


class _BadRig(FakeEvaluator):
    """Every baseline is invalid while ``broken`` (missed deadlines on a paced loop)."""

    def __init__(self, broken: bool) -> None:
        super().__init__(invalid=lambda task: self.broken and task.kind == "baseline")
        self.broken = broken


def test___campaign_stopped_by_invalid_baselines___resumes_by_measuring_again(tmp_path: Path) -> None:
    path = tmp_path / "c.sqlite"
    config = small_config(refinements={"max_reruns": 3})
    with pytest.raises(EvaluatorError, match="invalid 4 times in this run"):
        run_campaign(config, 9, path, _BadRig(broken=True))
    with pytest.raises(EvaluatorError, match="invalid 4 times in this run"):
        run_campaign(config, 9, path, _BadRig(broken=True))
    result, store, rig = run_campaign(config, 9, path, _BadRig(broken=False))
    assert result.generations == 3
    baselines = [tuple(r) for r in store.query(
        "SELECT idx, valid FROM evaluations WHERE kind = 'baseline' AND generation = 0 ORDER BY idx"
    )]
    assert baselines == [(i, 0) for i in range(8)] + [(8, 1)]
    assert rig.sent[0].index == 8


def test___store_left_blank_by_a_failed_seeding___takes_the_corrected_configuration(tmp_path: Path) -> None:
    path = tmp_path / "c.sqlite"
    bad = small_config("SIPF", evolution={"population": 5, "tournament": 3})
    with pytest.raises(ConfigError, match="do not fit"):
        run_campaign(bad, 1, path)
    result, store, _ = run_campaign(small_config("SIPF", evolution={"population": 30}), 2, path)
    assert result.generations == 3
    assert store.meta()["campaign_seed"] == "2"
    with pytest.raises(StoreError, match="seed 2"):
        run_campaign(small_config("SIPF", evolution={"population": 30}), 3, path)


def test___store_killed_before_its_tables_existed___is_started_as_new(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "c.sqlite"
    db = sqlite3.connect(path)
    db.execute("PRAGMA journal_mode=WAL")
    db.close()
    assert path.stat().st_size > 0
    assert run(["status", str(path)]) == 2
    assert "not a campaign store" in capsys.readouterr().err
    command = ["learn", "--loop", "tcp://127.0.0.1:9", "--store", str(path), "--preset", "SIMFF",
               "--connect-timeout", "0.2"]
    assert run(command) == 2
    err = capsys.readouterr().err
    assert "did not answer" in err and "not a campaign store" not in err
