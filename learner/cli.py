"""The ``lgpc`` command line: campaigns, the loop client, the demo, config, export, report, sweep.

``lgpc loop`` and ``lgpc valves-off`` hand over to the loop process (``python -m rt_loop``)
before anything heavy is imported, so the real-time process never loads the learner.
"""

from __future__ import annotations

import os
import sys


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``lgpc`` console script; returns the exit status."""
    args = list(sys.argv[1:] if argv is None else argv)
    if args and args[0] in ("loop", "valves-off"):
        os.execv(sys.executable, [sys.executable, "-m", "rt_loop", *args])
    from learner._commands import run

    return run(args)


if __name__ == "__main__":
    sys.exit(main())
