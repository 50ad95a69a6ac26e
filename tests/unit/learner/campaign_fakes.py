"""Shared helpers of the campaign tests: small configs and a deterministic fake evaluator."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from learner.config import CampaignConfig, merge_tables, validate_config
from learner.engine import Campaign, CampaignResult
from learner.evaluators.base import Completed, EvaluationTask
from learner.presets import preset_data
from learner.store import CampaignStore
from learner.traces import encode_trace
from protocol.results import EvaluationResult, TimingStats

SMALL = {
    "evolution": {"population": 12, "tournament": 4},
    "timeline": {"settle_s": 0.1, "window_s": 1.0, "baseline_window_s": 1.0},
    "stopping": {"generations": 3},
}


def small_config(preset: str = "SIMFF", **sections: dict[str, Any]) -> CampaignConfig:
    """A preset with a small population and short windows, then ``sections`` merged in."""
    data = merge_tables(preset_data(preset), SMALL)
    for name, values in sections.items():
        data = merge_tables(data, {name: values})
    return validate_config(data)


def law_j(law_hash: str, seed: int, spread: float = 0.01) -> float:
    """A fixed landscape: each law has its own mean J, plus seeded noise."""
    base = 0.6 + (int(law_hash[:8], 16) % 1000) / 2500.0
    return float(base + spread * np.random.default_rng(seed).standard_normal())


def fake_result(task: EvaluationTask, j: float | None, valid: bool = True) -> EvaluationResult:
    """A complete EvaluationResult for a fake evaluation."""
    kind = "baseline" if task.kind == "baseline" else "law"
    mean_cp = -0.2 if j is None else -0.2 * j
    return EvaluationResult(
        kind=kind,
        law_hash=task.law.content_hash() if task.law is not None else "off",
        j=j,
        mean_cp=mean_cp,
        baseline_mean_cp=None if task.baseline is None else task.baseline.mean_cp,
        window_s=task.timeline.window_s,
        window_samples=2000,
        settle_s=task.timeline.settle_s,
        rest_s=task.timeline.rest_s,
        duty_cycle=[0.3] * 4,
        switch_count=[10] * 4,
        nan_holds=0,
        guard_deferrals=0,
        timing=TimingStats(clock="unpaced", ticks=2000),
        valid=valid,
        invalid_reasons=[] if valid else ["fake: invalid on purpose"],
        q_pa=137.8,
        calibration_hash="fake",
        started_utc=datetime(2024, 1, 1, tzinfo=UTC),
        first_sample_index=0,
        software_version="test",
        daq="fake",
        seed=task.seed,
    )


def unforced_cp(seed: int, samples: int) -> np.ndarray:
    """A noisy unforced Cp trace (N x 16) around -0.2."""
    return -0.2 + 0.04 * np.random.default_rng(seed).standard_normal((samples, 16))


class FakeEvaluator:
    """Runs tasks instantly: J from ``law_j``; ``invalid(task)`` marks results invalid."""

    durable = False
    description = "fake"

    def __init__(
        self,
        invalid: Callable[[EvaluationTask], bool] | None = None,
        crash_after: int | None = None,
        batch: int = 1000,
    ) -> None:
        self.invalid = invalid or (lambda task: False)
        self.crash_after = crash_after
        self.batch = batch
        self.queue: list[EvaluationTask] = []
        self.sent: list[EvaluationTask] = []
        self.acknowledged: list[int] = []
        self.bound: tuple[str, Sequence[str], int] | None = None

    def bind(self, campaign_id: str, inputs: Sequence[str], max_instructions: int) -> None:
        self.bound = (campaign_id, inputs, max_instructions)

    def submit(self, tasks: Sequence[EvaluationTask]) -> None:
        self.queue.extend(tasks)
        self.sent.extend(tasks)

    def collect(self, timeout_s: float) -> list[Completed]:
        done: list[Completed] = []
        while self.queue and len(done) < self.batch:
            if self.crash_after is not None and len(self.acknowledged) >= self.crash_after:
                raise KeyboardInterrupt("fake crash")
            task = self.queue.pop(0)
            valid = not self.invalid(task)
            if task.kind == "baseline":
                trace = encode_trace(unforced_cp(task.seed, task.short_trace_samples))
                done.append(Completed(task.index, fake_result(task, None, valid), trace, None, "fake"))
            else:
                assert task.law is not None
                j = law_j(task.law.content_hash(), task.seed)
                done.append(Completed(task.index, fake_result(task, j, valid), None, None, "fake"))
        return done

    def acknowledge(self, indices: Sequence[int]) -> None:
        self.acknowledged.extend(indices)

    def pending(self) -> int:
        return len(self.queue)

    def close(self) -> None:
        self.queue.clear()


def run_campaign(
    config: CampaignConfig, seed: int, path: Path, evaluator: Any | None = None
) -> tuple[CampaignResult, CampaignStore, Any]:
    """Run a campaign on a store at ``path``; returns (result, open store, evaluator)."""
    evaluator = evaluator if evaluator is not None else FakeEvaluator()
    store = CampaignStore(path)
    result = Campaign(config, seed, store, evaluator, render_expressions=False).run()
    return result, store, evaluator


def table(store: CampaignStore, sql: str) -> list[tuple[Any, ...]]:
    """Rows of a query as plain tuples."""
    return [tuple(row) for row in store.query(sql)]


COMPARED = {
    "evaluations": "SELECT idx, kind, purpose, generation, law_hash, merge_key, seed, j, mean_cp, valid,"
    " baseline_idx FROM evaluations ORDER BY idx",
    "individuals": "SELECT generation, position, law_hash, merge_key, law_json, operator, parents, preeval"
    " FROM individuals ORDER BY generation, position",
    "rankings": "SELECT generation, rank, position, law_hash, cost, n_evaluations, status FROM rankings"
    " ORDER BY generation, rank",
    "generations": "SELECT generation, rng_state, baseline_idx, best_hash, best_cost, n_evaluations"
    " FROM generations ORDER BY generation",
    "traces": "SELECT eval_idx, kind, n_samples, cp, commands FROM traces ORDER BY eval_idx, kind",
}
"""What must be identical between two runs of the same campaign (timestamps and run ids excluded)."""


def snapshot(store: CampaignStore) -> dict[str, list[tuple[Any, ...]]]:
    """Every compared table of a store."""
    return {name: table(store, sql) for name, sql in COMPARED.items()}
