"""``lgpc learn``: run or resume a campaign against one or several loop processes."""

from __future__ import annotations

import argparse
from typing import Any

from learner.cli.common import add_config_options, add_store_options, resolve_campaign, run_campaign
from learner.errors import ConfigError


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """The ``learn`` subcommand and its options."""
    parser: argparse.ArgumentParser = subparsers.add_parser(
        "learn", help="run or resume a campaign against one or several loops"
    )
    parser.add_argument(
        "--loop",
        action="append",
        required=True,
        metavar="tcp://HOST:PORT",
        help="a loop process to evaluate on (repeat for several rigs)",
    )
    add_config_options(parser)
    parser.add_argument(
        "--connect-timeout",
        type=float,
        default=10.0,
        metavar="S",
        help="seconds to wait for each loop's welcome",
    )
    parser.add_argument("--server-key", metavar="FILE", help="the loops' CURVE public key (lgpc keys)")
    parser.add_argument("--client-key", metavar="FILE", help="this learner's CURVE .key_secret (lgpc keys)")
    add_store_options(parser)
    return parser


def run(args: argparse.Namespace) -> int:
    """Evaluate on the loops of ``--loop``."""
    config, seed = resolve_campaign(args)
    from learner.curve_keys import read_key_pair, read_public_key
    from learner.evaluators.loop import LoopEvaluator

    if args.client_key and not args.server_key:
        raise ConfigError("--client-key needs --server-key (the loop's public key)")
    evaluator = LoopEvaluator(
        args.loop,
        connect_timeout_s=args.connect_timeout,
        curve_server_key=read_public_key(args.server_key) if args.server_key else None,
        curve_client_keys=read_key_pair(args.client_key) if args.client_key else None,
    )
    return run_campaign(args, config, seed, evaluator)
