"""Does four-edge learning pay on a bistable wake? ``mimo_bistable_gain`` on the ``bistable`` plant.

Per campaign seed: an SI campaign (preset SIMFF) and a MIMO campaign (preset MIMO-bistable),
both in-process on the built-in ``bistable`` plant variant with the same budget (generations
x population, the presets' re-evaluations); each campaign's best law is re-evaluated on 8
fresh plant seeds (J per seed = window mean Cp / that seed's baseline, same timeline).
gain = mean fresh J of the MIMO best - mean fresh J of the SI best; the figure is the median
over the campaign seeds. Goal: <= -0.02. Also printed: the best edge-gated seed alone on the
fresh seeds (what selection starts from) and what evolution added to it; with
``--seeding si-only`` the MIMO campaign keeps only the SIMFF seed (the ablation: do the group
inputs alone let the campaign find a gate?), figure ``mimo_bistable_gain_si_seed_only``.

    nice -n 10 python bench/bistable.py [--campaigns 5] [--generations 5] [--population 50]
                                        [--seeding gates|si-only]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

FRESH_SEEDS = tuple(range(910_000, 910_008))


def campaign_config(preset: str, generations: int, population: int, si_seed_only: bool = False) -> Any:
    """The preset on the bistable plant with the bench's budget (optionally only its first seed)."""
    from learner.config import validate_config
    from learner.presets import preset_data

    data = preset_data(preset)
    if si_seed_only:
        data["seeding"]["expressions"] = data["seeding"]["expressions"][:1]
    data["plant"] = {"overrides": {"bistable": True}}
    data.setdefault("evolution", {})["population"] = population
    data.setdefault("stopping", {})["generations"] = generations
    return validate_config(data, f"bench preset {preset}")


def best_law(config: Any, seed: int, folder: Path) -> tuple[Any, float, int]:
    """Run one campaign in-process; its best law, best cost and number of evaluations."""
    from learner.engine import Campaign
    from learner.evaluators.inprocess import InProcessEvaluator
    from learner.store import CampaignStore

    store = CampaignStore(folder / f"{config.preset}-{seed}.sqlite")
    try:
        result = Campaign(config, seed, store, InProcessEvaluator(), render_expressions=False).run()
        evaluations = int(store.query("SELECT COUNT(*) AS n FROM evaluations")[0]["n"])
    finally:
        store.close()
    return result.best_law, float(result.best_cost), evaluations


def fresh_j(law: Any, config: Any, baselines: dict[int, float]) -> float:
    """Mean J of ``law`` on the fresh seeds (each divided by its own seed's baseline)."""
    from rt_loop.law import batch
    from rt_loop.law.compile import compile_law

    plant = plant_config()
    timeline = _timeline(config)
    compiled = compile_law(law)
    js = [
        batch.evaluate_law(compiled, seed, timeline, plant_config=plant).result.mean_cp / baselines[seed]
        for seed in FRESH_SEEDS
    ]
    return float(np.mean(js))


def best_gated_seed_j(config: Any, baselines: dict[int, float]) -> tuple[float, str]:
    """The lowest fresh mean J among the preset's edge-gated seeds, and that seed."""
    from learner.lgp import law_from_expression, literals_in_expression
    from learner.lgp.edge_gates import gated_seeds
    from learner.presets import BEST_SIMFF

    best = (np.inf, "")
    for seed in gated_seeds(BEST_SIMFF):
        text = "; ".join(f"b{e + 1} = {t}" for e, t in enumerate(seed.expressions))
        law = law_from_expression(text, list(config.laws.inputs), 4, literals_in_expression(text))
        j = fresh_j(law, config, baselines)
        if j < best[0]:
            best = (j, f"{seed.gate_input} gain {seed.gain:g} pair {seed.pair}")
    return best


def plant_config() -> Any:
    from sim_plant.config import load_plant_config

    return load_plant_config(None, "bistable")


def _timeline(config: Any) -> Any:
    from rt_loop.law.batch import Timeline

    t = config.timeline
    return Timeline(t.rest_s, t.settle_s, t.window_s, t.baseline_window_s)


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--campaigns", type=int, default=5)
    parser.add_argument("--generations", type=int, default=5)
    parser.add_argument("--population", type=int, default=50)
    parser.add_argument("--mimo-preset", default="MIMO-bistable")
    parser.add_argument("--seeding", choices=["gates", "si-only"], default="gates")
    args = parser.parse_args()
    si_only = args.seeding == "si-only"

    from learner.lgp import simplified_expression
    from rt_loop.law import batch

    started = time.perf_counter()
    si_config = campaign_config("SIMFF", args.generations, args.population)
    mimo_config = campaign_config(args.mimo_preset, args.generations, args.population, si_only)
    baselines = {
        seed: batch.measure_baseline(seed, _timeline(si_config), plant_config()).result.mean_cp
        for seed in FRESH_SEEDS
    }
    gains = []
    evolution = []
    seed_j, seed_name = best_gated_seed_j(mimo_config, baselines)
    print(f"best_gated_seed_j_fresh: {seed_j:.4f}")
    print(f"best_gated_seed: {seed_name}")
    with tempfile.TemporaryDirectory() as scratch:
        for seed in range(1, args.campaigns + 1):
            si_law, si_cost, si_n = best_law(si_config, seed, Path(scratch))
            mimo_law, mimo_cost, mimo_n = best_law(mimo_config, seed, Path(scratch))
            si_fresh = fresh_j(si_law, si_config, baselines)
            mimo_fresh = fresh_j(mimo_law, mimo_config, baselines)
            gains.append(mimo_fresh - si_fresh)
            evolution.append(mimo_fresh - seed_j)
            print(f"campaign_{seed}_si_best_j_campaign: {si_cost:.4f}")
            print(f"campaign_{seed}_si_best_j_fresh: {si_fresh:.4f}")
            print(f"campaign_{seed}_mimo_best_j_campaign: {mimo_cost:.4f}")
            print(f"campaign_{seed}_mimo_best_j_fresh: {mimo_fresh:.4f}")
            print(f"campaign_{seed}_gain: {gains[-1]:+.4f}")
            print(f"campaign_{seed}_evaluations_si_mimo: {si_n} {mimo_n}")
            print(f"campaign_{seed}_mimo_law: {simplified_expression(mimo_law)}")
            sys.stdout.flush()
    print(f"budget_generations_x_population: {args.generations}x{args.population}")
    suffix = "_si_seed_only" if si_only else ""
    print(f"mimo_bistable_gain{suffix}: {float(np.median(gains)):+.4f}")
    print(f"mimo_bistable_gain{suffix}_worst: {max(gains):+.4f}")
    print(f"mimo_bistable_evolution_gain_over_best_gated_seed{suffix}: {float(np.median(evolution)):+.4f}")
    print(f"bistable_wall_s: {time.perf_counter() - started:.0f}")


if __name__ == "__main__":
    main()
