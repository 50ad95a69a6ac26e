"""The law of ``lgpc rig run LAW``: an expression, a LawSpec JSON file, or an entry of laws.json."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from learner.errors import ConfigError
from protocol.law import LawSpec

SCRATCH_INPUTS = tuple(f"h{j}" for j in range(1, 10))
"""Registers offered as scratch space when an expression needs more than its own inputs."""


def law_from_argument(text: str, pick: str | None = None) -> tuple[LawSpec, str]:
    """(law, description): a file (laws.json of `lgpc export`, or one LawSpec) or an expression."""
    path = Path(text)
    if text.endswith(".json") or path.is_file():
        return _law_from_file(path, pick)
    if pick is not None:
        raise ConfigError("--pick selects an entry of a laws.json file; LAW is an expression here")
    return law_from_text(text), text


def law_from_text(text: str) -> LawSpec:
    """Compile an expression reading exactly the inputs it names; four outputs if it defines b1."""
    from learner.lgp.parse import law_from_expression, literals_in_expression, tokenize
    from protocol.inputs import parse_input

    try:
        names = []
        for token in tokenize(text):
            if token.kind == "name" and token.text not in names:
                try:
                    parse_input(token.text)
                except ValueError:
                    continue
                names.append(token.text)
        constants = literals_in_expression(text)
        n_outputs = 4 if any(token.text == "b1" for token in tokenize(text)) else 1
        if not names:
            raise ValueError("it reads no input; name one such as h5, s'4 or shat4_2 (docs/laws.md)")
        try:
            return law_from_expression(text, names, n_outputs, constants)
        except ValueError as exc:
            if "suffice" not in str(exc):
                raise
            scratch = [name for name in SCRATCH_INPUTS if name not in names]
            return law_from_expression(text, names + scratch, n_outputs, constants)
    except ValueError as exc:
        raise ConfigError(f"LAW {text!r}: {str(exc).splitlines()[0]}") from None


def _law_from_file(path: Path, pick: str | None) -> tuple[LawSpec, str]:
    try:
        document: Any = json.loads(path.read_text())
    except OSError as exc:
        raise ConfigError(f"LAW file {str(path)!r}: cannot read it ({exc.strerror})") from None
    except json.JSONDecodeError as exc:
        raise ConfigError(f"LAW file {str(path)!r} is not JSON: {exc}") from None
    if isinstance(document, dict) and "instructions" in document:
        return _spec(document, str(path)), str(path)
    if not (isinstance(document, dict) and isinstance(document.get("laws"), list) and document["laws"]):
        raise ConfigError(
            f"LAW file {str(path)!r} is neither a LawSpec nor a laws.json of `lgpc export` with laws"
        )
    entries: list[dict[str, Any]] = document["laws"]
    entry = _pick(entries, pick, path)
    name = entry.get("simplified_expression") or entry.get("exact_expression") or entry.get("law_hash", "?")
    return _spec(entry.get("law"), f"{path} entry {entry.get('law_hash')}"), str(name)


def _pick(entries: list[dict[str, Any]], pick: str | None, path: Path) -> dict[str, Any]:
    """The entry with that hash prefix or 0-based index; by default the lowest mean J."""
    if pick is None:
        ranked = [e for e in entries if e.get("mean_j") is not None]
        if not ranked:
            raise ConfigError(f"{path}: no law has a J yet; choose one with --pick HASH or --pick INDEX")
        return min(ranked, key=lambda e: e["mean_j"])
    if pick.isdigit():
        index = int(pick)
        if index >= len(entries):
            raise ConfigError(f"--pick {pick}: {path} has {len(entries)} laws (0..{len(entries) - 1})")
        return entries[index]
    found = [e for e in entries if str(e.get("law_hash", "")).startswith(pick)]
    if len(found) != 1:
        count = "no law" if not found else f"{len(found)} laws"
        raise ConfigError(f"--pick {pick}: {count} of {path} has that hash prefix; give a longer one")
    return found[0]


def _spec(data: Any, where: str) -> LawSpec:
    from pydantic import ValidationError

    from learner.validation import format_validation_error

    try:
        return LawSpec.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(f"{where}: not a valid law: {format_validation_error(exc, 'law')}") from None
