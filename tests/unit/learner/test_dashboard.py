"""The dashboard's data side: read-only store reader, panels' views, the hub's deltas, the app's routes."""

from __future__ import annotations

import hashlib
import json
import math
import sqlite3
from collections.abc import Iterator
from pathlib import Path

import h5py
import numpy as np
import pytest

from learner.dashboard.app import TOKEN_COOKIE, TOKEN_HEADER, Access, build_app
from learner.dashboard.campaign import CampaignReader, eta_seconds, stopping_progress
from learner.dashboard.hub import Cursor, Hub, clean
from learner.dashboard.views import (
    LATENESS_EDGES_US,
    current_evaluation,
    evaluation_detail,
    lateness_histogram,
)
from learner.errors import StoreError
from learner.evaluators.base import Completed, EvaluationTask, Timeline
from learner.export import best_laws
from learner.store import CampaignStore
from learner.traces import encode_trace
from protocol.law import LawSpec
from tests.unit.learner.campaign_fakes import FakeEvaluator, fake_result, law_j, run_campaign, small_config
from tests.unit.learner.dashboard_server import Client, serving

SOURCE = "tcp://127.0.0.1:5560"
TONE_HZ = 100.0


class TracingEvaluator(FakeEvaluator):
    """A fake evaluator whose law results carry a short trace (a 100 Hz tone, square commands) and an
    HDF5 trace file with per-tick lateness, as a local loop's results do."""

    def __init__(self, folder: Path) -> None:
        super().__init__()
        self.folder = folder

    def collect(self, timeout_s: float) -> list[Completed]:
        done = []
        for completed in super().collect(timeout_s):
            if completed.result.kind != "law":
                done.append(Completed(completed.index, completed.result, completed.short_trace, None, SOURCE))
                continue
            n = 2000
            t = np.arange(n) / 2000.0
            cp = -0.2 + 0.05 * np.sin(2 * np.pi * TONE_HZ * t)[:, None] * np.ones((1, 16))
            commands = np.zeros((n, 4), dtype=np.uint8)
            commands[(np.arange(n) // 10) % 2 == 0, :] = 1
            path = self.folder / f"trace-{completed.index}.h5"
            with h5py.File(path, "w") as handle:
                handle.create_dataset("lateness_us", data=np.r_[np.full(100, 70.0), np.full(n, 3.0)])
                handle.attrs["window_start"] = 100
                handle.attrs["window_samples"] = n
            result = completed.result.model_copy(
                update={"trace_ref": str(path), "diagnostics": {"c_mu": 0.012}}
            )
            done.append(Completed(completed.index, result, encode_trace(cp, commands), None, SOURCE))
        return done


@pytest.fixture(scope="module")
def store_path(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("dashboard")
    path = folder / "campaign.sqlite"
    _, store, _ = run_campaign(small_config(), 3, path, TracingEvaluator(folder))
    store.close()
    return path


@pytest.fixture
def reader(store_path: Path) -> Iterator[CampaignReader]:
    opened = CampaignReader(store_path)
    yield opened
    opened.close()


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


# ----- the reader --------------------------------------------------------------------------


def test___missing_store___is_one_clear_error(tmp_path: Path) -> None:
    with pytest.raises(StoreError, match="does not exist; give the --store FILE"):
        CampaignReader(tmp_path / "none.sqlite")


def test___file_that_is_not_a_store___is_refused(tmp_path: Path) -> None:
    other = tmp_path / "other.sqlite"
    with sqlite3.connect(other) as db:
        db.execute("CREATE TABLE t (x)")
    with pytest.raises(StoreError, match="is not a campaign store"):
        CampaignReader(other)
    text = tmp_path / "notes.txt"
    text.write_text("not a database at all, but long enough to be read as a header" * 4)
    with pytest.raises(StoreError, match="is not a campaign store"):
        CampaignReader(text)


def test___reading_everything___leaves_the_store_file_unchanged_and_cannot_write(store_path: Path) -> None:
    before = _digest(store_path)
    reader = CampaignReader(store_path)
    try:
        reader.summary()
        for row in reader.evaluations_after(-1):
            evaluation_detail(reader, row["idx"])
        current_evaluation(reader)
        with pytest.raises(sqlite3.OperationalError, match="readonly"):
            reader._db.execute("INSERT INTO meta(key, value) VALUES ('x', 'y')")
    finally:
        reader.close()
    assert _digest(store_path) == before


def test___open_reader___does_not_block_the_campaign_writer(store_path: Path, tmp_path: Path) -> None:
    copy = tmp_path / "copy.sqlite"
    copy.write_bytes(store_path.read_bytes())
    reader = CampaignReader(copy)
    try:
        reader.summary()
        reader.changed()
        writer = sqlite3.connect(copy, timeout=0, isolation_level=None)
        writer.execute("PRAGMA journal_mode=WAL")
        writer.execute("BEGIN IMMEDIATE")
        writer.execute("INSERT OR REPLACE INTO meta(key, value) VALUES ('dashboard_test', '1')")
        writer.execute("COMMIT")
        writer.close()
        assert reader.changed()
        assert not reader.changed()
    finally:
        reader.close()


def test___evaluations_after___are_incremental_and_in_index_order(reader: CampaignReader) -> None:
    everything = reader.evaluations_after(-1)
    assert [row["idx"] for row in everything] == list(range(len(everything)))
    assert reader.evaluations_after(everything[-1]["idx"]) == []
    assert reader.evaluations_after(4) == everything[5:]
    assert everything[0]["kind"] == "baseline" and everything[0]["j"] is None
    assert all(row["committed_ms"] > 1.6e12 for row in everything)


def test___summary___matches_lgpc_status_best_laws_and_the_stop(
    reader: CampaignReader, store_path: Path
) -> None:
    summary = reader.summary()
    store = CampaignStore(store_path, create=False)
    try:
        expected = best_laws(store, 5)
        count = store.query("SELECT COUNT(*) AS n FROM evaluations")[0]["n"]
    finally:
        store.close()
    shown = summary["best_laws"]
    assert [law["law_hash"] for law in shown] == [law["law_hash"] for law in expected]
    assert [law["cost"] for law in shown] == [law["cost"] for law in expected]
    assert all("H(" in law["expression"] for law in shown)
    assert summary["evaluations"] == count
    assert summary["stopped"] == {"generation": 3, "reason": "reached 3 generations"}
    assert summary["stopping"] == [{"name": "generations", "text": "3 of 3 generations", "fraction": 1.0}]
    assert summary["eta_s"] == 0.0
    assert [g["generation"] for g in summary["generations"]] == [1, 2, 3]


def test___stopping_progress___reports_every_configured_criterion() -> None:
    generations = [
        {"generation": g, "best_cost": cost, "n_evaluations": 10 * g, "ranked": True}
        for g, cost in ((1, 0.9), (2, 0.85), (3, 0.85), (4, 0.849))
    ]
    items = stopping_progress(
        {
            "generations": 10,
            "target_j": 0.5,
            "no_improvement_generations": 3,
            "min_improvement": 0.01,
            "max_evaluations": 200,
            "max_wall_time_s": 100.0,
        },
        generations,
        40,
        25.0,
    )
    by_name = {item["name"]: item for item in items}
    assert by_name["generations"]["fraction"] == 0.4
    assert by_name["target_j"]["fraction"] is None and "0.8490" in by_name["target_j"]["text"]
    assert by_name["no_improvement_generations"]["text"] == "2 of 3 generations without improvement"
    assert by_name["max_evaluations"]["fraction"] == 0.2
    assert by_name["max_wall_time_s"]["fraction"] == 0.25


def test___eta___from_the_generation_limit_at_the_current_rate_within_the_wall_budget() -> None:
    generations = [
        {"generation": g, "best_cost": 0.9, "n_evaluations": 20 * g, "ranked": True} for g in (1, 2)
    ]
    assert eta_seconds({"generations": 5}, generations, 40, 10.0, 60.0, False) == pytest.approx(60.0)
    assert (
        eta_seconds({"generations": 5, "max_wall_time_s": 30.0}, generations, 40, 10.0, 60.0, False) == 20.0
    )
    assert eta_seconds({"max_evaluations": 100}, generations, 40, 10.0, 120.0, False) == pytest.approx(30.0)
    assert eta_seconds({"target_j": 0.5}, generations, 40, 10.0, 60.0, False) is None
    assert eta_seconds({"generations": 5}, generations, 40, 10.0, None, False) is None
    assert eta_seconds({"generations": 5}, generations, 40, 10.0, 60.0, True) == 0.0


# ----- the views -----------------------------------------------------------------------------


def test___evaluation_detail___trace_commands_and_a_spectrum_peaking_at_the_tone(
    reader: CampaignReader,
) -> None:
    law = next(row for row in reader.evaluations_after(-1) if row["kind"] == "law")
    detail = evaluation_detail(reader, law["idx"])
    assert detail is not None and detail["trace"] is not None and detail["spectra"] is not None
    assert detail["trace"]["n_samples"] == 2000 and len(detail["trace"]["t_ms"]) == 2000
    assert sorted(detail["trace"]["cp"]) == sorted(f"s{i}" for i in range(1, 17))
    assert detail["trace"]["commands"]["top"][:12] == [1] * 10 + [0] * 2
    f = np.asarray(detail["spectra"]["f_hz"])
    s1 = np.asarray(detail["spectra"]["cp"]["s1"])
    assert f[np.argmax(s1)] == pytest.approx(TONE_HZ, abs=1.0)
    command = np.asarray(detail["spectra"]["command"])
    assert f[np.argmax(command)] == pytest.approx(100.0, abs=1.0)
    assert detail["expression"] is not None and "H(" in detail["expression"]  # may open with named t1 = ...
    assert evaluation_detail(reader, 10**6) is None


def test___evaluation_without_trace___has_a_detail_without_trace(reader: CampaignReader) -> None:
    baseline = reader.evaluations_after(-1)[0]
    detail = evaluation_detail(reader, baseline["idx"])
    assert detail is not None and detail["kind"] == "baseline" and detail["expression"] is None


def test___current_evaluation___is_the_latest_law_with_taps_duty_commands_and_c_mu(
    reader: CampaignReader,
) -> None:
    view = current_evaluation(reader)
    latest_law = max(row["idx"] for row in reader.evaluations_after(-1) if row["kind"] == "law")
    assert view is not None and view["idx"] == latest_law
    assert len(view["taps"]) == 16 and view["taps"][0] == {"name": "s1", "y": 0.0, "z": 0.9}
    assert view["duty_cycle"] == [0.3] * 4 and view["c_mu"] == 0.012
    assert view["commands"] is not None and len(view["commands"]["lines"]) == 4
    assert len(view["commands"]["t_ms"]) == 200 and view["commands"]["t_ms"][-1] == pytest.approx(999.5)


def test___lateness_histogram___counts_the_window_ticks_of_the_latest_trace_file(
    reader: CampaignReader,
) -> None:
    histogram = lateness_histogram(reader, SOURCE)
    assert histogram is not None and histogram["ticks"] == 2000
    assert sum(histogram["counts"]) == 2000
    assert histogram["counts"][0] == 2000
    assert len(histogram["labels_us"]) == len(LATENESS_EDGES_US) - 1 and histogram["labels_us"][-1] == ">5000"
    assert lateness_histogram(reader, "tcp://elsewhere:1") is None


def test___clean___turns_non_finite_floats_into_null() -> None:
    data = clean({"a": [1.0, math.nan, {"b": math.inf}], "c": (2, -math.inf), "d": "x"})
    assert data == {"a": [1.0, None, {"b": None}], "c": [2, None], "d": "x"}
    json.dumps(data, allow_nan=False)


# ----- the hub -----------------------------------------------------------------------------


def _commit_one_more(path: Path) -> int:
    """Commit one law evaluation with the next index (as a running campaign would)."""
    store = CampaignStore(path)
    try:
        index = int(store.query("SELECT MAX(idx) AS i FROM evaluations")[0]["i"]) + 1
        law = LawSpec.model_validate_json(store.query("SELECT effective_json FROM laws LIMIT 1")[0][0])
        task = EvaluationTask(index=index, kind="law", seed=7, timeline=Timeline(0.1, 1.0, 0.0, 1.0), law=law)
        result = fake_result(task, law_j(law.content_hash(), 7))
        context = {
            "kind": "law",
            "purpose": "evaluation",
            "generation": 4,
            "law_hash": result.law_hash,
            "seed": 7,
        }
        store.commit_evaluations([(Completed(index, result, None, None, SOURCE), context)])
    finally:
        store.close()
    return index


def test___hub_delta___sends_everything_once_then_only_what_is_new(store_path: Path, tmp_path: Path) -> None:
    copy = tmp_path / "live.sqlite"
    copy.write_bytes(store_path.read_bytes())
    reader = CampaignReader(copy)
    try:
        hub = Hub(reader, [])
        assert hub.refresh_store()
        cursor = Cursor()
        first = dict(hub.delta(cursor))
        assert set(first) == {"evaluations", "campaign", "current", "loops"}
        assert len(first["evaluations"]) == first["campaign"]["evaluations"]
        assert hub.delta(cursor) == []
        assert not hub.refresh_store()
        index = _commit_one_more(copy)
        assert hub.refresh_store()
        second = dict(hub.delta(cursor))
        assert [row["idx"] for row in second["evaluations"]] == [index]
        assert second["current"]["idx"] == index
        assert second["campaign"]["evaluations"] == first["campaign"]["evaluations"] + 1
    finally:
        reader.close()


# ----- the app -----------------------------------------------------------------------------


def _client(store_path: Path, access: Access) -> Iterator[Client]:
    reader = CampaignReader(store_path)
    try:
        with serving(build_app(Hub(reader, []), access)) as client:
            yield client
    finally:
        reader.close()


@pytest.fixture
def client(store_path: Path) -> Iterator[Client]:
    yield from _client(store_path, Access(token=None, reads_need_token=False, allow_control=False))


def test___page_and_assets___are_served_from_the_packages(client: Client) -> None:
    page = client.get("/")
    assert page.status == 200 and "<title>lgpc dashboard</title>" in page.text
    assert 'src="/static/plotly.min.js"' in page.text and "https://" not in page.text
    plotly = client.get("/static/plotly.min.js")
    assert plotly.status == 200 and "javascript" in plotly.headers["content-type"]
    assert len(plotly.body) > 1_000_000
    assert client.get("/static/dashboard.js").status == 200
    assert client.get("/static/dashboard.css").status == 200
    assert client.get("/static/secret.txt").status == 404
    assert client.get("/static/..%2Fapp.py").status == 404


def test___snapshot_and_evaluation_routes___return_the_views(client: Client) -> None:
    snapshot = client.get("/api/snapshot").json()
    assert snapshot["control"] is False and snapshot["loops"] == []
    assert snapshot["campaign"]["preset"] == "SIMFF"
    law = next(row for row in snapshot["evaluations"] if row["kind"] == "law")
    detail = client.get(f"/api/evaluation/{law['idx']}").json()
    assert detail["idx"] == law["idx"] and detail["trace"]["n_samples"] == 2000
    best = snapshot["campaign"]["best_laws"][0]["law_hash"]
    by_law = client.get(f"/api/law/{best}")
    assert by_law.status == 200 and by_law.json()["law_hash"] == best
    assert client.get("/api/evaluation/999999").status == 404
    assert client.get("/api/evaluation/abc").status == 400
    assert client.get("/api/law/0123").status == 404


def test___event_stream___starts_with_hello_then_the_whole_state(client: Client) -> None:
    events = client.events("/api/events", count=5)
    assert [name for name, _ in events] == ["hello", "evaluations", "campaign", "current", "loops"]
    assert events[0][1] == {"control": False}
    assert len(events[1][1]) == events[2][1]["evaluations"]


def test___control___is_refused_without_allow_control(client: Client) -> None:
    answer = client.post("/api/loop/0/abort")
    assert answer.status == 403 and "--allow-control" in answer.json()["message"]


def test___control___needs_the_token_header(store_path: Path) -> None:
    token = "t" * 24
    for client in _client(store_path, Access(token=token, reads_need_token=False, allow_control=True)):
        assert client.get("/api/snapshot").json()["control"] is True
        assert client.post("/api/loop/0/abort").status == 403
        assert client.post("/api/loop/0/abort", headers={TOKEN_HEADER: "wrong"}).status == 403
        assert client.post("/api/loop/0/abort", headers={TOKEN_HEADER: token}).status == 404
        assert client.get("/api/loop/0/abort").status == 405


def test___off_loopback___every_request_needs_the_token(store_path: Path) -> None:
    token = "s" * 24
    for client in _client(store_path, Access(token=token, reads_need_token=True, allow_control=False)):
        assert client.get("/").status == 403
        assert client.get("/api/snapshot").status == 403
        assert client.get("/api/snapshot?token=nope").status == 403
        page = client.get(f"/?token={token}")
        assert page.status == 200 and f"{TOKEN_COOKIE}={token}" in page.headers["set-cookie"]
        assert client.get("/api/snapshot", headers={"cookie": f"{TOKEN_COOKIE}={token}"}).status == 200
        assert client.get("/api/snapshot", headers={TOKEN_HEADER: token}).status == 200


def test___pyproject___ships_every_static_file_of_the_page() -> None:
    import fnmatch
    import tomllib

    root = Path(__file__).resolve().parents[3]
    globs = tomllib.loads((root / "pyproject.toml").read_text())["tool"]["setuptools"]["package-data"]
    static = root / "learner" / "dashboard" / "static"
    shipped = globs["learner.dashboard"]
    for path in static.iterdir():
        name = str(path.relative_to(static.parent))
        assert any(fnmatch.fnmatch(name, pattern) for pattern in shipped), name
