"""``lgpc traces prune DIR``: keep the loop's HDF5 trace folder within an age and a size."""

from __future__ import annotations

import argparse
from typing import Any


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """``lgpc traces prune DIR [--max-age-days D] [--max-gib G] [--dry-run]``."""
    parser: argparse.ArgumentParser = subparsers.add_parser(
        "traces", help="trace retention: prune the loop's HDF5 traces by age and total size"
    )
    sub = parser.add_subparsers(dest="traces_command", metavar="SUBCOMMAND")
    sub.required = True
    prune = sub.add_parser("prune", help="delete traces older than D days, then the oldest beyond G GiB")
    prune.set_defaults(command_name="traces prune")
    prune.add_argument("folder", metavar="DIR", help="the loop's trace_dir (e.g. /var/lib/lgpc/traces)")
    prune.add_argument("--max-age-days", type=float, metavar="D", help="delete traces older than this")
    prune.add_argument("--max-gib", type=float, metavar="G", help="then the oldest until the rest fit")
    prune.add_argument("--dry-run", action="store_true", help="say what would go, delete nothing")
    return parser


def run(args: argparse.Namespace) -> int:
    """Prune and say how much went and how much stays."""
    from learner.trace_retention import GIB, prune_traces

    report = prune_traces(args.folder, args.max_age_days, args.max_gib, dry_run=args.dry_run)
    verb = "would delete" if args.dry_run else "deleted"
    print(
        f"{verb} {len(report.deleted)} traces ({report.freed_bytes / GIB:.3f} GiB); "
        f"{report.kept} kept ({report.kept_bytes / GIB:.3f} GiB) in {args.folder}"
    )
    return 0
