"""The evaluation ledger: numbers every evaluation, replays recorded ones, commits new ones first.

Evaluation ``index`` is the campaign's count of evaluations asked for so far, so a
resumed campaign asks for the same index with the same law and seed; the ledger then
hands back the recorded result instead of running it again. A new result is committed
to the store before the evaluator is told it may drop it.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any, cast

from learner.errors import EvaluatorError, ReplayDivergenceError
from learner.evaluators.base import (
    BaselineRef,
    Completed,
    EvaluationTask,
    Evaluator,
    KeepsResults,
    TaskKind,
    Timeline,
    task_seed,
)
from learner.store import CampaignStore, RecordedEvaluation
from learner.traces import TraceBlob
from protocol.law import LawSpec
from protocol.results import EvaluationResult


@dataclass
class Request:
    """An evaluation the campaign asks for, with the context the store keeps beside its result."""

    task: EvaluationTask
    purpose: str
    generation: int
    law_hash: str | None = None
    merge_key: str | None = None
    baseline_idx: int | None = None
    n_outputs: int = 1

    def context(self) -> dict[str, Any]:
        """Columns of the evaluations row that the result itself does not carry."""
        return {
            "kind": self.task.kind,
            "purpose": self.purpose,
            "generation": self.generation,
            "law_hash": self.law_hash,
            "merge_key": self.merge_key,
            "seed": self.task.seed,
            "baseline_idx": self.baseline_idx,
            "n_outputs": self.n_outputs,
        }


@dataclass(frozen=True)
class Outcome:
    """What the campaign learns from one evaluation, fresh or replayed."""

    index: int
    j: float | None
    mean_cp: float
    valid: bool
    replayed: bool
    trace: TraceBlob | None = None
    result: EvaluationResult | None = None
    """The whole result of a fresh evaluation (a replayed one's is in the store)."""


@dataclass
class LedgerStats:
    """Counters for progress and the benchmark."""

    replayed: int = 0
    evaluated: int = 0
    submitted: int = 0
    commit_s: float = 0.0
    wait_s: float = 0.0
    per_purpose: dict[str, int] = field(default_factory=dict)


class Ledger:
    """Numbers, replays, submits and commits evaluations for one campaign run."""

    def __init__(
        self,
        store: CampaignStore,
        evaluator: Evaluator,
        campaign_seed: int,
        on_outcome: Callable[[Outcome], None] | None = None,
        collect_timeout_s: float = 1.0,
    ) -> None:
        self.store = store
        self.evaluator = evaluator
        self.campaign_seed = campaign_seed
        self.recorded: dict[int, RecordedEvaluation] = store.recorded_evaluations()
        self.next_index = 0
        self.stats = LedgerStats()
        self._on_outcome = on_outcome
        self._collect_timeout_s = collect_timeout_s
        self._early: dict[int, Completed] = {}
        """Results that arrived before the campaign asked for them (a loop's spool after a restart)."""

    def request(
        self,
        kind: str,
        purpose: str,
        generation: int,
        timeline: Timeline,
        *,
        law: LawSpec | None = None,
        law_hash: str | None = None,
        merge_key: str | None = None,
        baseline: BaselineRef | None = None,
        baseline_idx: int | None = None,
        short_trace_samples: int = 0,
        full_trace: bool = False,
        trace_compression: int = 1,
        plant_overrides: dict[str, Any] | None = None,
        n_outputs: int = 1,
    ) -> Request:
        """The next evaluation index, with its seed from (campaign seed, index)."""
        index = self.next_index
        self.next_index += 1
        task = EvaluationTask(
            index=index,
            kind=cast(TaskKind, kind),
            seed=task_seed(self.campaign_seed, index),
            timeline=timeline,
            law=law,
            baseline=baseline,
            short_trace_samples=short_trace_samples,
            full_trace=full_trace,
            trace_compression=trace_compression,
            plant_overrides=dict(plant_overrides or {}),
        )
        return Request(task, purpose, generation, law_hash, merge_key, baseline_idx, n_outputs)

    def run(self, requests: Sequence[Request], want_trace: bool = False) -> dict[int, Outcome]:
        """Outcomes of every request: recorded ones replayed, the rest evaluated and committed."""
        outcomes: dict[int, Outcome] = {}
        waiting: dict[int, Request] = {}
        claimed: list[Completed] = []
        replayed: list[int] = []
        for request in requests:
            index = request.task.index
            recorded = self.recorded.get(index)
            if recorded is not None:
                self._check_same(request, recorded)
                replayed.append(index)
                trace = self.store.trace(recorded.idx) if want_trace else None
                outcome = Outcome(recorded.idx, recorded.j, recorded.mean_cp, recorded.valid, True, trace)
                outcomes[recorded.idx] = outcome
                self.stats.replayed += 1
                self._notify(outcome)
                continue
            waiting[index] = request
            early = self._early.pop(index, None)
            if early is not None:
                if request.task.kind == "law" and early.result.law_hash != request.law_hash:
                    self.evaluator.acknowledge([index])
                else:
                    claimed.append(early)
        if replayed and isinstance(self.evaluator, KeepsResults):
            # A result committed just before the learner died was never acknowledged: the loop
            # still keeps it (and re-sent it on connect); acknowledging the replayed index drops it.
            self.evaluator.acknowledge(replayed)
        submit = [
            request.task for index, request in waiting.items() if all(c.index != index for c in claimed)
        ]
        if submit:
            self.evaluator.submit(submit)
            self.stats.submitted += len(submit)
        if claimed:
            self._accept(claimed, waiting, outcomes)
        while waiting:
            started = time.perf_counter()
            batch = self.evaluator.collect(self._collect_timeout_s)
            self.stats.wait_s += time.perf_counter() - started
            # A loop may deliver two results for one index (a result it kept for a killed
            # learner, and the re-run of the re-sent task): the first is recorded, and the
            # acknowledgement of the index releases both.
            fresh = _first_per_index(c for c in batch if c.index in waiting)
            stale = [c.index for c in batch if c.index not in waiting and c.index in self.recorded]
            for completed in batch:
                if completed.index not in waiting and completed.index not in self.recorded:
                    self._early[completed.index] = completed
            if stale:
                self.evaluator.acknowledge(stale)
            self._accept(fresh, waiting, outcomes)
        return outcomes

    def _accept(
        self, fresh: list[Completed], waiting: dict[int, Request], outcomes: dict[int, Outcome]
    ) -> None:
        """Commit new results, then acknowledge them, then hand them to the campaign."""
        if not fresh:
            return
        started = time.perf_counter()
        self.store.commit_evaluations([(c, waiting[c.index].context()) for c in fresh])
        self.stats.commit_s += time.perf_counter() - started
        self.evaluator.acknowledge([c.index for c in fresh])
        for completed in fresh:
            request = waiting.pop(completed.index)
            self._check_result(request, completed)
            result = completed.result
            outcome = Outcome(
                completed.index,
                result.j,
                result.mean_cp,
                result.valid,
                False,
                completed.short_trace,
                result,
            )
            outcomes[completed.index] = outcome
            self.recorded[completed.index] = RecordedEvaluation(
                completed.index,
                request.task.kind,
                request.purpose,
                request.generation,
                request.law_hash,
                request.task.seed,
                result.j,
                result.mean_cp,
                result.valid,
                "",
            )
            self.stats.evaluated += 1
            self.stats.per_purpose[request.purpose] = self.stats.per_purpose.get(request.purpose, 0) + 1
            self._notify(outcome)

    def _notify(self, outcome: Outcome) -> None:
        if self._on_outcome is not None:
            self._on_outcome(outcome)

    def _check_same(self, request: Request, recorded: RecordedEvaluation) -> None:
        if (recorded.kind, recorded.law_hash, recorded.seed) != (
            request.task.kind,
            request.law_hash,
            request.task.seed,
        ):
            raise ReplayDivergenceError(
                f"evaluation {recorded.idx} in {str(self.store.path)!r} was a {recorded.kind} of law "
                f"{recorded.law_hash} (seed {recorded.seed}); this run asks for a {request.task.kind} of "
                f"{request.law_hash} (seed {request.task.seed}). The store was written by another version "
                "of lgpc or another configuration; resume with the same ones, or start a new store"
            )

    def _check_result(self, request: Request, completed: Completed) -> None:
        result = completed.result
        if request.task.kind == "law" and result.kind == "law" and result.law_hash != request.law_hash:
            raise EvaluatorError(
                f"evaluation {completed.index}: the back end evaluated law {result.law_hash}, "
                f"not the law {request.law_hash} it was sent"
            )


def _first_per_index(results: Iterable[Completed]) -> list[Completed]:
    """The first result of each evaluation index, in arrival order."""
    first: dict[int, Completed] = {}
    for completed in results:
        first.setdefault(completed.index, completed)
    return list(first.values())
