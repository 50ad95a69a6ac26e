"""``lgpc export``: evaluations, individuals and rankings as CSV, laws as JSON."""

from __future__ import annotations

import argparse
from typing import Any


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """The ``export`` subcommand and its options."""
    parser: argparse.ArgumentParser = subparsers.add_parser(
        "export", help="write evaluations/individuals/rankings CSV and laws JSON"
    )
    parser.add_argument("campaign", metavar="CAMPAIGN", help="the campaign's store file")
    parser.add_argument("--out", required=True, metavar="DIR")
    parser.add_argument(
        "--salvage",
        action="store_true",
        help="for a damaged store: copy every row still readable to DIR/salvaged.sqlite, then export that",
    )
    return parser


def run(args: argparse.Namespace) -> int:
    """Write the files; print each one's path."""
    from learner.export import export_campaign, salvage_campaign

    if args.salvage:
        salvaged = salvage_campaign(args.campaign, args.out)
        for table, (kept, lost) in salvaged.counts.items():
            print(f"{table}: {kept} rows salvaged" + (f", about {lost} unreadable" if lost else ""))
        print(f"salvaged store: {salvaged.path}")
        source = str(salvaged.path)
    else:
        source = args.campaign
    for name, path in export_campaign(source, args.out).items():
        print(f"{name}: {path}")
    return 0
