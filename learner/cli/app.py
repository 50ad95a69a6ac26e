"""The ``lgpc`` parser and dispatcher: every command is a module registered in ``COMMANDS``.

A command module exposes ``add_parser(subparsers) -> argparse.ArgumentParser`` (adds its
subparser, options only: heavy imports belong in ``run``) and ``run(args) -> int``. ``run``
raises ``LearnerError`` for anything the user must change; it becomes one line and exit 2.
A group of subcommands (``lgpc rig status``) sets ``command_name`` in its defaults so that
errors name the whole command.
"""

from __future__ import annotations

import argparse
import importlib
import os
import signal
import sqlite3
import sys
from collections.abc import Sequence
from types import ModuleType

from learner.errors import LearnerError

COMMANDS: tuple[str, ...] = (
    "learner.cli.campaign",
    "learner.cli.learn",
    "learner.cli.demo",
    "learner.cli.config",
    "learner.cli.export",
    "learner.cli.report",
    "learner.cli.status",
    "learner.cli.sweep",
    "learner.dashboard.command",
    "learner.cli.rig",
    "learner.cli.traces",
    "learner.cli.keys",
    "learner.cli.loop",
)
"""Modules of the ``lgpc`` commands, in the order ``lgpc --help`` lists them."""


def command_modules() -> list[ModuleType]:
    """The registered command modules, imported (they import nothing heavy at module level)."""
    return [importlib.import_module(name) for name in COMMANDS]


def build_parser() -> argparse.ArgumentParser:
    """Every subcommand and option of ``lgpc`` (the loop's own options live in ``lgpc loop --help``)."""
    parser = argparse.ArgumentParser(
        prog="lgpc", description="Linear genetic programming control of an Ahmed-body wake."
    )
    parser.add_argument("--log-level", default="info", choices=["debug", "info", "warning", "error"])
    parser.add_argument(
        "--log-json", action="store_true", default=None, help="JSON log lines even on a terminal"
    )
    parser.add_argument(
        "--render-budget-s",
        type=float,
        metavar="S",
        help="seconds of sympy simplification per law before its exact form is shown (default 1)",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for module in command_modules():
        command = module.add_parser(sub)
        command.set_defaults(handler=module.run)
    return parser


def _interrupt(signum: int, frame: object) -> None:
    """SIGTERM ends a command like Ctrl-C: stores closed, loops told ``bye``; resumable."""
    raise KeyboardInterrupt


def run(argv: Sequence[str]) -> int:
    """Parse and dispatch; a LearnerError becomes one clear message and exit status 2."""
    args = build_parser().parse_args(list(argv))
    args.argv = list(argv)
    if args.render_budget_s is not None:
        if not args.render_budget_s > 0:
            print("lgpc: error: --render-budget-s must be a positive number of seconds", file=sys.stderr)
            return 2
        os.environ["LGPC_RENDER_BUDGET_S"] = repr(args.render_budget_s)
    from learner.logs import configure_logging

    configure_logging(args.log_level, True if args.log_json else None)
    previous = signal.signal(signal.SIGTERM, _interrupt)
    name = getattr(args, "command_name", None) or args.command
    try:
        return int(args.handler(args))
    except LearnerError as exc:
        print(f"lgpc {name}: error: {exc}", file=sys.stderr)
        return 2
    except sqlite3.DatabaseError as exc:
        store = getattr(args, "store", None) or getattr(args, "campaign", None) or "the campaign store"
        print(
            f"lgpc {name}: error: campaign store {store!r} failed while reading ({exc}); restore it "
            f"from a backup, or save what can be read with `lgpc export --salvage {store} --out DIR`",
            file=sys.stderr,
        )
        return 2
    except KeyboardInterrupt:
        print(f"lgpc {name}: interrupted; run the same command again to resume", file=sys.stderr)
        return 130
    finally:
        signal.signal(signal.SIGTERM, previous)
