"""Two-point segment crossover (Brameier & Banzhaf): the parents swap one instruction segment."""

from __future__ import annotations

import numpy as np

from learner.lgp.shape import LawShape
from protocol.law import LawSpec


def segment_lengths(rng: np.random.Generator, n_a: int, n_b: int, low: int, high: int) -> tuple[int, int]:
    """Segment lengths (l_a, l_b), each >= 1, such that both children stay in [low, high].

    Children have n_a - l_a + l_b and n_b - l_b + l_a instructions, so the length change
    d = l_b - l_a must lie in [max(low - n_a, n_b - high), min(high - n_a, n_b - low)]
    (which holds d = 0 when both parents are in bounds). l_a is uniform over the values
    that admit some l_b, then l_b uniform over those allowed for it.
    """
    d_low = max(low - n_a, n_b - high)
    d_high = min(high - n_a, n_b - low)
    l_a = int(rng.integers(1, min(n_a, n_b - d_low) + 1))
    l_b = int(rng.integers(max(1, l_a + d_low), min(n_b, l_a + d_high) + 1))
    return l_a, l_b


def crossover(rng: np.random.Generator, a: LawSpec, b: LawSpec, shape: LawShape) -> tuple[LawSpec, LawSpec]:
    """Exchange a random segment of ``a`` with a random segment of ``b``; two children.

    Both parents must be of ``shape`` and within its length bounds (``fit_to_shape``);
    both children then are too. Segments start anywhere and are at least one instruction.
    """
    shape.check_law(a, lengths=True)
    shape.check_law(b, lengths=True)
    rows_a, rows_b = a.instructions, b.instructions
    l_a, l_b = segment_lengths(rng, len(rows_a), len(rows_b), shape.min_instructions, shape.max_instructions)
    i_a = int(rng.integers(0, len(rows_a) - l_a + 1))
    i_b = int(rng.integers(0, len(rows_b) - l_b + 1))
    child_a = rows_a[:i_a] + rows_b[i_b : i_b + l_b] + rows_a[i_a + l_a :]
    child_b = rows_b[:i_b] + rows_a[i_a : i_a + l_a] + rows_b[i_b + l_b :]
    return shape.law(child_a), shape.law(child_b)
