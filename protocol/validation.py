"""One line for any pydantic ValidationError: the shared formatter of every lgpc command and the loop.

``section.key: what is wrong (got VALUE)``, problems joined by ``; ``; unknown keys named as
such with the key meant (a close spelling, or the key an alias such as a model symbol stands
for); no pydantic dump, no URL.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable, Mapping

from pydantic import ValidationError


def format_validation_error(
    exc: ValidationError,
    prefix: str = "",
    separator: str = ".",
    unknown_hint: str = "",
    known: Iterable[str] = (),
    aliases: Mapping[str, str] | None = None,
) -> str:
    """One line for any pydantic error: ``section.key: what is wrong (got VALUE)``, problems joined by ``; ``.

    Unknown keys are named as such, with the key an alias (a model symbol) stands for or
    the closest of ``known``, and where to find the right ones; no pydantic URL or dump.
    """
    problems = []
    for error in exc.errors():
        location = ".".join(str(part) for part in error["loc"] if part != "__root__")
        if prefix:
            location = f"{prefix}{separator}{location}" if location else prefix
        message = str(error["msg"])
        kind = error["type"]
        if kind == "extra_forbidden":
            given_key = str(error["loc"][-1])
            alias = (aliases or {}).get(given_key.lower())
            close = difflib.get_close_matches(given_key, list(known), n=1, cutoff=0.6)
            if alias:
                guess = f"did you mean {alias} (the model's {given_key})? "
            else:
                guess = f"did you mean {close[0]}? " if close else ""
            hint = f" ({unknown_hint})" if unknown_hint else ""
            message = f"unknown key; {guess}check the spelling{hint}"
        elif kind == "missing":
            message = "missing; add this key"
        else:
            if message.startswith("Value error, "):
                message = message[len("Value error, ") :]
            given = error.get("input")
            if isinstance(given, bool | int | float | str) and kind != "value_error":
                message = f"{message} (got {given!r})"
        problems.append(f"{location or 'config'}: {message}")
    return "; ".join(problems)
