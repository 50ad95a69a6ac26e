"""``lgpc status``: generations, best laws and runs of a campaign store."""

from __future__ import annotations

import argparse
import json
from typing import Any

from learner.cli.common import print_best


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """The ``status`` subcommand and its options."""
    parser: argparse.ArgumentParser = subparsers.add_parser(
        "status", help="generations, best laws and runs of a campaign store"
    )
    parser.add_argument("campaign", metavar="CAMPAIGN")
    parser.add_argument("--top", type=int, default=5)
    return parser


def run(args: argparse.Namespace) -> int:
    """Print the campaign's summary, one generation a line, then its best laws."""
    from learner.engine import pending_expressions
    from learner.export import best_laws
    from learner.store import CampaignStore
    from learner.timing import campaign_timing, law_timings

    store = CampaignStore(args.campaign, create=False)
    try:
        meta = store.meta()
        generations = store.query(
            "SELECT generation, best_cost, n_evaluations FROM generations WHERE ranked_utc IS NOT NULL"
            " ORDER BY generation"
        )
        stops = store.query("SELECT generation, reason FROM stops ORDER BY generation DESC LIMIT 1")
        runs = store.query("SELECT COUNT(*) AS n, COALESCE(SUM(elapsed_s), 0) AS s FROM runs")[0]
        print(
            f"campaign {args.campaign}: preset {meta.get('preset') or '-'}, "
            f"seed {meta.get('campaign_seed')}, "
            f"{runs['n']} runs, {runs['s']:.1f} s"
        )
        diversity = json.loads(meta.get("diversity", "{}"))
        for row in generations:
            counts = diversity.get(str(row["generation"]))
            distinct = (
                f"; {counts['distinct_commands']} distinct commands, {counts['constant']} constant"
                f" of {counts['individuals']}"
                if counts
                else ""
            )
            print(
                f"  generation {row['generation']}: best J {row['best_cost']:.4f}, "
                f"{row['n_evaluations']} evaluations so far{distinct}"
            )
        if stops:
            print(f"stopped after generation {stops[0]['generation']}: {stops[0]['reason']}")
        best = best_laws(store, args.top)
        rendered = pending_expressions(store, [row["law_hash"] for row in best])
        for law in best:
            if law["law_hash"] in rendered:
                law["exact_expression"], law["simplified_expression"] = rendered[law["law_hash"]]
        overall = campaign_timing(store)
        if overall is not None:
            print(f"timing of every window: {overall.line()}")
        print_best(best, timings=law_timings(store, [row["law_hash"] for row in best]))
    finally:
        store.close()
    return 0
