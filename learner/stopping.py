"""Stopping criteria, checked after each ranked generation; the first that holds ends the campaign.

Every criterion but the wall-time budget is a function of the campaign's recorded
history, so a resumed campaign stops where the uninterrupted one would. A generation
already recorded in the store is always replayed, whatever the clock says now.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from learner.config import StoppingConfig


@dataclass(frozen=True)
class StopDecision:
    """Whether to stop, and why (the reason is stored with the campaign)."""

    stop: bool
    reason: str = ""


def should_stop(
    stopping: StoppingConfig,
    generation: int,
    best_costs: Sequence[float],
    evaluations_used: int,
    evaluations_last_generation: int,
    elapsed_s: float,
    *,
    next_generation_recorded: bool = False,
) -> StopDecision:
    """Decide after ``generation`` (1-based) given the best cost of every generation so far."""
    if stopping.generations and generation >= stopping.generations:
        return StopDecision(True, f"reached {stopping.generations} generations")
    best = best_costs[-1]
    if stopping.target_j is not None and best <= stopping.target_j:
        return StopDecision(True, f"best J {best:.4f} reached the target {stopping.target_j}")
    k = stopping.no_improvement_generations
    if k and len(best_costs) > k:
        reference = best_costs[-1 - k]
        if reference - best <= stopping.min_improvement:
            return StopDecision(
                True,
                f"no improvement of the best J by more than {stopping.min_improvement} over {k} generations",
            )
    budget = stopping.max_evaluations
    if budget and evaluations_used + evaluations_last_generation > budget:
        return StopDecision(
            True,
            f"evaluation budget: {evaluations_used} used, another generation "
            f"(~{evaluations_last_generation}) "
            f"would pass {budget}",
        )
    if next_generation_recorded:
        return StopDecision(False)
    if stopping.max_wall_time_s and elapsed_s >= stopping.max_wall_time_s:
        return StopDecision(
            True, f"wall-time budget of {stopping.max_wall_time_s:g} s spent ({elapsed_s:.1f} s)"
        )
    return StopDecision(False)
