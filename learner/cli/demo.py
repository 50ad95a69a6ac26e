"""``lgpc demo``: a short SIMFF campaign through a simulated loop process, then J against J*."""

from __future__ import annotations

import argparse
from typing import Any


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """The ``demo`` subcommand and its options."""
    parser: argparse.ArgumentParser = subparsers.add_parser(
        "demo", help="a short SIMFF campaign through a simulated loop process, then J vs J*"
    )
    parser.add_argument("--population", type=int, default=30)
    parser.add_argument("--generations", type=int, default=5)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument(
        "--store", metavar="FILE", help="keep the campaign store here (default: a temporary file)"
    )
    parser.add_argument(
        "--sweep-seeds", type=int, default=3, metavar="N", help="seeds per case of the J* sweep"
    )
    parser.add_argument("--no-progress", action="store_true")
    return parser


def run(args: argparse.Namespace) -> int:
    """Start the loop, run the demo campaign, stop the loop (valves OFF)."""
    from learner.demo import run_demo

    return run_demo(
        population=args.population,
        generations=args.generations,
        seed=args.seed,
        store=args.store,
        sweep_seeds=args.sweep_seeds,
        progress=not args.no_progress,
    )
