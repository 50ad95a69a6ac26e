"""Mutation: changes at least one meaningful element, to an allowed different value."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from learner.lgp import LawShape, mutate, random_law
from protocol.law import OPERATOR_ARITY, LawSpec
from tests.unit.learner.lgp_strategies import seeds, shapes
from tests.unit.learner.test_lgp_random_law import assert_valid_member


def meaningful(law: LawSpec) -> list[tuple[int, int, int, int]]:
    """Rows with the ignored operand of one-operand operators blanked."""
    return [
        (a, b if OPERATOR_ARITY[law.operators[op]] == 2 else -1, op, d) for a, b, op, d in law.instructions
    ]


@settings(max_examples=150, deadline=None)
@given(shape=shapes(), seed=seeds, rate=st.sampled_from([None, 0.0, 0.05, 0.5, 1.0]))
def test___mutate___valid_same_length_and_changes_something(
    shape: LawShape, seed: int, rate: float | None
) -> None:
    rng = np.random.default_rng(seed)
    for _ in range(5):
        law = random_law(rng, shape)
        child = mutate(rng, law, shape, element_rate=rate)
        assert_valid_member(child, shape)
        assert len(child.instructions) == len(law.instructions)
        assert meaningful(child) != meaningful(law)
        before, after = np.array(law.instructions), np.array(child.instructions)
        unary = np.array([OPERATOR_ARITY[law.operators[op]] == 1 for op in before[:, 2]])
        assert np.array_equal(before[unary, 1], after[unary, 1])  # ignored operand never mutated


def test___rate_zero___exactly_one_element_changes() -> None:
    rng = np.random.default_rng(5)
    shape = LawShape(inputs=("s'1", "s'2"), constants=(0.5,))
    for _ in range(50):
        law = random_law(rng, shape)
        changed = np.array(mutate(rng, law, shape, element_rate=0.0).instructions) != np.array(
            law.instructions
        )
        assert changed.sum() == 1


def test___rate_one___every_eligible_element_changes() -> None:
    rng = np.random.default_rng(6)
    shape = LawShape(inputs=("s'1", "s'2"), constants=(0.5,), operators=("+", "tanh"))
    law = random_law(rng, shape)
    before, after = (
        np.array(law.instructions),
        np.array(mutate(rng, law, shape, element_rate=1.0).instructions),
    )
    binary = before[:, 2] == 0
    assert np.all(before[:, [0, 2, 3]] != after[:, [0, 2, 3]])
    assert np.all(before[binary, 1] != after[binary, 1])


def test___default_rate___about_two_changes() -> None:
    rng = np.random.default_rng(8)
    shape = LawShape(inputs=tuple(f"s'{i}" for i in range(1, 13)), constants=(0.5,) * 6)
    changes = []
    for _ in range(400):
        law = random_law(rng, shape)
        changes.append((np.array(mutate(rng, law, shape).instructions) != np.array(law.instructions)).sum())
    assert 1.6 < np.mean(changes) < 2.4


def test___single_operator___operator_column_untouched() -> None:
    rng = np.random.default_rng(1)
    shape = LawShape(inputs=("s'1",), constants=(), operators=("*",))
    for _ in range(30):
        law = random_law(rng, shape)
        child = mutate(rng, law, shape, element_rate=0.5)
        assert all(row[2] == 0 for row in child.instructions)


def test___bad_rate_or_shape___rejected() -> None:
    rng = np.random.default_rng(0)
    shape = LawShape(inputs=("s'1",), constants=(0.5,))
    law = random_law(rng, shape)
    with pytest.raises(ValueError, match=r"element_rate = 1.5: must be a probability in \[0, 1\]"):
        mutate(rng, law, shape, element_rate=1.5)
    with pytest.raises(ValueError, match="does not match"):
        mutate(rng, law, LawShape(inputs=("s'2",), constants=(0.5,)))
