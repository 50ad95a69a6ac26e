"""The ``lgpc`` command line: one module per command under ``learner.cli`` (see ``learner.cli.app``).

``lgpc loop`` and ``lgpc valves-off`` hand over to the loop process (``python -m rt_loop``)
before anything heavy is imported, so the real-time process never loads the learner.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Sequence

LOOP_COMMANDS = ("loop", "valves-off")
"""Commands that are the loop process's own (``python -m rt_loop COMMAND ...``)."""


def exec_loop(args: Sequence[str]) -> None:
    """Replace this process by ``python -m rt_loop ARGS`` (never returns)."""
    os.execv(sys.executable, [sys.executable, "-m", "rt_loop", *args])


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``lgpc`` console script; returns the exit status."""
    args = list(sys.argv[1:] if argv is None else argv)
    if args and args[0] in LOOP_COMMANDS:
        exec_loop(args)
    from learner.cli.app import run

    return run(args)
