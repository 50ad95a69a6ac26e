"""Small law helpers the learner shares (built on ``protocol.law.LawSpec``)."""

from __future__ import annotations

from protocol.law import LawSpec


def effective_law(law: LawSpec) -> LawSpec:
    """A new, validated LawSpec holding only the effective instructions (same commands, same hash)."""
    rows = law.effective_rows()
    return LawSpec(
        instructions=[law.instructions[r] for r in rows],
        operators=list(law.operators),
        constants=list(law.constants),
        inputs=list(law.inputs),
        n_outputs=law.n_outputs,
    )
