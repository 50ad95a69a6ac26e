"""Random laws as in the paper: Gaussian length, uniform operands, operators and destinations."""

from __future__ import annotations

import numpy as np

from learner.lgp.shape import LawShape
from protocol.law import LawSpec


def random_instructions(rng: np.random.Generator, shape: LawShape, n: int) -> list[tuple[int, int, int, int]]:
    """``n`` uniform rows: operands any register, any operator, destination an input or output."""
    high = np.array([shape.n_registers, shape.n_registers, len(shape.operators), shape.n_destinations])
    rows = rng.integers(0, high, size=(n, 4))
    return [(a, b, c, d) for a, b, c, d in rows.tolist()]


def random_length(rng: np.random.Generator, shape: LawShape) -> int:
    """An instruction count from the shape's truncated Gaussian."""
    lengths, probabilities = shape.length_distribution
    return int(rng.choice(lengths, p=probabilities))


def random_law(rng: np.random.Generator, shape: LawShape) -> LawSpec:
    """A random law of ``shape`` (its constants are the campaign table, unchanged)."""
    return shape.law(random_instructions(rng, shape, random_length(rng, shape)))


def fit_to_shape(rng: np.random.Generator, law: LawSpec, shape: LawShape) -> LawSpec:
    """Bring a (seeded) law into the shape's length bounds without changing its commands.

    Too long: drop non-effective instructions (ValueError if the effective code alone is
    still too long). Too short: append random instructions writing input registers only;
    after the last instruction nothing reads them, so they are non-effective.
    """
    shape.check_law(law)
    rows = list(law.instructions)
    if len(rows) > shape.max_instructions:
        rows = [rows[r] for r in law.effective_rows()]
        if len(rows) > shape.max_instructions:
            raise ValueError(
                f"the law's effective code has {len(rows)} instructions, more than "
                f"max_instructions = {shape.max_instructions}; raise max_instructions or "
                "simplify the law"
            )
    missing = shape.min_instructions - len(rows)
    if missing > 0:
        padding = np.array(random_instructions(rng, shape, missing), dtype=np.int64).reshape(missing, 4)
        padding[:, 3] = rng.integers(0, shape.n_inputs, size=missing)
        rows += [(a, b, c, d) for a, b, c, d in padding.tolist()]
    return shape.law(rows)
