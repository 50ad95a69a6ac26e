"""One-line configuration errors of the learner's commands: pydantic errors and TOML files.

``format_validation_error`` is protocol.validation's (shared with the loop) with the hint
where the right keys are listed; ``read_toml`` reads a file with one-line errors.
"""

from __future__ import annotations

import tomllib
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from learner.errors import ConfigError
from protocol.validation import format_validation_error as protocol_format

CAMPAIGN_KEYS_HINT = "`lgpc config --preset NAME` lists every key"
PLANT_KEYS_HINT = "`lgpc config --plant` lists every plant key with its unit"


def format_validation_error(
    exc: ValidationError,
    prefix: str = "",
    separator: str = ".",
    unknown_hint: str = CAMPAIGN_KEYS_HINT,
    known: Iterable[str] = (),
    aliases: Mapping[str, str] | None = None,
) -> str:
    """protocol.validation's one-line formatter, hinting at ``lgpc config`` for unknown keys."""
    return protocol_format(exc, prefix, separator, unknown_hint, known, aliases)


def read_toml(path: str | Path, what: str = "config file") -> dict[str, Any]:
    """Read a TOML file; raise ConfigError for a missing file or bad syntax (``what`` names it)."""
    file = Path(path)
    if not file.is_file():
        raise ConfigError(f"{what} {str(file)!r} does not exist")
    try:
        with file.open("rb") as handle:
            return tomllib.load(handle)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{what} {str(file)!r} is not valid TOML: {exc}") from None
    except OSError as exc:
        raise ConfigError(f"cannot read {what} {str(file)!r}: {exc.strerror}") from None
