"""Effective-code analysis per output (the instructions that can change each line's command)."""

from __future__ import annotations

from protocol.law import LawSpec


def effective_rows_per_output(law: LawSpec) -> list[list[int]]:
    """For each output e, the rows that affect it (``LawSpec.effective_rows(outputs=[e])``)."""
    return [law.effective_rows(outputs=[e]) for e in range(law.n_outputs)]


def effective_fraction(law: LawSpec) -> float:
    """Share of the instructions that are effective for some output (0 for an empty law)."""
    if not law.instructions:
        return 0.0
    return len(law.effective_rows()) / len(law.instructions)
