"""Live progress of a campaign: generation, evaluations done and remaining, best J, ETA.

A rich display on a terminal; nothing but the structured log lines otherwise.
"""

from __future__ import annotations

import sys
import time
from types import TracebackType
from typing import Any

from learner.config import CampaignConfig
from learner.engine import GenerationReport
from learner.ledger import Outcome
from learner.logs import get_logger


def evaluations_per_generation(config: CampaignConfig) -> int:
    """Evaluations a generation costs at most: one per individual, the re-evaluations, a baseline."""
    refinements = config.refinements
    return config.evolution.population + refinements.reevaluate_top * refinements.reevaluations + 1


class CampaignProgress:
    """Receives the campaign's callbacks; shows a rich bar on a terminal and logs each generation."""

    def __init__(self, config: CampaignConfig, enabled: bool | None = None) -> None:
        self.config = config
        self.enabled = sys.stderr.isatty() if enabled is None else enabled
        self.log = get_logger("lgpc.campaign")
        generations = config.stopping.generations
        self.total_generations = generations or None
        self.per_generation = evaluations_per_generation(config)
        self.done = 0
        self.replayed = 0
        self.best: float | None = None
        self.generation = 0
        self._started = time.monotonic()
        self._progress: Any = None
        self._task: Any = None

    def __enter__(self) -> CampaignProgress:
        if self.enabled:
            from rich.progress import (
                BarColumn,
                MofNCompleteColumn,
                Progress,
                TextColumn,
                TimeRemainingColumn,
            )

            self._progress = Progress(
                TextColumn("[bold]generation {task.fields[generation]}"),
                BarColumn(),
                MofNCompleteColumn(),
                TextColumn("evaluations  best J {task.fields[best]}"),
                TimeRemainingColumn(),
                transient=False,
            )
            self._progress.__enter__()
            total = self.per_generation * self.total_generations if self.total_generations else None
            self._task = self._progress.add_task("campaign", total=total, generation="-", best="-")
        return self

    def __exit__(
        self,
        kind: type[BaseException] | None,
        value: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        if self._progress is not None:
            self._progress.__exit__(kind, value, traceback)

    def generation_started(self, generation: int, size: int) -> None:
        """A generation of ``size`` individuals is about to be evaluated."""
        self.generation = generation
        self._update()

    def outcome(self, outcome: Outcome) -> None:
        """One evaluation finished (or was replayed from the store)."""
        self.done += 1
        self.replayed += int(outcome.replayed)
        self._update()

    def generation_done(self, report: GenerationReport) -> None:
        """Log the generation's best and refresh the estimate of what remains."""
        self.best = report.best_cost
        if self.total_generations:
            remaining = self.total_generations - report.generation
            mean = report.evaluations / report.generation
            if self._progress is not None:
                self._progress.update(self._task, total=report.evaluations + int(remaining * mean))
        self.log.info(
            "generation_ranked",
            generation=report.generation,
            best_j=round(report.best_cost, 5),
            best_law=report.best_hash,
            evaluations=report.evaluations,
            penalized=report.penalized,
            distinct=report.distinct,
            replayed=report.replayed,
            wall_s=round(report.wall_s, 3),
            overhead_ms=round(report.overhead_s * 1e3, 1),
            **({} if report.diversity is None else report.diversity.as_dict()),
        )
        self._update()

    def _update(self) -> None:
        if self._progress is None:
            return
        best = "-" if self.best is None else f"{self.best:.4f}"
        self._progress.update(self._task, completed=self.done, generation=self.generation, best=best)
