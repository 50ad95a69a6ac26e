"""structlog for the learner: configured once, JSON lines when stderr is not a terminal."""

from __future__ import annotations

import sys
from typing import Any

import structlog

from rt_loop.daemon.logs import structlog_settings


class _StderrLogger:
    """Writes each rendered line to the current ``sys.stderr`` (rich's live display redirects it)."""

    def msg(self, message: str) -> None:
        print(message, file=sys.stderr, flush=True)

    log = debug = info = warn = warning = error = critical = exception = fatal = msg


def _factory(*_args: Any) -> _StderrLogger:
    return _StderrLogger()


def configure_logging(level: str = "info", json: bool | None = None) -> None:
    """Configure structlog for this process (JSON unless stderr is a terminal)."""
    if json is None:
        json = not sys.stderr.isatty()
    structlog.configure(
        **structlog_settings(level, json),
        logger_factory=_factory,
        cache_logger_on_first_use=False,
    )


def get_logger(name: str = "lgpc") -> Any:
    """A bound structlog logger."""
    return structlog.get_logger(name)
