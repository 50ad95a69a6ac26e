"""Effective size of the SIMFF population on the simulated plant: distinct command sequences per generation.

For each campaign seed: the SIMFF preset (population 50, 5 generations, the paper's
re-evaluations) in-process, as configured (generation 1 re-drawn,
``refinements.redraw_tries`` 50), with ``redraw_tries = 0`` (the former behaviour,
measured in the same run as the baseline) and with ``distinct_offspring`` on. Prints per generation the median
over campaign seeds of the distinct command sequences among non-constant individuals
(``distinct_laws_per_generation``), of constant individuals, the best J, and generation
1's learner overhead (its re-draws and pre-evaluations included).

    python bench/diversity.py [--campaigns 5] [--preset SIMFF]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np


def run(
    preset: str, seed: int, refinements: dict[str, Any], folder: str, label: str
) -> tuple[list[Any], float]:
    """One campaign with ``refinements`` merged into the preset; its generation reports and wall time."""
    from learner.config import merge_tables, validate_config
    from learner.engine import Campaign
    from learner.evaluators.inprocess import InProcessEvaluator
    from learner.presets import preset_data
    from learner.store import CampaignStore

    config = validate_config(merge_tables(preset_data(preset), {"refinements": refinements}))
    store = CampaignStore(Path(folder) / f"{preset}-{seed}{label}.sqlite")
    try:
        started = time.perf_counter()
        result = Campaign(config, seed, store, InProcessEvaluator(), render_expressions=False).run()
        wall = time.perf_counter() - started
    finally:
        store.close()
    return result.reports, wall


def line(values: list[float], digits: int = 0) -> str:
    return ",".join(f"{v:.{digits}f}" for v in values)


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--campaigns", type=int, default=5)
    parser.add_argument("--preset", default="SIMFF")
    args = parser.parse_args()

    with tempfile.TemporaryDirectory() as folder:
        variants: tuple[tuple[str, dict[str, Any]], ...] = (
            ("", {}),
            ("_without_redraw", {"redraw_tries": 0}),
            ("_distinct_offspring", {"distinct_offspring": True}),
        )
        for label, refinements in variants:
            distinct, constant, best, walls, overhead = [], [], [], [], []
            for seed in range(1, args.campaigns + 1):
                reports, wall = run(args.preset, seed, refinements, folder, label)
                distinct.append([r.diversity.distinct_commands for r in reports])
                constant.append([r.diversity.constant for r in reports])
                best.append([r.best_cost for r in reports])
                walls.append(wall)
                overhead.append(reports[0].overhead_s)
                redrawn = [r.diversity.redrawn for r in reports]
                print(f"campaign_{seed}{label}_distinct_per_generation: {line(distinct[-1])}")
                print(f"campaign_{seed}{label}_redrawn_per_generation: {line(redrawn)}")
            print(f"distinct_laws_per_generation{label}: {line(list(np.median(distinct, axis=0)), 1)}")
            print(f"constant_per_generation{label}: {line(list(np.median(constant, axis=0)), 1)}")
            print(f"best_j_per_generation{label}: {line(list(np.median(best, axis=0)), 4)}")
            print(f"campaign_wall_s{label}: {np.median(walls):.2f}")
            print(f"generation_1_learner_overhead_ms{label}: {1e3 * np.median(overhead):.1f}")


if __name__ == "__main__":
    main()
