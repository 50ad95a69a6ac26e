"""Read a campaign store for the dashboard: a read-only SQLite connection that never writes or locks it.

The store is opened as ``file:...?mode=ro``; every query is its own short read transaction
(WAL readers do not block the campaign's writer). ``PRAGMA data_version`` tells cheaply
whether another connection committed since the last look, so polling costs one pragma
while nothing happens.
"""

from __future__ import annotations

import json
import sqlite3
import threading
from collections.abc import Sequence
from datetime import datetime
from pathlib import Path
from typing import Any
from urllib.parse import quote

from learner.errors import StoreError

RATE_WINDOW = 30
"""Evaluations over which evaluations per minute is measured (the most recent ones)."""
TOP_LAWS = 5


def epoch_ms(utc: str | None) -> float | None:
    """An ISO 8601 timestamp as milliseconds since the epoch (what the page's clock uses)."""
    if not utc:
        return None
    return datetime.fromisoformat(utc).timestamp() * 1e3


class CampaignReader:
    """Incremental, read-only view of one campaign store (safe to call from several threads)."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        if not self.path.is_file():
            raise StoreError(
                f"campaign store {str(self.path)!r} does not exist; give the --store FILE of a campaign "
                "(lgpc campaign, learn or demo --store FILE)"
            )
        uri = f"file:{quote(str(self.path.resolve()))}?mode=ro"
        self._lock = threading.Lock()
        try:
            self._db = sqlite3.connect(
                uri, uri=True, isolation_level=None, timeout=5.0, check_same_thread=False
            )
            tables = {row[0] for row in self._db.execute("SELECT name FROM sqlite_master WHERE type='table'")}
        except sqlite3.DatabaseError as exc:
            raise StoreError(f"{str(self.path)!r} is not a campaign store: {exc}") from None
        missing = {"meta", "evaluations", "generations", "rankings", "laws", "runs", "stops"} - tables
        if missing:
            self._db.close()
            raise StoreError(
                f"{str(self.path)!r} is not a campaign store (no {', '.join(sorted(missing))} table)"
            )
        self._data_version: int | None = None
        self._expressions: dict[str, str] = {}

    def close(self) -> None:
        """Close the connection."""
        with self._lock:
            self._db.close()

    def _rows(self, sql: str, parameters: Sequence[Any] = ()) -> list[sqlite3.Row]:
        with self._lock:
            self._db.row_factory = sqlite3.Row
            try:
                return list(self._db.execute(sql, parameters).fetchall())
            finally:
                self._db.row_factory = None

    def changed(self) -> bool:
        """True at the first call and whenever another connection committed since the last call."""
        with self._lock:
            version = int(self._db.execute("PRAGMA data_version").fetchone()[0])
        if version == self._data_version:
            return False
        self._data_version = version
        return True

    # ----- evaluations -------------------------------------------------------------------

    def evaluations_after(self, idx: int) -> list[dict[str, Any]]:
        """Every committed evaluation with an index above ``idx``: the J plot's points."""
        rows = self._rows(
            "SELECT idx, kind, purpose, generation, law_hash, j, valid, source, committed_utc"
            " FROM evaluations WHERE idx > ? ORDER BY idx",
            (idx,),
        )
        return [
            {
                "idx": row["idx"],
                "kind": row["kind"],
                "purpose": row["purpose"],
                "generation": row["generation"],
                "law_hash": row["law_hash"],
                "j": row["j"],
                "valid": bool(row["valid"]),
                "source": row["source"],
                "committed_ms": epoch_ms(row["committed_utc"]),
            }
            for row in rows
        ]

    def result(self, idx: int) -> dict[str, Any] | None:
        """The stored EvaluationResult of one evaluation (as JSON data) with its context, or None."""
        rows = self._rows(
            "SELECT idx, kind, purpose, generation, law_hash, source, result_json FROM evaluations"
            " WHERE idx = ?",
            (idx,),
        )
        if not rows:
            return None
        row = rows[0]
        return {
            "idx": row["idx"],
            "kind": row["kind"],
            "purpose": row["purpose"],
            "generation": row["generation"],
            "law_hash": row["law_hash"],
            "source": row["source"],
            "result": json.loads(row["result_json"]),
        }

    def latest_result(self, kind: str = "law", source: str | None = None) -> dict[str, Any] | None:
        """The most recent evaluation of ``kind`` (optionally from one loop endpoint), or None."""
        sql = "SELECT MAX(idx) AS idx FROM evaluations WHERE kind = ?"
        parameters: list[Any] = [kind]
        if source is not None:
            sql += " AND source = ?"
            parameters.append(source)
        rows = self._rows(sql, parameters)
        if not rows or rows[0]["idx"] is None:
            return None
        return self.result(int(rows[0]["idx"]))

    def latest_with_trace_file(self, source: str) -> dict[str, Any] | None:
        """The latest evaluation from loop ``source`` whose result names a trace file, or None."""
        rows = self._rows(
            "SELECT idx FROM evaluations WHERE source = ?"
            " AND json_extract(result_json, '$.trace_ref') IS NOT NULL ORDER BY idx DESC LIMIT 1",
            (source,),
        )
        return self.result(int(rows[0]["idx"])) if rows else None

    def trace_row(self, idx: int) -> sqlite3.Row | None:
        """The fullest stored trace of an evaluation (``full`` before ``short``), or None."""
        rows = self._rows(
            "SELECT kind, start_sample, n_samples, n_channels, cp, commands FROM traces WHERE eval_idx = ?"
            " ORDER BY CASE kind WHEN 'full' THEN 0 ELSE 1 END LIMIT 1",
            (idx,),
        )
        return rows[0] if rows else None

    def latest_traced(self) -> int | None:
        """The latest evaluation whose stored trace has valve commands, or None."""
        rows = self._rows("SELECT MAX(eval_idx) AS idx FROM traces WHERE commands IS NOT NULL")
        return None if not rows or rows[0]["idx"] is None else int(rows[0]["idx"])

    def evaluation_of_law(self, law_hash: str) -> int | None:
        """The evaluation of a law to show: the latest with a full trace, else with any trace, else any."""
        rows = self._rows(
            "SELECT e.idx FROM evaluations e LEFT JOIN traces t ON t.eval_idx = e.idx WHERE e.law_hash = ?"
            " ORDER BY CASE t.kind WHEN 'full' THEN 0 WHEN 'short' THEN 1 ELSE 2 END, e.idx DESC LIMIT 1",
            (law_hash,),
        )
        return int(rows[0]["idx"]) if rows else None

    # ----- the campaign's summary --------------------------------------------------------

    def summary(self) -> dict[str, Any]:
        """Identity, generations, best laws, stopping progress, rate and ETA of the campaign."""
        meta = {row["key"]: row["value"] for row in self._rows("SELECT key, value FROM meta")}
        config = json.loads(meta["config_json"]) if "config_json" in meta else {}
        generations = [
            {
                "generation": row["generation"],
                "best_cost": row["best_cost"],
                "n_evaluations": row["n_evaluations"],
                "ranked": row["ranked_utc"] is not None,
            }
            for row in self._rows(
                "SELECT generation, best_cost, n_evaluations, ranked_utc FROM generations ORDER BY generation"
            )
        ]
        stops = self._rows(
            "SELECT generation, reason, stopped_utc FROM stops ORDER BY generation DESC LIMIT 1"
        )
        runs = self._rows(
            "SELECT run, started_utc, last_active_utc, elapsed_s, command, evaluator, status FROM runs"
            " ORDER BY run"
        )
        count = self._rows("SELECT COUNT(*) AS n FROM evaluations")[0]["n"]
        rate = self._rate_per_min()
        stopping = config.get("stopping", {})
        elapsed_s = float(sum(row["elapsed_s"] for row in runs))
        progress = stopping_progress(stopping, generations, int(count), elapsed_s)
        return {
            "store": str(self.path),
            "preset": meta.get("preset"),
            "seed": meta.get("campaign_seed"),
            "description": config.get("description", ""),
            "population": config.get("evolution", {}).get("population"),
            "created_utc": meta.get("created_utc"),
            "evaluations": int(count),
            "generations": generations,
            "best_laws": self.best_laws(TOP_LAWS),
            "stopping": progress,
            "stopped": None
            if not stops
            else {"generation": stops[0]["generation"], "reason": stops[0]["reason"]},
            "run": None if not runs else _run_summary(runs[-1]),
            "elapsed_s": elapsed_s,
            "evals_per_min": rate,
            "eta_s": eta_seconds(stopping, generations, int(count), elapsed_s, rate, bool(stops)),
        }

    def _rate_per_min(self) -> float | None:
        """Evaluations per minute over the latest ``RATE_WINDOW`` evaluations of the current run."""
        rows = self._rows(
            "SELECT committed_utc FROM evaluations WHERE run = (SELECT MAX(run) FROM evaluations)"
            " ORDER BY idx DESC LIMIT ?",
            (RATE_WINDOW,),
        )
        if len(rows) < 2:
            return None
        newest, oldest = epoch_ms(rows[0][0]), epoch_ms(rows[-1][0])
        if newest is None or oldest is None or newest <= oldest:
            return None
        return (len(rows) - 1) / ((newest - oldest) / 60e3)

    def best_laws(self, top: int) -> list[dict[str, Any]]:
        """The top distinct actuations of the last ranked generation (as ``lgpc status`` lists them)."""
        last = self._rows("SELECT MAX(generation) AS g FROM rankings")[0]["g"]
        if last is None:
            return []
        rows = self._rows(
            "SELECT r.rank, r.law_hash, r.cost, r.n_evaluations, r.cost_std, r.status,"
            " l.simplified_expression, l.exact_expression, l.effective_json,"
            " COALESCE(l.actuation_key, r.merge_key) AS actuation"
            " FROM rankings r JOIN laws l ON l.law_hash = r.law_hash WHERE r.generation = ? ORDER BY r.rank",
            (last,),
        )
        found: list[dict[str, Any]] = []
        actuations: set[str] = set()
        for row in rows:
            if row["status"] != "evaluated" or row["actuation"] in actuations:
                continue
            actuations.add(row["actuation"])
            found.append(
                {
                    "generation": last,
                    "rank": row["rank"],
                    "law_hash": row["law_hash"],
                    "cost": row["cost"],
                    "cost_std": row["cost_std"],
                    "n_evaluations": row["n_evaluations"],
                    "expression": row["simplified_expression"]
                    or row["exact_expression"]
                    or self._exact(row["law_hash"], row["effective_json"]),
                    "rendered": row["simplified_expression"] is not None,
                }
            )
            if len(found) == top:
                break
        return found

    def expression(self, law_hash: str) -> str | None:
        """A law's readable expression: the campaign's simplified one, else the exact form."""
        rows = self._rows(
            "SELECT simplified_expression, exact_expression, effective_json FROM laws WHERE law_hash = ?",
            (law_hash,),
        )
        if not rows:
            return None
        row = rows[0]
        return (
            row["simplified_expression"]
            or row["exact_expression"]
            or self._exact(law_hash, row["effective_json"])
        )

    def _exact(self, law_hash: str, effective_json: str) -> str:
        """A law the campaign has not rendered yet, as its exact form with rounded constants (no sympy,
        so it costs microseconds; shared sub-expressions are named ``t1``, ...)."""
        if law_hash not in self._expressions:
            from learner.lgp.expression import simplified_expression
            from protocol.law import LawSpec

            law = LawSpec.model_validate_json(effective_json)
            self._expressions[law_hash] = simplified_expression(law, sympy_max_nodes=0)
        return self._expressions[law_hash]


def _run_summary(row: sqlite3.Row) -> dict[str, Any]:
    return {
        "run": row["run"],
        "status": row["status"],
        "command": row["command"],
        "evaluator": row["evaluator"],
        "started_utc": row["started_utc"],
        "last_active_ms": epoch_ms(row["last_active_utc"]),
    }


def _ranked(generations: list[dict[str, Any]]) -> list[dict[str, Any]]:
    return [g for g in generations if g["ranked"] and g["best_cost"] is not None]


def stopping_progress(
    stopping: dict[str, Any], generations: list[dict[str, Any]], evaluations: int, elapsed_s: float
) -> list[dict[str, Any]]:
    """Each configured stopping criterion with how far the campaign is towards it (fraction 0..1)."""
    ranked = _ranked(generations)
    best = [g["best_cost"] for g in ranked]
    items: list[dict[str, Any]] = []
    if stopping.get("generations"):
        limit = int(stopping["generations"])
        items.append(
            {
                "name": "generations",
                "text": f"{len(ranked)} of {limit} generations",
                "fraction": len(ranked) / limit,
            }
        )
    target = stopping.get("target_j")
    if target is not None:
        text = f"best J {best[-1]:.4f}, target {target}" if best else f"target J {target}"
        items.append(
            {"name": "target_j", "text": text, "fraction": 1.0 if best and best[-1] <= target else None}
        )
    k = int(stopping.get("no_improvement_generations") or 0)
    if k:
        since = _generations_without_improvement(best, float(stopping.get("min_improvement") or 0.0))
        items.append(
            {
                "name": "no_improvement_generations",
                "text": f"{since} of {k} generations without improvement",
                "fraction": min(1.0, since / k),
            }
        )
    budget = int(stopping.get("max_evaluations") or 0)
    if budget:
        items.append(
            {
                "name": "max_evaluations",
                "text": f"{evaluations} of {budget} evaluations",
                "fraction": min(1.0, evaluations / budget),
            }
        )
    wall = float(stopping.get("max_wall_time_s") or 0.0)
    if wall:
        items.append(
            {
                "name": "max_wall_time_s",
                "text": f"{elapsed_s:.0f} of {wall:g} s",
                "fraction": min(1.0, elapsed_s / wall),
            }
        )
    return items


def _generations_without_improvement(best: list[float], min_improvement: float) -> int:
    """Generations since the best J last improved by more than ``min_improvement``."""
    since = 0
    reference = best[0] if best else None
    for cost in best[1:]:
        assert reference is not None
        if reference - cost > min_improvement:
            reference, since = cost, 0
        else:
            since += 1
    return since


def eta_seconds(
    stopping: dict[str, Any],
    generations: list[dict[str, Any]],
    evaluations: int,
    elapsed_s: float,
    rate_per_min: float | None,
    stopped: bool,
) -> float | None:
    """Estimated seconds left: the generation limit (or evaluation budget) at the current rate, within
    the wall-time budget; None when nothing bounds the campaign or no rate is known yet."""
    if stopped:
        return 0.0
    candidates: list[float] = []
    ranked = _ranked(generations)
    rate_per_s = None if not rate_per_min else rate_per_min / 60.0
    if rate_per_s and stopping.get("generations") and ranked:
        per_generation = ranked[-1]["n_evaluations"] / len(ranked)
        remaining = per_generation * int(stopping["generations"]) - evaluations
        candidates.append(max(0.0, remaining) / rate_per_s)
    budget = int(stopping.get("max_evaluations") or 0)
    if rate_per_s and budget:
        candidates.append(max(0, budget - evaluations) / rate_per_s)
    wall = float(stopping.get("max_wall_time_s") or 0.0)
    if wall:
        candidates.append(max(0.0, wall - elapsed_s))
    return min(candidates) if candidates else None
