"""Options and helpers shared by the campaign commands (campaign, learn, demo, status)."""

from __future__ import annotations

import argparse
import json
import shlex
from pathlib import Path
from typing import Any

from learner.errors import ConfigError


def add_config_options(parser: argparse.ArgumentParser) -> None:
    """``--preset`` and ``--config``: where a campaign's configuration comes from."""
    parser.add_argument(
        "--preset",
        metavar="NAME",
        help="SIPF, SIMFF, SIMO, SISO, MIMFF, MIMO, MISO, SIMO+h*, SISO+h*, MIMO+h* (generalized = SIMO+h*)",
    )
    parser.add_argument(
        "--config", metavar="FILE", help="TOML overriding the preset (lgpc config --preset NAME)"
    )


def add_store_options(parser: argparse.ArgumentParser) -> None:
    """``--store`` (required), ``--seed``, ``--no-progress``, ``--no-render``."""
    parser.add_argument(
        "--store",
        required=True,
        metavar="FILE",
        help="the campaign's SQLite file (resumed if it exists)",
    )
    parser.add_argument("--seed", type=int, metavar="N", help="campaign seed (default: the store's, else 0)")
    parser.add_argument("--no-progress", action="store_true", help="no live display, log lines only")
    parser.add_argument("--no-render", action="store_true", help="leave expressions to export/report")


def resolve_campaign(args: argparse.Namespace) -> tuple[Any, int]:
    """The campaign's config and seed: from the options, or from an existing store to resume."""
    from learner.config import validate_config
    from learner.presets import load_config
    from learner.store import stored_meta

    stored = stored_meta(Path(args.store))
    if args.preset is None and args.config is None:
        if "config_json" not in stored:
            raise ConfigError("give --preset NAME or --config FILE (or --store of a campaign to resume)")
        config = validate_config(
            json.loads(stored["config_json"]), f"the configuration stored in {args.store}"
        )
    else:
        config = load_config(args.config, args.preset)
    if args.seed is not None:
        seed = args.seed
    elif "campaign_seed" in stored:
        seed = int(stored["campaign_seed"])
    else:
        seed = 0
    if seed < 0:
        raise ConfigError(f"--seed {seed}: give a non-negative integer")
    return config, seed


def run_campaign(args: argparse.Namespace, config: Any, seed: int, evaluator: Any) -> int:
    """Run (or resume) the campaign of ``args.store`` on ``evaluator``; print the best laws."""
    from learner.engine import Campaign
    from learner.export import best_laws
    from learner.logs import get_logger
    from learner.progress import CampaignProgress
    from learner.store import CampaignStore

    log = get_logger("lgpc")
    store = CampaignStore(args.store, durable=evaluator.durable)
    try:
        with CampaignProgress(config, enabled=False if args.no_progress else None) as progress:
            campaign = Campaign(
                config,
                seed,
                store,
                evaluator,
                command=shlex.join(["lgpc", *args.argv]),
                on_outcome=progress.outcome,
                on_generation=progress.generation_done,
                on_generation_start=progress.generation_started,
                render_expressions=not args.no_render,
            )
            log.info(
                "campaign_started",
                store=str(args.store),
                preset=config.preset,
                seed=seed,
                evaluator=evaluator.description,
                recorded=len(campaign.ledger.recorded),
            )
            result = campaign.run()
        log.info(
            "campaign_stopped",
            reason=result.stop_reason,
            generations=result.generations,
            evaluations=result.evaluations,
            best_j=result.best_cost,
            best_law=result.best_hash,
        )
        print(f"campaign {args.store}: {result.stop_reason}; {result.evaluations} evaluations")
        print_best(best_laws(store, 5))
    finally:
        store.close()
        evaluator.close()
    return 0


def print_best(
    rows: list[dict[str, Any]], reference: float | None = None, timings: dict[str, Any] | None = None
) -> None:
    """The ranked laws of the last generation, one line each (J - J* and a timing line when given)."""
    if not rows:
        print("no ranked law yet")
        return
    print(f"best laws of generation {rows[0]['generation']} (distinct actuations, best first):")
    for number, row in enumerate(rows, start=1):
        spread = "" if row["cost_std"] is None else f" +- {row['cost_std']:.4f}"
        expression = row["simplified_expression"] or row["exact_expression"] or row["law_hash"]
        versus = "" if reference is None else f"  (J - J* = {row['cost'] - reference:+.4f})"
        rank = "" if row["rank"] == number else f" (rank {row['rank']} of the generation)"
        print(
            f"  {number:3d}. J = {row['cost']:.4f}{spread} over {row['n_evaluations']} evaluations"
            f"{rank}{versus}  {expression}"
        )
        timing = (timings or {}).get(row["law_hash"])
        if timing is not None:
            print(f"       timing: {timing.line()}")
