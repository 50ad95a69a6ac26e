"""Quality of the SIMFF preset on the simulated plant: best law after 5 generations vs J*.

For each campaign seed: run the SIMFF preset (population 50, 5 generations, the paper's
re-evaluations, no seeding) in-process; re-evaluate its best law on 8 fresh plant seeds;
compare with J*, the best periodic forcing of the paper's cases (sim_plant.sweep, 3 seeds)
re-evaluated on the same 8 seeds (each seed's J divided by that seed's baseline). Target:
mean J <= J* + 0.01 in at least 4 of 5 campaign seeds.

    python bench/campaign_quality.py [--campaigns 5] [--fresh 8] [--preset SIMFF]
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--campaigns", type=int, default=5)
    parser.add_argument("--fresh", type=int, default=8)
    parser.add_argument("--preset", default="SIMFF")
    args = parser.parse_args()

    from learner.lgp import simplified_expression
    from learner.reference import quality_check

    started = time.perf_counter()
    report = quality_check(
        args.preset, range(1, args.campaigns + 1), tuple(900_000 + i for i in range(args.fresh))
    )
    print(f"sweep_best_case: {report.reference.label}")
    print(f"sweep_best_j_mean: {report.reference.mean_j:.4f}")
    print(f"j_star_fresh_mean: {np.mean(report.j_star_fresh):.4f}")
    print(f"j_star_fresh_std: {np.std(report.j_star_fresh, ddof=1):.4f}")
    for row in report.rows:
        print(f"campaign_{row.campaign_seed}_best_j_campaign: {row.best_cost:.4f}")
        print(f"campaign_{row.campaign_seed}_best_j_fresh_mean: {row.fresh_mean_j:.4f}")
        print(f"campaign_{row.campaign_seed}_minus_j_star: {row.margin:+.4f}")
        print(f"campaign_{row.campaign_seed}_law: {simplified_expression(row.law)}")
    print(f"quality_campaigns_within_0.01_of_j_star: {report.passed}/{len(report.rows)}")
    print(f"quality_wall_s: {time.perf_counter() - started:.1f}")


if __name__ == "__main__":
    main()
