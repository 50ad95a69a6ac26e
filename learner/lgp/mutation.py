"""Mutation: random elements of random instructions take another allowed value."""

from __future__ import annotations

import numpy as np

from learner.lgp.shape import LawShape
from protocol.law import LawSpec

OPERAND_1, OPERAND_2, OPERATOR, DESTINATION = range(4)


def mutate(
    rng: np.random.Generator,
    law: LawSpec,
    shape: LawShape,
    element_rate: float | None = None,
) -> LawSpec:
    """Each element of each instruction changes with probability ``element_rate``; at least one does.

    An operand becomes another register, an operator another operator, a destination
    another input or output register. The ignored second operand of a one-operand
    operator is never chosen, so every mutation changes the program. The default rate,
    1 / (2 N_i), changes two elements of the law on average. The length is unchanged.
    """
    shape.check_law(law)
    n = len(law.instructions)
    if n == 0:
        raise ValueError("cannot mutate a law without instructions; use fit_to_shape first")
    rate = 1.0 / (2 * n) if element_rate is None else element_rate
    if not 0.0 <= rate <= 1.0:
        raise ValueError(f"element_rate = {element_rate}: must be a probability in [0, 1]")
    rows = np.array(law.instructions, dtype=np.int64)
    eligible = np.ones((n, 4), dtype=bool)
    eligible[:, OPERAND_2] = np.array(shape.arity)[rows[:, OPERATOR]] == 2
    if len(shape.operators) < 2:
        eligible[:, OPERATOR] = False
    chosen = (rng.random((n, 4)) < rate) & eligible
    if not chosen.any():
        candidates = np.flatnonzero(eligible)
        chosen.flat[candidates[rng.integers(0, len(candidates))]] = True
    choices = {
        OPERAND_1: shape.n_registers,
        OPERAND_2: shape.n_registers,
        OPERATOR: len(shape.operators),
        DESTINATION: shape.n_destinations,
    }
    for row, column in np.argwhere(chosen).tolist():
        current = int(rows[row, column])
        new = int(rng.integers(0, choices[column] - 1))
        rows[row, column] = new + (new >= current)
    return shape.law([(a, b, c, d) for a, b, c, d in rows.tolist()])
