"""``lgpc loop`` and ``lgpc valves-off``: listed here for ``lgpc --help``; they are the loop's own.

``learner.cli.main`` hands both over to ``python -m rt_loop`` before parsing, so these
parsers only appear in the help; ``run`` does the same hand-over when reached directly.
"""

from __future__ import annotations

import argparse
from typing import Any

from learner.cli import exec_loop


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """``loop`` and ``valves-off`` as help entries (their options: ``lgpc loop --help``)."""
    loop = subparsers.add_parser("loop", help="the 2 kHz loop process (see lgpc loop --help)", add_help=False)
    loop.set_defaults(handler=run)
    parser: argparse.ArgumentParser = subparsers.add_parser(
        "valves-off", help="drive every valve line OFF through the DAQ", add_help=False
    )
    return parser


def run(args: argparse.Namespace) -> int:
    """Hand over to the loop process with the original arguments."""
    exec_loop(args.argv)
    return 0
