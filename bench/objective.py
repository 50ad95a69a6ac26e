"""What each objective buys on the simulated plant: the best law's J, C_mu and P_s per objective.

For each objective (J, J + gamma C_mu with gamma 10 and 30, P_s) and campaign seed: the
SIMFF preset in-process (population 50, 5 generations); the best law of the last
generation is described by the means over its evaluations of J, C_mu and P_s (the
plant's energetics), plus the size of the (J, C_mu) Pareto front of all evaluated laws.
Medians over the campaign seeds; the J objective is the baseline of the same run.

    python bench/objective.py [--campaigns 3] [--preset SIMFF]
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

OBJECTIVES: tuple[tuple[str, str, dict[str, Any]], ...] = (
    ("j", "J", {}),
    ("j_gamma10", "J + gamma*C_mu", {"gamma": 10.0}),
    ("j_gamma30", "J + gamma*C_mu", {"gamma": 30.0}),
    ("p_s", "P_s", {}),
)


def best_law_energetics(store: Any) -> tuple[float, float, float]:
    """Means of J, C_mu and P_s over the evaluations of the last generation's best law."""
    (row,) = store.query(
        "SELECT merge_key FROM rankings WHERE rank = 1"
        " AND generation = (SELECT MAX(generation) FROM rankings)"
    )
    results = [
        json.loads(r["result_json"])
        for r in store.query(
            "SELECT result_json FROM evaluations WHERE merge_key = ? AND valid = 1", (row[0],)
        )
    ]
    return (
        float(np.mean([r["j"] for r in results])),
        float(np.mean([r["diagnostics"]["c_mu"] for r in results])),
        float(np.mean([r["diagnostics"]["power_saving"] for r in results])),
    )


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--campaigns", type=int, default=3)
    parser.add_argument("--preset", default="SIMFF")
    args = parser.parse_args()

    from learner.config import merge_tables, validate_config
    from learner.engine import Campaign
    from learner.evaluators.inprocess import InProcessEvaluator
    from learner.presets import preset_data
    from learner.report.data import load_campaign
    from learner.report.pareto import law_points, pareto_front
    from learner.store import CampaignStore

    with tempfile.TemporaryDirectory() as folder:
        for name, objective, energy in OBJECTIVES:
            figures = []
            for seed in range(1, args.campaigns + 1):
                data = merge_tables(preset_data(args.preset), {"objective": objective, "energy": energy})
                path = Path(folder) / f"{name}-{seed}.sqlite"
                store = CampaignStore(path)
                try:
                    Campaign(
                        validate_config(data), seed, store, InProcessEvaluator(), render_expressions=False
                    ).run()
                    j, c_mu, p_s = best_law_energetics(store)
                finally:
                    store.close()
                campaign = load_campaign(path)
                try:
                    front = len(pareto_front(law_points(campaign)))
                finally:
                    campaign.close()
                figures.append((j, c_mu, p_s, front))
                print(f"objective_{name}_campaign_{seed}: J {j:.4f}, C_mu {c_mu * 1e3:.3f}e-3, P_s {p_s:.4f}")
            median = np.median(np.array(figures), axis=0)
            print(f"objective_{name}_best_j: {median[0]:.4f}")
            print(f"objective_{name}_best_c_mu_1e3: {1e3 * median[1]:.3f}")
            print(f"objective_{name}_best_p_s: {median[2]:.4f}")
            print(f"objective_{name}_pareto_front_laws: {median[3]:.0f}")


if __name__ == "__main__":
    main()
