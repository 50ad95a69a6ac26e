"""The periodic-forcing reference J* on the simulated plant, and re-evaluation on fresh seeds.

J* is the best of the paper's periodic cases (as laws H(h_j - c), learner.periodic); the
fresh-seed comparison divides each seed's J by a baseline measured on that same seed's
plant, for the law and for the reference alike.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from learner.evaluators.base import Timeline
from learner.periodic import periodic_grid
from protocol.law import LawSpec

BASELINE_SEED_OFFSET = 1_000_003


@dataclass(frozen=True)
class Reference:
    """The best periodic forcing found: its law, a label and its mean J over the sweep seeds."""

    law: LawSpec
    label: str
    mean_j: float


def periodic_law(expression: str) -> LawSpec:
    """A periodic forcing H(h_j - c) as a law reading h1..h9 (its threshold is its one constant)."""
    from learner.lgp import law_from_expression, literals_in_expression

    inputs = [f"h{j}" for j in range(1, 10)]
    return law_from_expression(expression, inputs, 1, literals_in_expression(expression))


def reevaluate(law: LawSpec, timeline: Timeline, seeds: Sequence[int]) -> list[float]:
    """J of ``law`` on each plant seed, divided by a baseline of the same plant configuration."""
    from rt_loop import batch
    from rt_loop.compile import compile_law

    compiled = compile_law(law)
    values = []
    for seed in seeds:
        baseline = batch.measure_baseline(seed + BASELINE_SEED_OFFSET, timeline).result.mean_cp
        values.append(float(batch.evaluate_law(compiled, seed, timeline, baseline_mean_cp=baseline).result.j or 0.0))
    return values


def best_periodic_forcing(timeline: Timeline, seeds: Sequence[int], selection: str = "paper") -> Reference:
    """Evaluate every periodic case on ``seeds`` and return the one of lowest mean J."""
    best: Reference | None = None
    for case in periodic_grid(selection):
        law = periodic_law(case.expression)
        mean_j = float(np.mean(reevaluate(law, timeline, seeds)))
        label = f"St_H {case.strouhal:.2f}, duty {case.duty:.0%} ({case.expression})"
        if best is None or mean_j < best.mean_j:
            best = Reference(law, label, mean_j)
    assert best is not None
    return best
