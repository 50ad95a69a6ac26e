"""Everything a report needs, read once from a campaign store (read-only; nothing is written back).

Individuals carry the cost of their generation's ranking; evaluations carry the whole
``EvaluationResult``; traces are decoded on request. Plain read queries go through
``CampaignStore.query`` and its other read functions.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from learner.errors import StoreError
from learner.store import CampaignStore
from protocol.constants import N_SENSORS, SAMPLE_RATE_HZ
from protocol.inputs import parse_input
from protocol.law import LawSpec
from protocol.results import EvaluationResult

EVALUATED = "evaluated"
"""Ranking status of an individual whose cost comes from evaluations (others were penalised)."""


@dataclass(frozen=True)
class Trace:
    """A stored sensor trace: Cp (N x 16, float64), the valve lines applied (N x 4), the law's k at row 0."""

    eval_idx: int
    kind: str
    cp: NDArray[np.float64]
    lines: NDArray[np.uint8] | None
    k0: int

    @property
    def n_samples(self) -> int:
        """Rows of the trace."""
        return int(self.cp.shape[0])


@dataclass(frozen=True)
class Evaluation:
    """One committed evaluation with its campaign context."""

    idx: int
    kind: str
    purpose: str
    generation: int
    law_hash: str | None
    merge_key: str | None
    j: float | None
    valid: bool
    result: EvaluationResult

    @property
    def rig_time_s(self) -> float:
        """Rest + settle + window: the time this evaluation occupies a rig."""
        return self.result.rest_s + self.result.settle_s + self.result.window_s


@dataclass(frozen=True)
class LawInfo:
    """A distinct law (by hash): its effective program and the expressions the store rendered."""

    law_hash: str
    law: LawSpec
    reads_only_harmonics: bool
    exact_expression: str | None
    simplified_expression: str | None
    first_generation: int

    @cached_property
    def inputs_read(self) -> list[str]:
        """Canonical names of the inputs the effective law reads."""
        return [parse_input(name).name for name in self.law.inputs_read()]


@dataclass(frozen=True)
class Individual:
    """One member of a ranked generation with its place and cost in that generation's ranking."""

    generation: int
    position: int
    law_hash: str
    merge_key: str
    operator: str
    preeval: str
    rank: int
    cost: float
    cost_std: float | None
    n_evaluations: int
    status: str

    @property
    def evaluated(self) -> bool:
        """True when the cost is a measured J (not a penalty)."""
        return self.status == EVALUATED


@dataclass
class CampaignData:
    """The campaign as the report reads it."""

    path: Path
    meta: dict[str, str]
    config: dict[str, Any]
    laws: dict[str, LawInfo]
    individuals: list[Individual]
    evaluations: list[Evaluation]
    baselines_by_generation: dict[int, int]
    stop_reason: str | None
    trace_index: dict[tuple[int, str], int] = field(default_factory=dict)
    _store: CampaignStore | None = None

    @property
    def name(self) -> str:
        """The campaign's name: its store file without the suffix."""
        return self.path.stem

    @property
    def preset(self) -> str:
        """The preset the configuration started from ('' when none)."""
        return self.meta.get("preset") or str(self.config.get("preset") or "")

    @property
    def generations(self) -> list[int]:
        """Ranked generations, in order."""
        return sorted({ind.generation for ind in self.individuals})

    @property
    def n_outputs(self) -> int:
        """1 (all edges in unison) or 4 (independent edges)."""
        return int(self.config.get("laws", {}).get("n_outputs", 1))

    @property
    def inputs(self) -> list[str]:
        """The campaign's candidate inputs, canonical names, in configuration order."""
        names = self.config.get("laws", {}).get("inputs", [])
        return [parse_input(name).name for name in names]

    def generation(self, generation: int) -> list[Individual]:
        """A generation's individuals in rank order."""
        return sorted((i for i in self.individuals if i.generation == generation), key=lambda i: i.rank)

    def evaluations_of(self, law_hash: str) -> list[Evaluation]:
        """Valid law evaluations of one law, in order."""
        return [e for e in self.evaluations if e.law_hash == law_hash and e.kind == "law" and e.valid]

    def trace(self, eval_idx: int, kind: str) -> Trace | None:
        """Decode a stored trace (Cp as float64, first 16 channels)."""
        if (eval_idx, kind) not in self.trace_index or self._store is None:
            return None
        blob = self._store.trace(eval_idx, kind)
        if blob is None:
            return None
        cp = np.ascontiguousarray(blob.cp_array()[:, :N_SENSORS], dtype=np.float64)
        lines = blob.commands_array()
        evaluation = self.evaluation(eval_idx)
        settle = evaluation.result.settle_s if evaluation is not None else 0.0
        return Trace(
            eval_idx,
            kind,
            cp,
            None if lines is None else np.ascontiguousarray(lines),
            round(settle * SAMPLE_RATE_HZ),
        )

    def evaluation(self, idx: int) -> Evaluation | None:
        """The evaluation of index ``idx``."""
        return self._by_idx.get(idx)

    @cached_property
    def _by_idx(self) -> dict[int, Evaluation]:
        return {e.idx: e for e in self.evaluations}

    def first_trace_idx(self, law_hash: str, kind: str) -> int | None:
        """Index of the law's earliest evaluation that kept a trace of ``kind``."""
        for e in self.evaluations:
            if e.law_hash == law_hash and e.kind == "law" and e.valid and (e.idx, kind) in self.trace_index:
                return e.idx
        return None

    def baseline_trace_idx(self, generation: int | None = None) -> int | None:
        """The unforced trace of a generation's baseline (else the latest baseline with a trace)."""
        if generation is not None:
            idx = self.baselines_by_generation.get(generation)
            if idx is not None and (idx, "short") in self.trace_index:
                return idx
        found = [
            e.idx for e in self.evaluations if e.kind == "baseline" and (e.idx, "short") in self.trace_index
        ]
        return found[-1] if found else None

    def close(self) -> None:
        """Close the store connection."""
        if self._store is not None:
            self._store.close()
            self._store = None


def load_campaign(store_path: str | Path) -> CampaignData:
    """Read a campaign store; StoreError when it is missing or not a campaign store."""
    path = Path(store_path)
    store = CampaignStore(path, create=False)
    try:
        meta = store.meta()
        config = json.loads(meta.get("config_json", "{}"))
        laws = {
            row["law_hash"]: LawInfo(
                row["law_hash"],
                LawSpec.model_validate_json(row["effective_json"]),
                bool(row["reads_only_harmonics"]),
                row["exact_expression"],
                row["simplified_expression"],
                int(row["first_generation"]),
            )
            for row in store.query(
                "SELECT law_hash, effective_json, reads_only_harmonics, exact_expression,"
                " simplified_expression,"
                " first_generation FROM laws"
            )
        }
        individuals = [
            Individual(
                int(row["generation"]),
                int(row["position"]),
                row["law_hash"],
                row["merge_key"],
                row["operator"],
                row["preeval"],
                int(row["rank"]),
                float(row["cost"]),
                None if row["cost_std"] is None else float(row["cost_std"]),
                int(row["n_evaluations"]),
                row["status"],
            )
            for row in store.query(
                "SELECT i.generation, i.position, i.law_hash, i.merge_key, i.operator, i.preeval,"
                " r.rank, r.cost,"
                " r.cost_std, r.n_evaluations, r.status FROM individuals i JOIN rankings r"
                " ON r.generation = i.generation AND r.position = i.position ORDER BY i.generation, r.rank"
            )
        ]
        evaluations = [
            Evaluation(
                int(row["idx"]),
                row["kind"],
                row["purpose"],
                int(row["generation"]),
                row["law_hash"],
                row["merge_key"],
                None if row["j"] is None else float(row["j"]),
                bool(row["valid"]),
                EvaluationResult.model_validate_json(row["result_json"]),
            )
            for row in store.query(
                "SELECT idx, kind, purpose, generation, law_hash, merge_key, j, valid, result_json"
                " FROM evaluations"
                " ORDER BY idx"
            )
        ]
        baselines = {
            int(row["generation"]): int(row["baseline_idx"])
            for row in store.query(
                "SELECT generation, baseline_idx FROM generations WHERE baseline_idx IS NOT NULL"
            )
        }
        stops = store.query("SELECT reason FROM stops ORDER BY generation DESC LIMIT 1")
        trace_index = {
            (int(row["eval_idx"]), row["kind"]): int(row["n_samples"])
            for row in store.query("SELECT eval_idx, kind, n_samples FROM traces")
        }
    except (KeyError, ValueError) as exc:
        store.close()
        raise StoreError(f"{str(path)!r} holds records this report cannot read: {exc}") from None
    except BaseException:
        store.close()
        raise
    missing = {ind.law_hash for ind in individuals} - set(laws)
    if missing:
        store.close()
        raise StoreError(
            f"{str(path)!r} has individuals whose laws are missing from its laws table: {sorted(missing)[:3]}"
        )
    return CampaignData(
        path=path,
        meta=meta,
        config=config,
        laws=laws,
        individuals=individuals,
        evaluations=evaluations,
        baselines_by_generation=baselines,
        stop_reason=stops[0]["reason"] if stops else None,
        trace_index=trace_index,
        _store=store,
    )
