"""The campaign store: one SQLite file (WAL) per campaign, enough to resume and rebuild every figure.

A campaign is a deterministic function of (config, seed, recorded evaluations): on resume
the campaign runs again from the start and every evaluation already recorded here is
replayed instead of re-run. Rows are keyed by what determines them (evaluation index,
generation and position), so replaying writes nothing twice. The schema is documented in
docs/campaign.md.
"""

from __future__ import annotations

import json
import os
import socket
import sqlite3
import time
from collections.abc import Iterable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from learner.errors import StoreError
from learner.evaluators.base import Completed
from learner.traces import CODEC, TraceBlob
from protocol.results import EvaluationResult
from protocol.version import SOFTWARE_VERSION

SCHEMA_VERSION = 1

SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (
    key TEXT PRIMARY KEY,
    value TEXT NOT NULL
);
CREATE TABLE IF NOT EXISTS runs (
    run INTEGER PRIMARY KEY,
    started_utc TEXT NOT NULL,
    last_active_utc TEXT NOT NULL,
    elapsed_s REAL NOT NULL DEFAULT 0,
    command TEXT NOT NULL,
    evaluator TEXT NOT NULL,
    host TEXT NOT NULL,
    pid INTEGER NOT NULL,
    status TEXT NOT NULL
);
CREATE TABLE IF NOT EXISTS laws (
    law_hash TEXT PRIMARY KEY,
    effective_json TEXT NOT NULL,
    n_effective INTEGER NOT NULL,
    inputs_read TEXT NOT NULL,
    reads_only_harmonics INTEGER NOT NULL,
    actuation_key TEXT,
    exact_expression TEXT,
    simplified_expression TEXT,
    first_generation INTEGER NOT NULL
);
CREATE TABLE IF NOT EXISTS generations (
    generation INTEGER PRIMARY KEY,
    started_utc TEXT NOT NULL,
    rng_state TEXT NOT NULL,
    baseline_idx INTEGER,
    ranked_utc TEXT,
    best_position INTEGER,
    best_hash TEXT,
    best_cost REAL,
    n_evaluations INTEGER
);
CREATE TABLE IF NOT EXISTS individuals (
    generation INTEGER NOT NULL,
    position INTEGER NOT NULL,
    law_hash TEXT NOT NULL REFERENCES laws(law_hash),
    merge_key TEXT NOT NULL,
    law_json TEXT NOT NULL,
    n_instructions INTEGER NOT NULL,
    operator TEXT NOT NULL,
    parents TEXT NOT NULL,
    origin TEXT,
    preeval TEXT NOT NULL,
    PRIMARY KEY (generation, position)
);
CREATE TABLE IF NOT EXISTS evaluations (
    idx INTEGER PRIMARY KEY,
    kind TEXT NOT NULL,
    purpose TEXT NOT NULL,
    generation INTEGER NOT NULL,
    law_hash TEXT,
    merge_key TEXT,
    seed INTEGER NOT NULL,
    j REAL,
    mean_cp REAL NOT NULL,
    valid INTEGER NOT NULL,
    baseline_idx INTEGER,
    baseline_mean_cp REAL,
    duty_cycle REAL NOT NULL,
    switches INTEGER NOT NULL,
    result_json TEXT NOT NULL,
    source TEXT NOT NULL,
    run INTEGER NOT NULL,
    committed_utc TEXT NOT NULL
);
CREATE INDEX IF NOT EXISTS evaluations_by_law ON evaluations(law_hash);
CREATE INDEX IF NOT EXISTS evaluations_by_generation ON evaluations(generation);
CREATE TABLE IF NOT EXISTS traces (
    eval_idx INTEGER NOT NULL REFERENCES evaluations(idx),
    kind TEXT NOT NULL,
    start_sample INTEGER NOT NULL,
    n_samples INTEGER NOT NULL,
    n_channels INTEGER NOT NULL,
    codec TEXT NOT NULL,
    cp BLOB NOT NULL,
    commands BLOB,
    PRIMARY KEY (eval_idx, kind)
);
CREATE TABLE IF NOT EXISTS companion_results (
    eval_idx INTEGER NOT NULL REFERENCES evaluations(idx),
    position INTEGER NOT NULL,
    source TEXT NOT NULL,
    result_json TEXT NOT NULL,
    PRIMARY KEY (eval_idx, position)
);
CREATE TABLE IF NOT EXISTS rankings (
    generation INTEGER NOT NULL,
    rank INTEGER NOT NULL,
    position INTEGER NOT NULL,
    law_hash TEXT NOT NULL,
    merge_key TEXT NOT NULL,
    cost REAL NOT NULL,
    n_evaluations INTEGER NOT NULL,
    cost_std REAL,
    status TEXT NOT NULL,
    PRIMARY KEY (generation, rank)
);
CREATE TABLE IF NOT EXISTS stops (
    generation INTEGER PRIMARY KEY,
    reason TEXT NOT NULL,
    stopped_utc TEXT NOT NULL
);
"""


TABLES = (
    "meta",
    "runs",
    "laws",
    "generations",
    "individuals",
    "evaluations",
    "traces",
    "companion_results",
    "rankings",
    "stops",
)


def utc_now() -> str:
    """ISO 8601 UTC timestamp with microseconds."""
    return datetime.now(UTC).isoformat(timespec="microseconds")


@dataclass(frozen=True)
class RecordedEvaluation:
    """What replay needs of a committed evaluation (the full result is parsed on request)."""

    idx: int
    kind: str
    purpose: str
    generation: int
    law_hash: str | None
    seed: int
    j: float | None
    mean_cp: float
    valid: bool
    result_json: str

    def result(self) -> EvaluationResult:
        """The whole EvaluationResult as committed."""
        return EvaluationResult.model_validate_json(self.result_json)


@dataclass(frozen=True)
class IndividualRow:
    """One individual as the engine writes it."""

    generation: int
    position: int
    law_hash: str
    merge_key: str
    law_json: str
    n_instructions: int
    operator: str
    parents: list[tuple[int, int]]
    origin: str | None
    preeval: str


@dataclass(frozen=True)
class LawRow:
    """A distinct law (by hash); expressions are filled in later, outside the hot path."""

    law_hash: str
    effective_json: str
    n_effective: int
    inputs_read: list[str]
    reads_only_harmonics: bool
    actuation_key: str | None
    first_generation: int


@dataclass(frozen=True)
class RankingRow:
    """One place of a generation's ranking."""

    rank: int
    position: int
    law_hash: str
    merge_key: str
    cost: float
    n_evaluations: int
    cost_std: float | None
    status: str


class CampaignStore:
    """Reads and writes one campaign file; every write is one transaction."""

    def __init__(self, path: str | Path, *, create: bool = True, durable: bool = False) -> None:
        self.path = Path(path)
        if not create and not self.path.is_file():
            raise StoreError(f"campaign store {str(self.path)!r} does not exist")
        if create and not self.path.parent.is_dir():
            raise StoreError(
                f"directory {str(self.path.parent)!r} for the store does not exist; create it first"
            )
        try:
            self._db = sqlite3.connect(self.path, isolation_level=None, timeout=30.0, check_same_thread=False)
            self._db.execute("PRAGMA journal_mode=WAL")
            self._db.execute(f"PRAGMA synchronous={'FULL' if durable else 'NORMAL'}")
            self._db.execute("PRAGMA foreign_keys=ON")
            if create:
                self._check_foreign_tables()
                self._db.executescript(SCHEMA)
            else:
                self._check_schema()
        except sqlite3.DatabaseError as exc:
            raise StoreError(f"{str(self.path)!r} is not a campaign store: {exc}") from None
        self.run_id: int | None = None
        self._run_started = time.monotonic()

    def _check_foreign_tables(self) -> None:
        """A file holding tables of some other database is not made into a store."""
        tables = {row[0] for row in self._db.execute("SELECT name FROM sqlite_master WHERE type='table'")}
        foreign = sorted(tables - set(TABLES))
        if foreign:
            self._db.close()
            raise StoreError(
                f"{str(self.path)!r} is not a campaign store (it holds tables {', '.join(foreign)}); "
                "give another --store"
            )

    def _check_schema(self) -> None:
        tables = {row[0] for row in self._db.execute("SELECT name FROM sqlite_master WHERE type='table'")}
        if "meta" not in tables or "evaluations" not in tables:
            raise StoreError(f"{str(self.path)!r} is not a campaign store (no meta or evaluations table)")

    def close(self) -> None:
        """Close the connection (the WAL is checkpointed by SQLite)."""
        self._db.close()

    @contextmanager
    def transaction(self) -> Iterator[sqlite3.Connection]:
        """BEGIN IMMEDIATE ... COMMIT; rolled back on any error, a SIGTERM between the two included."""
        try:
            self._db.execute("BEGIN IMMEDIATE")
            yield self._db
            self._db.execute("COMMIT")
        except BaseException:
            if self._db.in_transaction:
                self._db.execute("ROLLBACK")
            raise

    # ----- campaign identity -------------------------------------------------------------

    def meta(self) -> dict[str, str]:
        """Every meta key and value."""
        return dict(self._db.execute("SELECT key, value FROM meta").fetchall())

    def initialise(self, values: dict[str, str]) -> bool:
        """Write the campaign's identity once; return False when the store already had one."""
        with self.transaction() as db:
            existing = db.execute("SELECT value FROM meta WHERE key = 'schema_version'").fetchone()
            if existing is not None:
                return False
            rows = {
                "schema_version": str(SCHEMA_VERSION),
                "created_utc": utc_now(),
                "software_version": SOFTWARE_VERSION,
                **values,
            }
            db.executemany("INSERT INTO meta(key, value) VALUES (?, ?)", rows.items())
        return True

    def set_meta(self, key: str, value: str) -> None:
        """Insert or replace one meta value."""
        with self.transaction() as db:
            db.execute("INSERT OR REPLACE INTO meta(key, value) VALUES (?, ?)", (key, value))

    # ----- runs --------------------------------------------------------------------------

    def begin_run(self, command: str, evaluator: str) -> int:
        """Record the start of a learner process on this campaign."""
        now = utc_now()
        with self.transaction() as db:
            cursor = db.execute(
                "INSERT INTO runs(started_utc, last_active_utc, elapsed_s, command, evaluator, host, pid,"
                " status)"
                " VALUES (?, ?, 0, ?, ?, ?, ?, 'running')",
                (now, now, command, evaluator, socket.gethostname(), os.getpid()),
            )
            self.run_id = int(cursor.lastrowid or 0)
        self._run_started = time.monotonic()
        return self.run_id

    def touch_run(self, status: str = "running") -> None:
        """Update this run's elapsed time (the wall-time budget sums it over runs)."""
        if self.run_id is None:
            return
        with self.transaction() as db:
            db.execute(
                "UPDATE runs SET last_active_utc = ?, elapsed_s = ?, status = ? WHERE run = ?",
                (utc_now(), time.monotonic() - self._run_started, status, self.run_id),
            )

    def elapsed_s(self) -> float:
        """Wall time spent on this campaign over every run, this one up to now."""
        row = self._db.execute(
            "SELECT COALESCE(SUM(elapsed_s), 0) FROM runs WHERE run != ?", (self.run_id or -1,)
        ).fetchone()
        current = time.monotonic() - self._run_started if self.run_id is not None else 0.0
        return float(row[0]) + current

    # ----- evaluations -------------------------------------------------------------------

    def recorded_evaluations(self) -> dict[int, RecordedEvaluation]:
        """Every committed evaluation by index (what a resumed campaign replays)."""
        rows = self._db.execute(
            "SELECT idx, kind, purpose, generation, law_hash, seed, j, mean_cp, valid, result_json"
            " FROM evaluations"
        ).fetchall()
        return {
            row[0]: RecordedEvaluation(
                row[0], row[1], row[2], row[3], row[4], row[5], row[6], row[7], bool(row[8]), row[9]
            )
            for row in rows
        }

    def trace(self, eval_idx: int, kind: str = "short") -> TraceBlob | None:
        """A stored trace of one evaluation, or None."""
        row = self._db.execute(
            "SELECT start_sample, n_samples, n_channels, cp, commands FROM traces"
            " WHERE eval_idx = ? AND kind = ?",
            (eval_idx, kind),
        ).fetchone()
        if row is None:
            return None
        return TraceBlob(row[0], row[1], row[2], bytes(row[3]), None if row[4] is None else bytes(row[4]))

    def commit_evaluations(self, items: Sequence[tuple[Completed, dict[str, Any]]]) -> None:
        """Commit results (with their campaign context) in one transaction, before they are acknowledged."""
        if not items:
            return
        now = utc_now()
        rows = []
        traces = []
        companions = []
        for completed, context in items:
            result = completed.result
            duty = (
                result.duty_cycle[0]
                if context.get("n_outputs", 1) == 1
                else sum(result.duty_cycle) / len(result.duty_cycle)
            )
            switches = (
                result.switch_count[0] if context.get("n_outputs", 1) == 1 else sum(result.switch_count)
            )
            rows.append(
                (
                    completed.index,
                    context["kind"],
                    context["purpose"],
                    context["generation"],
                    context.get("law_hash"),
                    context.get("merge_key"),
                    context["seed"],
                    result.j,
                    result.mean_cp,
                    int(result.valid),
                    context.get("baseline_idx"),
                    result.baseline_mean_cp,
                    float(duty),
                    int(switches),
                    result.model_dump_json(),
                    completed.source,
                    self.run_id or 0,
                    now,
                )
            )
            for position, (source, companion) in enumerate(completed.companions):
                companions.append((completed.index, position, source, companion.model_dump_json()))
            for kind, blob in (("short", completed.short_trace), ("full", completed.full_trace)):
                if blob is not None:
                    traces.append(
                        (
                            completed.index,
                            kind,
                            blob.start_sample,
                            blob.n_samples,
                            blob.n_channels,
                            CODEC,
                            blob.cp,
                            blob.commands,
                        )
                    )
        with self.transaction() as db:
            db.executemany(
                "INSERT INTO evaluations(idx, kind, purpose, generation, law_hash, merge_key, seed, j,"
                " mean_cp, valid, baseline_idx, baseline_mean_cp, duty_cycle, switches, result_json, source,"
                " run, committed_utc)"
                " VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                rows,
            )
            db.executemany(
                "INSERT INTO traces(eval_idx, kind, start_sample, n_samples, n_channels, codec, cp, commands)"
                " VALUES (?, ?, ?, ?, ?, ?, ?, ?)",
                traces,
            )
            db.executemany(
                "INSERT INTO companion_results(eval_idx, position, source, result_json) VALUES (?, ?, ?, ?)",
                companions,
            )
            if self.run_id is not None:
                db.execute(
                    "UPDATE runs SET last_active_utc = ?, elapsed_s = ? WHERE run = ?",
                    (now, time.monotonic() - self._run_started, self.run_id),
                )

    # ----- generations, individuals, laws ------------------------------------------------

    def generation_row(self, generation: int) -> dict[str, Any] | None:
        """The generations row, or None if that generation was never started."""
        cursor = self._db.execute("SELECT * FROM generations WHERE generation = ?", (generation,))
        row = cursor.fetchone()
        if row is None:
            return None
        return dict(zip([c[0] for c in cursor.description], row, strict=True))

    def start_generation(
        self,
        generation: int,
        rng_state: str,
        laws: Iterable[LawRow],
        individuals: Sequence[IndividualRow],
    ) -> None:
        """Record a generation's individuals (and new laws) with the RNG state that bred them."""
        with self.transaction() as db:
            db.execute(
                "INSERT INTO generations(generation, started_utc, rng_state) VALUES (?, ?, ?)",
                (generation, utc_now(), rng_state),
            )
            db.executemany(
                "INSERT OR IGNORE INTO laws(law_hash, effective_json, n_effective, inputs_read,"
                " reads_only_harmonics, actuation_key, first_generation) VALUES (?, ?, ?, ?, ?, ?, ?)",
                [
                    (
                        law.law_hash,
                        law.effective_json,
                        law.n_effective,
                        json.dumps(law.inputs_read),
                        int(law.reads_only_harmonics),
                        law.actuation_key,
                        law.first_generation,
                    )
                    for law in laws
                ],
            )
            db.executemany(
                "INSERT INTO individuals(generation, position, law_hash, merge_key, law_json, n_instructions,"
                " operator, parents, origin, preeval) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                [
                    (
                        ind.generation,
                        ind.position,
                        ind.law_hash,
                        ind.merge_key,
                        ind.law_json,
                        ind.n_instructions,
                        ind.operator,
                        json.dumps(ind.parents),
                        ind.origin,
                        ind.preeval,
                    )
                    for ind in individuals
                ],
            )

    def individual_hashes(self, generation: int) -> list[str]:
        """Law hashes of a generation's individuals in position order."""
        rows = self._db.execute(
            "SELECT law_hash FROM individuals WHERE generation = ? ORDER BY position", (generation,)
        ).fetchall()
        return [row[0] for row in rows]

    def set_generation_baseline(self, generation: int, baseline_idx: int) -> None:
        """The baseline evaluation the generation's J values are divided by."""
        with self.transaction() as db:
            db.execute(
                "UPDATE generations SET baseline_idx = ? WHERE generation = ?",
                (baseline_idx, generation),
            )

    def record_ranking(self, generation: int, ranking: Sequence[RankingRow], n_evaluations: int) -> None:
        """A generation's final ranking (after re-evaluations); written once."""
        best = ranking[0]
        with self.transaction() as db:
            exists = db.execute(
                "SELECT 1 FROM rankings WHERE generation = ? LIMIT 1", (generation,)
            ).fetchone()
            if exists is not None:
                return
            db.executemany(
                "INSERT INTO rankings(generation, rank, position, law_hash, merge_key, cost, n_evaluations,"
                " cost_std, status) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)",
                [
                    (
                        generation,
                        r.rank,
                        r.position,
                        r.law_hash,
                        r.merge_key,
                        r.cost,
                        r.n_evaluations,
                        r.cost_std,
                        r.status,
                    )
                    for r in ranking
                ],
            )
            db.execute(
                "UPDATE generations SET ranked_utc = ?, best_position = ?, best_hash = ?, best_cost = ?,"
                " n_evaluations = ? WHERE generation = ?",
                (utc_now(), best.position, best.law_hash, best.cost, n_evaluations, generation),
            )

    def record_stop(self, generation: int, reason: str) -> None:
        """Why the campaign stopped after ``generation`` (kept once per generation)."""
        with self.transaction() as db:
            db.execute(
                "INSERT OR IGNORE INTO stops(generation, reason, stopped_utc) VALUES (?, ?, ?)",
                (generation, reason, utc_now()),
            )

    def laws_without_expressions(self, limit: int | None = None) -> list[tuple[str, str]]:
        """(hash, effective law JSON) of laws whose expressions are not rendered yet."""
        query = (
            "SELECT law_hash, effective_json FROM laws WHERE simplified_expression IS NULL"
            " ORDER BY first_generation"
        )
        if limit is not None:
            query += f" LIMIT {int(limit)}"
        return [(row[0], row[1]) for row in self._db.execute(query).fetchall()]

    def set_expressions(self, rendered: Sequence[tuple[str, str, str]]) -> None:
        """Store (hash, exact, simplified) expressions."""
        with self.transaction() as db:
            db.executemany(
                "UPDATE laws SET exact_expression = ?, simplified_expression = ? WHERE law_hash = ?",
                [(exact, simplified, law_hash) for law_hash, exact, simplified in rendered],
            )

    # ----- reading (export, report, seeding) ---------------------------------------------

    def query(self, sql: str, parameters: Sequence[Any] = ()) -> list[sqlite3.Row]:
        """Rows of a read-only query, as sqlite3.Row (columns by name)."""
        self._db.row_factory = sqlite3.Row
        try:
            return list(self._db.execute(sql, parameters).fetchall())
        finally:
            self._db.row_factory = None

    def last_ranked_generation(self) -> int | None:
        """The highest generation with a ranking, or None."""
        row = self._db.execute("SELECT MAX(generation) FROM rankings").fetchone()
        return None if row is None or row[0] is None else int(row[0])
