"""``lgpc export``: evaluations, individuals and rankings as CSV, laws as JSON, from a store."""

from __future__ import annotations

import csv
import json
import sqlite3
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from learner.errors import StoreError
from learner.store import SQLITE_HEADER, TABLES, CampaignStore

EVALUATION_COLUMNS = [
    "idx",
    "kind",
    "purpose",
    "generation",
    "law_hash",
    "merge_key",
    "seed",
    "j",
    "mean_cp",
    "valid",
    "baseline_idx",
    "baseline_mean_cp",
    "duty_cycle",
    "switches",
    "source",
    "run",
    "committed_utc",
]
RESULT_FIELDS = [
    "window_s",
    "window_samples",
    "settle_s",
    "rest_s",
    "nan_holds",
    "guard_deferrals",
    "q_pa",
    "calibration_hash",
    "started_utc",
    "first_sample_index",
    "software_version",
    "daq",
    "trace_ref",
]


def export_campaign(store_path: str | Path, out_dir: str | Path) -> dict[str, Path]:
    """Write evaluations.csv, individuals.csv, rankings.csv and laws.json; return their paths.

    The store is opened read-only: expressions it lacks are rendered into laws.json, not into the store.
    """
    from learner.engine import pending_expressions

    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise StoreError(f"cannot create the export directory {str(out)!r}: {exc.strerror}") from None
    store = CampaignStore(store_path, create=False)
    try:
        rendered = pending_expressions(store)
        paths = {
            "evaluations": _write_evaluations(store, out / "evaluations.csv"),
            "individuals": _write_rows(
                store,
                out / "individuals.csv",
                "SELECT generation, position, law_hash, merge_key, operator, parents, origin, preeval,"
                " n_instructions FROM individuals ORDER BY generation, position",
            ),
            "rankings": _write_rows(
                store,
                out / "rankings.csv",
                "SELECT generation, rank, position, law_hash, merge_key, cost, n_evaluations, cost_std,"
                " status"
                " FROM rankings ORDER BY generation, rank",
            ),
            "laws": _write_laws(store, out / "laws.json", rendered),
        }
    finally:
        store.close()
    return paths


def _write_evaluations(store: CampaignStore, path: Path) -> Path:
    rows = store.query(f"SELECT {', '.join(EVALUATION_COLUMNS)}, result_json FROM evaluations ORDER BY idx")
    with path.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(
            EVALUATION_COLUMNS
            + RESULT_FIELDS
            + [f"duty_cycle_line{e}" for e in range(4)]
            + [f"switch_count_line{e}" for e in range(4)]
            + ["invalid_reasons", "lateness_p999_us", "missed_deadlines"]
        )
        for row in rows:
            result = json.loads(row["result_json"])
            writer.writerow(
                [row[c] for c in EVALUATION_COLUMNS]
                + [result.get(f) for f in RESULT_FIELDS]
                + list(result["duty_cycle"])
                + list(result["switch_count"])
                + [
                    "; ".join(result.get("invalid_reasons", [])),
                    result["timing"].get("lateness_p999_us"),
                    result["timing"].get("missed_deadlines"),
                ]
            )
    return path


def _write_rows(store: CampaignStore, path: Path, sql: str) -> Path:
    rows = store.query(sql)
    with path.open("w", newline="") as handle:
        writer = csv.writer(handle)
        if rows:
            writer.writerow(rows[0].keys())
        for row in rows:
            writer.writerow(list(row))
    return path


def _write_laws(store: CampaignStore, path: Path, rendered: dict[str, tuple[str, str]]) -> Path:
    laws = store.query("SELECT * FROM laws ORDER BY first_generation, law_hash")
    stats = {
        row["law_hash"]: row
        for row in store.query(
            "SELECT law_hash, COUNT(*) AS n, AVG(j) AS mean_j, MIN(j) AS min_j, MAX(j) AS max_j"
            " FROM evaluations"
            " WHERE kind = 'law' AND valid = 1 GROUP BY law_hash"
        )
    }
    ranks: dict[str, list[dict[str, Any]]] = {}
    for row in store.query(
        "SELECT generation, rank, law_hash, cost, status FROM rankings ORDER BY generation, rank"
    ):
        places = ranks.setdefault(row["law_hash"], [])
        if not places or places[-1]["generation"] != row["generation"]:
            places.append(
                {
                    "generation": row["generation"],
                    "rank": row["rank"],
                    "cost": row["cost"],
                    "status": row["status"],
                }
            )
    document = []
    for law in laws:
        stat = stats.get(law["law_hash"])
        exact, simplified = rendered.get(
            law["law_hash"], (law["exact_expression"], law["simplified_expression"])
        )
        document.append(
            {
                "law_hash": law["law_hash"],
                "law": json.loads(law["effective_json"]),
                "exact_expression": exact,
                "simplified_expression": simplified,
                "inputs_read": json.loads(law["inputs_read"]),
                "reads_only_harmonics": bool(law["reads_only_harmonics"]),
                "actuation_key": law["actuation_key"],
                "first_generation": law["first_generation"],
                "evaluations": 0 if stat is None else stat["n"],
                "mean_j": None if stat is None else stat["mean_j"],
                "min_j": None if stat is None else stat["min_j"],
                "max_j": None if stat is None else stat["max_j"],
                "rankings": ranks.get(law["law_hash"], []),
            }
        )
    path.write_text(json.dumps({"meta": store.meta(), "laws": document}, indent=1))
    return path


def best_laws(store: CampaignStore, top: int = 5) -> list[dict[str, Any]]:
    """The top distinct actuations of the last ranked generation: hash, expression, cost, spread."""
    generation = store.last_ranked_generation()
    if generation is None:
        return []
    rows = store.query(
        "SELECT r.rank, r.law_hash, r.merge_key, r.cost, r.n_evaluations, r.cost_std, r.status,"
        " l.simplified_expression, l.exact_expression, COALESCE(l.actuation_key, r.merge_key) AS actuation"
        " FROM rankings r JOIN laws l ON l.law_hash = r.law_hash"
        " WHERE r.generation = ? ORDER BY r.rank",
        (generation,),
    )
    found: list[dict[str, Any]] = []
    for row in rows:
        if row["status"] != "evaluated" or any(f["actuation"] == row["actuation"] for f in found):
            continue
        found.append(dict(row) | {"generation": generation})
        if len(found) == top:
            break
    return found


# ----- salvage (a damaged store) -----------------------------------------------------------

SALVAGED_NAME = "salvaged.sqlite"


@dataclass(frozen=True)
class Salvaged:
    """Where the readable rows went, and per table (rows kept, rows lost to damaged pages)."""

    path: Path
    counts: dict[str, tuple[int, int]]


def salvage_campaign(store_path: str | Path, out_dir: str | Path) -> Salvaged:
    """Copy every row of a (damaged) store that SQLite can still read into DIR/salvaged.sqlite.

    The damaged file is only read; rows whose parent row was lost are kept (no foreign-key check).
    Rows are read in rowid order; where a page is unreadable the
    scan seeks past it (further and further) and carries on, so one bad page loses only its rows.
    """
    source = Path(store_path)
    if not source.is_file():
        raise StoreError(f"campaign store {str(source)!r} does not exist")
    with source.open("rb") as handle:
        if handle.read(len(SQLITE_HEADER)) != SQLITE_HEADER:
            raise StoreError(
                f"{str(source)!r} is not an SQLite file (or its first page is damaged): nothing can be "
                "salvaged from it; restore it from a backup"
            )
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise StoreError(f"cannot create the export directory {str(out)!r}: {exc.strerror}") from None
    target_path = out / SALVAGED_NAME
    if target_path.exists():
        raise StoreError(f"{str(target_path)!r} already exists; give another --out (nothing was overwritten)")
    try:
        damaged = sqlite3.connect(f"{source.resolve().as_uri()}?mode=ro", uri=True)
        present = {row[0] for row in damaged.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
    except sqlite3.DatabaseError as exc:
        raise StoreError(
            f"the schema of {str(source)!r} cannot be read ({exc}): nothing can be salvaged; "
            "restore it from a backup"
        ) from None
    target = CampaignStore(target_path, foreign_keys=False)
    counts: dict[str, tuple[int, int]] = {}
    try:
        for table in TABLES:
            if table not in present:
                counts[table] = (0, 0)
                continue
            columns = _common_columns(damaged, target, table)
            rows, lost = _readable_rows(damaged, table, columns)
            marks = ", ".join("?" * len(columns))
            with target.transaction() as db:
                db.executemany(f"INSERT OR IGNORE INTO {table}({', '.join(columns)}) VALUES ({marks})", rows)
            counts[table] = (len(rows), lost)
    finally:
        damaged.close()
        target.close()
    return Salvaged(target_path, counts)


def _common_columns(damaged: sqlite3.Connection, target: CampaignStore, table: str) -> list[str]:
    """Columns both the damaged table and today's schema have (old stores lack newer columns)."""
    wanted = [row[1] for row in target.query(f"PRAGMA table_info({table})")]
    try:
        have = {row[1] for row in damaged.execute(f"PRAGMA table_info({table})")}
    except sqlite3.DatabaseError:
        return wanted
    return [name for name in wanted if name in have]


_BEFORE_FIRST = -(2**63)


def _readable_rows(
    db: sqlite3.Connection, table: str, columns: list[str]
) -> tuple[list[tuple[Any, ...]], int]:
    """(rows that read, about how many were lost): a scan by rowid that seeks past damaged pages."""
    query = f"SELECT rowid, {', '.join(columns)} FROM {table} WHERE rowid > ? ORDER BY rowid"
    rows: list[tuple[Any, ...]] = []
    position = _BEFORE_FIRST
    lost = 0
    while True:
        try:
            for row in db.execute(query, (position,)):
                rows.append(tuple(row[1:]))
                position = int(row[0])
            return rows, lost
        except sqlite3.DatabaseError:
            resumed = _next_readable_rowid(db, table, position)
            if resumed is None:
                return rows, lost + 1
            lost += max(1, resumed - (position + 1 if position != _BEFORE_FIRST else 0))
            position = resumed - 1


def _next_readable_rowid(db: sqlite3.Connection, table: str, position: int) -> int | None:
    """The first rowid past the unreadable one after ``position`` (seeking 1, 2, 4, ... ahead), or None."""
    start = position if position != _BEFORE_FIRST else -1
    step = 1
    while start + step < 2**62:
        try:
            row = db.execute(
                f"SELECT rowid FROM {table} WHERE rowid > ? ORDER BY rowid LIMIT 1", (start + step,)
            ).fetchone()
        except sqlite3.DatabaseError:
            step *= 2
            continue
        return None if row is None else int(row[0])
    return None
