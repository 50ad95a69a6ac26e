"""Quality of the SIMFF preset on the simulated plant: best law after 5 generations vs J*.

For each campaign seed: run the SIMFF preset (population 50, 5 generations, the paper's
re-evaluations, no seeding) in-process; re-evaluate its best law on 8 fresh plant seeds;
compare with J*, the best periodic forcing of the paper's cases re-evaluated on the same
8 seeds (each seed's J divided by the same baseline). Target: mean J <= J* + 0.01 in at
least 4 of 5 campaign seeds.

    python bench/campaign_quality.py [--campaigns 5] [--fresh 8]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--campaigns", type=int, default=5)
    parser.add_argument("--fresh", type=int, default=8)
    parser.add_argument("--sweep-seeds", type=int, default=3)
    parser.add_argument("--preset", default="SIMFF")
    args = parser.parse_args()

    from learner.config import merge_tables, validate_config
    from learner.engine import Campaign
    from learner.evaluators.base import Timeline
    from learner.evaluators.inprocess import InProcessEvaluator
    from learner.lgp import simplified_expression
    from learner.presets import preset_data
    from learner.reference import best_periodic_forcing, law_on_seeds, reference_on_seeds
    from learner.store import CampaignStore

    config = validate_config(merge_tables(preset_data(args.preset), {}))
    timeline = Timeline(
        config.timeline.settle_s,
        config.timeline.window_s,
        config.timeline.rest_s,
        config.timeline.baseline_window_s,
    )
    fresh = [900_000 + i for i in range(args.fresh)]
    started = time.perf_counter()
    reference = best_periodic_forcing(timeline, seeds=[800_000 + i for i in range(args.sweep_seeds)])
    j_star = reference_on_seeds(reference, timeline, fresh)
    print(f"sweep_best_case: {reference.label}")
    print(f"sweep_best_j_mean: {reference.mean_j:.4f}")
    print(f"j_star_fresh_mean: {np.mean(j_star):.4f}")
    print(f"j_star_fresh_std: {np.std(j_star, ddof=1):.4f}")
    evaluator = InProcessEvaluator()
    passed = 0
    with tempfile.TemporaryDirectory() as folder:
        for campaign_seed in range(1, args.campaigns + 1):
            store = CampaignStore(Path(folder) / f"quality-{campaign_seed}.sqlite")
            result = Campaign(config, campaign_seed, store, evaluator, render_expressions=False).run()
            store.close()
            j_law = law_on_seeds(result.best_law, timeline, fresh)
            margin = float(np.mean(j_law) - np.mean(j_star))
            ok = margin <= 0.01
            passed += ok
            print(f"campaign_{campaign_seed}_best_j_campaign: {result.best_cost:.4f}")
            print(f"campaign_{campaign_seed}_best_j_fresh_mean: {np.mean(j_law):.4f}")
            print(f"campaign_{campaign_seed}_minus_j_star: {margin:+.4f}")
            print(f"campaign_{campaign_seed}_law: {simplified_expression(result.best_law)}")
    print(f"quality_campaigns_within_0.01_of_j_star: {passed}/{args.campaigns}")
    print(f"quality_wall_s: {time.perf_counter() - started:.1f}")


if __name__ == "__main__":
    main()
