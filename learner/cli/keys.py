"""``lgpc keys NAME [--dir DIR]``: make a CURVE key pair for a remote loop or a client."""

from __future__ import annotations

import argparse
from typing import Any


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """The ``keys`` subcommand and its options."""
    parser: argparse.ArgumentParser = subparsers.add_parser(
        "keys", help="make a CURVE key pair (NAME.key public, NAME.key_secret secret) for remote loops"
    )
    parser.add_argument("name", metavar="NAME", help="e.g. rig-a (a loop) or learner (a client)")
    parser.add_argument("--dir", default=".", metavar="DIR", help="where to write the two files")
    return parser


def run(args: argparse.Namespace) -> int:
    """Write the pair and say where each file goes."""
    from learner.curve_keys import create_key_pair

    public, secret = create_key_pair(args.dir, args.name)
    print(f"public key: {public}  (give it to the other side)")
    print(f"secret key: {secret}  (mode 0600; keep it where it was made)")
    print(
        f'for a loop: curve_secret_key_file = "{secret}" in [loop]; clients then give --server-key {public}'
    )
    print(f"for a client: --client-key {secret} (and its loop's --server-key)")
    return 0
