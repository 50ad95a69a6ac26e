"""structlog set-up for the loop process: once, JSON lines unless stdout is a terminal."""

from __future__ import annotations

import logging
import sys
from typing import Any

import structlog

_configured = False


def structlog_settings(level: str, json: bool) -> dict[str, Any]:
    """Processors and level filter shared by every lgpc process: JSON lines or a console view."""
    renderer: structlog.types.Processor = (
        structlog.processors.JSONRenderer() if json else structlog.dev.ConsoleRenderer(colors=False)
    )
    return {
        "processors": [
            structlog.contextvars.merge_contextvars,
            structlog.processors.add_log_level,
            structlog.processors.TimeStamper(fmt="iso", utc=True),
            structlog.processors.format_exc_info,
            renderer,
        ],
        "wrapper_class": structlog.make_filtering_bound_logger(logging.getLevelNamesMapping()[level.upper()]),
    }


def configure_logging(level: str = "info", json: bool | None = None) -> None:
    """Configure structlog for this process (later calls do nothing); never used on the tick path."""
    global _configured
    if _configured:
        return
    if json is None:
        json = not sys.stdout.isatty()
    structlog.configure(
        **structlog_settings(level, json),
        # one write per line (print() writes the newline apart): the loop and its companion share stdout
        logger_factory=structlog.WriteLoggerFactory(file=sys.stdout),
        cache_logger_on_first_use=True,
    )
    _configured = True


__all__ = ["configure_logging", "structlog_settings"]
