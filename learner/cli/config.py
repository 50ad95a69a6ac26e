"""``lgpc config``: the full default TOML of a preset, every key with its value."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from learner.errors import ConfigError


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """The ``config`` subcommand and its options."""
    parser: argparse.ArgumentParser = subparsers.add_parser(
        "config", help="print the default TOML of a preset, or every plant key with its unit"
    )
    what = parser.add_mutually_exclusive_group(required=True)
    what.add_argument("--preset", metavar="NAME", help="a campaign preset: every key with its default")
    what.add_argument(
        "--plant", action="store_true", help="every simulated-plant key with default, unit and meaning"
    )
    parser.add_argument("--out", metavar="FILE", help="write it to FILE instead of stdout")
    return parser


def run(args: argparse.Namespace) -> int:
    """Print (or write) the preset's TOML, or the plant keys."""
    if args.plant:
        from learner.plant_keys import plant_keys_toml

        text = plant_keys_toml()
    else:
        from learner.presets import preset_toml

        text = preset_toml(args.preset)
    if args.out is None:
        sys.stdout.write(text)
        return 0
    try:
        Path(args.out).write_text(text)
    except OSError as exc:
        raise ConfigError(f"cannot write {args.out!r}: {exc.strerror}") from None
    print(f"wrote {args.out}")
    return 0
