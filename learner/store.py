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
    committed_utc TEXT NOT NULL,
    result_id TEXT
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
    result_id TEXT,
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


RESULT_ID_INDEXES = """
CREATE UNIQUE INDEX IF NOT EXISTS evaluations_by_result_id ON evaluations(result_id)
    WHERE result_id IS NOT NULL;
CREATE UNIQUE INDEX IF NOT EXISTS companion_results_by_result_id ON companion_results(result_id)
    WHERE result_id IS NOT NULL;
"""
"""A result id (the loop's name for one result) is recorded once, whatever is delivered twice."""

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


SQLITE_HEADER = b"SQLite format 3\x00"


def damaged_message(path: Path, detail: str) -> str:
    """The one line a damaged store gives: which file, what SQLite saw, what to do."""
    return (
        f"campaign store {str(path)!r} is damaged ({detail}); nothing was changed. Restore it from a backup, "
        f"or save the rows that can still be read with `lgpc export --salvage {path} --out DIR`"
    )


def check_store_file(path: Path) -> None:
    """StoreError unless ``path`` is an SQLite file that passes ``PRAGMA quick_check`` and whose meta reads.

    Read-only: a damaged or foreign file is never modified (a WAL left by a killed learner is read,
    not merged).
    """
    with path.open("rb") as handle:
        header = handle.read(len(SQLITE_HEADER))
    if header != SQLITE_HEADER:
        raise StoreError(
            f"{str(path)!r} is not a campaign store (not an SQLite file, or its first page is damaged); "
            "give another --store, or restore the file from a backup"
        )
    try:
        db = sqlite3.connect(f"{path.resolve().as_uri()}?mode=ro", uri=True, timeout=30.0)
    except sqlite3.Error as exc:
        raise StoreError(
            f"cannot open the campaign store {str(path)!r} ({exc}); check its permissions"
        ) from None
    try:
        problems = [str(row[0]) for row in db.execute("PRAGMA quick_check(5)").fetchall()]
        if problems != ["ok"]:
            raise StoreError(damaged_message(path, "; ".join(p.replace("\n", " ") for p in problems)[:300]))
        tables = {row[0] for row in db.execute("SELECT name FROM sqlite_master WHERE type='table'")}
        if "meta" in tables:
            db.execute("SELECT key, value FROM meta").fetchall()
    except sqlite3.DatabaseError as exc:
        raise StoreError(damaged_message(path, str(exc))) from None
    finally:
        db.close()


def stored_meta(path: Path) -> dict[str, str]:
    """The meta of an existing store without writing to it: {} for a file a start left without tables."""
    if not path.is_file() or path.stat().st_size == 0:
        return {}
    check_store_file(path)
    db = sqlite3.connect(f"{path.resolve().as_uri()}?mode=ro", uri=True, timeout=30.0)
    try:
        tables = {row[0] for row in db.execute("SELECT name FROM sqlite_master WHERE type='table'")}
        if "meta" not in tables:
            return {}
        return dict(db.execute("SELECT key, value FROM meta").fetchall())
    except sqlite3.DatabaseError as exc:
        raise StoreError(damaged_message(path, str(exc))) from None
    finally:
        db.close()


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
    """Reads and writes one campaign file; every write is one transaction.

    Every existing file is checked before anything touches it (``PRAGMA quick_check`` and a
    read of the meta table, on a read-only connection), so a damaged store is reported, never
    modified. ``create=False`` (status, export, report) opens read-only: nothing is written.
    """

    def __init__(
        self,
        path: str | Path,
        *,
        create: bool = True,
        durable: bool = False,
        read_only: bool | None = None,
        foreign_keys: bool = True,
    ) -> None:
        self.path = Path(path)
        self.read_only = (not create) if read_only is None else read_only
        if not create and not self.path.is_file():
            raise StoreError(f"campaign store {str(self.path)!r} does not exist")
        if create and not self.path.parent.is_dir():
            raise StoreError(
                f"directory {str(self.path.parent)!r} for the store does not exist; create it first"
            )
        exists = self.path.is_file() and self.path.stat().st_size > 0
        if self.read_only and not exists:
            raise StoreError(
                f"campaign store {str(self.path)!r} is empty (0 bytes): no campaign was recorded in it; "
                "give the store of a campaign, or start one with `lgpc learn`/`lgpc campaign --store`"
            )
        if exists:
            check_store_file(self.path)
        try:
            if self.read_only:
                self._db = sqlite3.connect(
                    f"{self.path.resolve().as_uri()}?mode=ro", uri=True, isolation_level=None, timeout=30.0,
                    check_same_thread=False,
                )
            else:
                self._db = sqlite3.connect(
                    self.path, isolation_level=None, timeout=30.0, check_same_thread=False
                )
                self._db.execute("PRAGMA journal_mode=WAL")
                self._db.execute(f"PRAGMA synchronous={'FULL' if durable else 'NORMAL'}")
            self._db.execute(f"PRAGMA foreign_keys={'ON' if foreign_keys else 'OFF'}")
            if create and not self.read_only:
                self._check_foreign_tables()
                self._db.executescript(SCHEMA)
            else:
                self._check_schema()
            if not self.read_only:
                self._add_result_ids()
        except sqlite3.DatabaseError as exc:
            raise StoreError(damaged_message(self.path, str(exc))) from None
        self.run_id: int | None = None
        self._run_started = time.monotonic()

    def _add_result_ids(self) -> None:
        """Stores from before result ids were kept get the column (NULL in old rows) and its unique index."""
        for table in ("evaluations", "companion_results"):
            columns = {row[1] for row in self._db.execute(f"PRAGMA table_info({table})")}
            if "result_id" not in columns:
                self._db.execute(f"ALTER TABLE {table} ADD COLUMN result_id TEXT")
        self._db.executescript(RESULT_ID_INDEXES)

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

    def is_blank(self) -> bool:
        """True while nothing but the identity and runs is recorded (a start that failed before any work)."""
        for table in ("generations", "evaluations", "individuals", "rankings", "stops"):
            if self._db.execute(f"SELECT 1 FROM {table} LIMIT 1").fetchone() is not None:
                return False
        return True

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

    def replace_identity(self, values: dict[str, str]) -> None:
        """Give a blank store (a start that failed before any work) a new identity, in one transaction."""
        with self.transaction() as db:
            for table in ("generations", "evaluations", "individuals", "rankings", "stops"):
                if db.execute(f"SELECT 1 FROM {table} LIMIT 1").fetchone() is not None:
                    raise StoreError(f"{str(self.path)!r} already holds {table}; its configuration is fixed")
            db.execute("DELETE FROM meta")
            rows = {
                "schema_version": str(SCHEMA_VERSION),
                "created_utc": utc_now(),
                "software_version": SOFTWARE_VERSION,
                **values,
            }
            db.executemany("INSERT INTO meta(key, value) VALUES (?, ?)", rows.items())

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
        """Commit results (with their campaign context) in one transaction, before they are acknowledged.

        Idempotent: an index already recorded, and a result id (law, baseline or companion)
        already recorded, are left as they are, so a result delivered twice is stored once.
        """
        if not items:
            return
        now = utc_now()
        rows = []
        traces = []
        companions = []
        seen_ids: set[str] = set()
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
            if completed.result_id is not None:
                seen_ids.add(completed.result_id)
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
                    completed.result_id,
                )
            )
            for companion in completed.companions:
                if companion.result_id is not None:
                    if companion.result_id in seen_ids:
                        continue
                    seen_ids.add(companion.result_id)
                result_json = companion.result.model_dump_json()
                companions.append((completed.index, companion.source, result_json, companion.result_id))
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
            known = self._recorded_result_ids(db, seen_ids)
            recorded = {
                row[0]
                for row in db.execute(
                    f"SELECT idx FROM evaluations WHERE idx IN ({','.join('?' * len(rows))})",
                    [row[0] for row in rows],
                )
            }
            fresh = {row[0] for row in rows if row[0] not in recorded and row[18] not in known}
            db.executemany(
                "INSERT INTO evaluations(idx, kind, purpose, generation, law_hash, merge_key, seed, j,"
                " mean_cp, valid, baseline_idx, baseline_mean_cp, duty_cycle, switches, result_json, source,"
                " run, committed_utc, result_id)"
                " VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                _first_per_index(row for row in rows if row[0] in fresh),
            )
            db.executemany(
                "INSERT OR IGNORE INTO traces(eval_idx, kind, start_sample, n_samples, n_channels, codec, cp,"
                " commands) VALUES (?, ?, ?, ?, ?, ?, ?, ?)",
                [trace for trace in traces if trace[0] in fresh],
            )
            positions: dict[int, int] = {}
            companion_rows = []
            for eval_idx, source, result_json, result_id in companions:
                if eval_idx in fresh and result_id not in known:
                    position = positions[eval_idx] = positions.get(eval_idx, -1) + 1
                    companion_rows.append((eval_idx, position, source, result_json, result_id))
            db.executemany(
                "INSERT INTO companion_results(eval_idx, position, source, result_json, result_id)"
                " VALUES (?, ?, ?, ?, ?)",
                companion_rows,
            )
            if self.run_id is not None:
                db.execute(
                    "UPDATE runs SET last_active_utc = ?, elapsed_s = ? WHERE run = ?",
                    (now, time.monotonic() - self._run_started, self.run_id),
                )

    @staticmethod
    def _recorded_result_ids(db: sqlite3.Connection, ids: set[str]) -> set[str]:
        """Which of ``ids`` the store already holds (as an evaluation or a companion)."""
        if not ids:
            return set()
        wanted = sorted(ids)
        marks = ",".join("?" * len(wanted))
        found: set[str] = set()
        for table in ("evaluations", "companion_results"):
            query = f"SELECT result_id FROM {table} WHERE result_id IN ({marks})"
            found |= {row[0] for row in db.execute(query, wanted)}
        return found

    def result_ids(self) -> set[str]:
        """Every loop result id recorded (evaluations and companions)."""
        found: set[str] = set()
        for table in ("evaluations", "companion_results"):
            query = f"SELECT result_id FROM {table} WHERE result_id IS NOT NULL"
            found |= {row[0] for row in self._db.execute(query)}
        return found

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


def _first_per_index(rows: Iterable[tuple[Any, ...]]) -> list[tuple[Any, ...]]:
    """The first row of each evaluation index (a batch holding one index twice keeps the first)."""
    first: dict[int, tuple[Any, ...]] = {}
    for row in rows:
        first.setdefault(row[0], row)
    return list(first.values())
