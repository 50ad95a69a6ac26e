"""The periodic-forcing reference J* (sim_plant.sweep) and re-evaluation of laws on fresh seeds.

Both sides use the sweep's convention: on each plant seed, J = window mean Cp divided by
the mean Cp of a baseline measured on the same seed with the same timeline.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from learner.evaluators.base import Timeline
from protocol.law import LawSpec


@dataclass(frozen=True)
class Reference:
    """The best periodic forcing of a sweep: its case, label and mean J over the sweep's seeds."""

    case: object
    label: str
    mean_j: float
    std_j: float


def _settings(timeline: Timeline, seeds: Sequence[int]) -> object:
    from sim_plant.sweep import SweepSettings

    return SweepSettings(
        seeds=tuple(seeds),
        rest_s=timeline.rest_s,
        settle_s=timeline.settle_s,
        window_s=timeline.window_s,
        baseline_window_s=timeline.baseline_window_s,
    )


def best_periodic_forcing(
    timeline: Timeline, seeds: Sequence[int], workers: int = 1, csv_path: str | Path | None = None
) -> Reference:
    """Sweep the paper's periodic cases on ``seeds``; the case of lowest mean J (rows to ``csv_path``)."""
    from sim_plant.sweep import best_row, paper_cases, run_sweep, write_csv

    rows = run_sweep(paper_cases(), _settings(timeline, seeds), workers=workers)  # type: ignore[arg-type]
    if csv_path is not None:
        write_csv(rows, csv_path)
    best = best_row(rows)
    return Reference(best.case, best.label(), best.j_mean, best.j_std)


def reference_on_seeds(reference: Reference, timeline: Timeline, seeds: Sequence[int]) -> list[float]:
    """J of the reference case on each of ``seeds`` (the sweep's per-seed baselines)."""
    from sim_plant.sweep import run_sweep

    row = run_sweep([reference.case], _settings(timeline, seeds))[0]  # type: ignore[list-item, arg-type]
    return list(row.j)


def law_on_seeds(law: LawSpec, timeline: Timeline, seeds: Sequence[int]) -> list[float]:
    """J of ``law`` on each of ``seeds``, divided by the sweep's baseline of the same seed."""
    from rt_loop.law import batch
    from rt_loop.law.compile import compile_law
    from sim_plant.config import PlantConfig
    from sim_plant.sweep import measure_baselines

    config = PlantConfig()
    baselines = measure_baselines(_settings(timeline, seeds), config)  # type: ignore[arg-type]
    compiled = compile_law(law)
    return [
        float(
            batch.evaluate_law(compiled, seed, timeline, plant_config=config).result.mean_cp / baselines[seed]
        )
        for seed in seeds
    ]


FRESH_SEEDS: tuple[int, ...] = tuple(range(900_000, 900_008))
"""Plant seeds of the quality check's re-evaluations (never used by a campaign seed below 10^5)."""


@dataclass(frozen=True)
class QualityRow:
    """One campaign of the quality check: its best law and that law's J on the fresh seeds."""

    campaign_seed: int
    best_cost: float
    fresh_mean_j: float
    margin: float
    law: LawSpec


@dataclass(frozen=True)
class QualityReport:
    """The reference and every campaign of the quality check."""

    reference: Reference
    j_star_fresh: list[float]
    rows: list[QualityRow]

    @property
    def passed(self) -> int:
        """Campaigns whose best law is within 0.01 of J* on the fresh seeds."""
        return sum(row.margin <= 0.01 for row in self.rows)


def quality_check(
    preset: str = "SIMFF",
    campaign_seeds: Sequence[int] = (1, 2, 3, 4, 5),
    fresh_seeds: Sequence[int] = FRESH_SEEDS,
    sweep_seeds: Sequence[int] = (800_000, 800_001, 800_002),
    folder: str | None = None,
) -> QualityReport:
    """Run the preset (no seeding, in-process) per campaign seed; compare its best law with J*."""
    import tempfile

    import numpy as np

    from learner.engine import Campaign
    from learner.evaluators.inprocess import InProcessEvaluator
    from learner.presets import preset_config
    from learner.store import CampaignStore

    config = preset_config(preset)
    timeline = Timeline(
        config.timeline.settle_s,
        config.timeline.window_s,
        config.timeline.rest_s,
        config.timeline.baseline_window_s,
    )
    reference = best_periodic_forcing(timeline, sweep_seeds)
    j_star = reference_on_seeds(reference, timeline, fresh_seeds)
    evaluator = InProcessEvaluator()
    rows = []
    with tempfile.TemporaryDirectory(dir=folder) as scratch:
        for seed in campaign_seeds:
            store = CampaignStore(Path(scratch) / f"quality-{seed}.sqlite")
            try:
                result = Campaign(config, seed, store, evaluator, render_expressions=False).run()
            finally:
                store.close()
            fresh = float(np.mean(law_on_seeds(result.best_law, timeline, fresh_seeds)))
            margin = fresh - float(np.mean(j_star))
            rows.append(QualityRow(seed, result.best_cost, fresh, margin, result.best_law))
    return QualityReport(reference, j_star, rows)
