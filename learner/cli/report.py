"""``lgpc report``: the figures and index.html of a campaign."""

from __future__ import annotations

import argparse
import importlib
from pathlib import Path
from typing import Any

from learner.errors import LearnerError, StoreError


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """The ``report`` subcommand and its options."""
    parser: argparse.ArgumentParser = subparsers.add_parser(
        "report", help="figures and index.html of a campaign"
    )
    parser.add_argument("campaign", metavar="CAMPAIGN", help="the campaign's store file")
    parser.add_argument("--out", metavar="DIR", help="default: CAMPAIGN's name with -report")
    parser.add_argument("--sweep", metavar="CSV", help="an `lgpc sweep --csv` file to show with the campaign")
    return parser


def run(args: argparse.Namespace) -> int:
    """Write the report; print where."""
    if not Path(args.campaign).is_file():
        raise StoreError(f"campaign store {args.campaign!r} does not exist")
    try:
        write_report: Any = importlib.import_module("learner.report").write_report
    except (ImportError, AttributeError) as exc:
        raise LearnerError(f"reports are not available in this installation ({exc})") from None
    out = args.out or str(Path(args.campaign).with_suffix("")) + "-report"
    written = write_report(args.campaign, out, args.sweep) if args.sweep else write_report(args.campaign, out)
    print(f"report: {written if written is not None else out}")
    return 0
