"""``lgpc campaign``: run or resume a headless campaign on the simulated plant."""

from __future__ import annotations

import argparse
from typing import Any

from learner.cli.common import add_config_options, add_store_options, resolve_campaign, run_campaign


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """The ``campaign`` subcommand and its options."""
    parser: argparse.ArgumentParser = subparsers.add_parser(
        "campaign", help="run or resume a headless campaign on the simulated plant"
    )
    add_config_options(parser)
    where = parser.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, metavar="N", help="local process pool of N workers")
    where.add_argument(
        "--dask", metavar="ADDRESS", help="Dask scheduler address, or 'local' for a LocalCluster"
    )
    parser.add_argument("--dask-workers", type=int, default=2, metavar="N", help="workers of --dask local")
    add_store_options(parser)
    return parser


def run(args: argparse.Namespace) -> int:
    """Evaluate in process, on a process pool, or on Dask."""
    config, seed = resolve_campaign(args)
    if args.workers is not None:
        from learner.evaluators.pool import PoolEvaluator

        evaluator: Any = PoolEvaluator(args.workers)
    elif args.dask is not None:
        from learner.evaluators.dask_cluster import DaskEvaluator

        evaluator = DaskEvaluator(args.dask, args.dask_workers)
    else:
        from learner.evaluators.inprocess import InProcessEvaluator

        evaluator = InProcessEvaluator()
    return run_campaign(args, config, seed, evaluator)
