"""Two-point segment crossover: children valid, within bounds, made of the parents' rows."""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from learner.lgp import LawShape, crossover, random_law, segment_lengths
from tests.unit.learner.lgp_strategies import seeds, shapes
from tests.unit.learner.test_lgp_random_law import assert_valid_member


@settings(max_examples=150, deadline=None)
@given(shape=shapes(), seed=seeds)
def test___crossover___children_valid_within_bounds_and_conserve_rows(shape: LawShape, seed: int) -> None:
    rng = np.random.default_rng(seed)
    for _ in range(5):
        a, b = random_law(rng, shape), random_law(rng, shape)
        c, d = crossover(rng, a, b, shape)
        assert_valid_member(c, shape)
        assert_valid_member(d, shape)
        assert len(c.instructions) + len(d.instructions) == len(a.instructions) + len(b.instructions)
        assert Counter(c.instructions) + Counter(d.instructions) == Counter(a.instructions) + Counter(
            b.instructions
        )


def test___crossover___exchanges_one_segment_each_way() -> None:
    shape = LawShape(inputs=("s'1",), constants=(), operators=("+",), min_instructions=3, max_instructions=8)
    a = shape.law([(0, 0, 0, 0)] * 6)  # rows recognisable by their destination
    b = shape.law([(0, 0, 0, 1)] * 5)
    rng = np.random.default_rng(3)
    seen_lengths = set()
    for _ in range(200):
        c, d = crossover(rng, a, b, shape)
        dest_c = [row[3] for row in c.instructions]
        dest_d = [row[3] for row in d.instructions]
        # each child: one contiguous block of the other parent's rows inside its own rows
        for dests, own in ((dest_c, 0), (dest_d, 1)):
            foreign = [i for i, v in enumerate(dests) if v != own]
            assert foreign == list(range(foreign[0], foreign[-1] + 1))
        seen_lengths.add(len(c.instructions))
    assert seen_lengths == set(range(3, 9))


@given(
    n_a=st.integers(1, 40),
    n_b=st.integers(1, 40),
    low=st.integers(1, 40),
    span=st.integers(0, 40),
    seed=seeds,
)
def test___segment_lengths___keep_both_children_in_bounds(
    n_a: int, n_b: int, low: int, span: int, seed: int
) -> None:
    high = low + span
    if not (low <= n_a <= high and low <= n_b <= high):
        return
    l_a, l_b = segment_lengths(np.random.default_rng(seed), n_a, n_b, low, high)
    assert 1 <= l_a <= n_a and 1 <= l_b <= n_b
    assert low <= n_a - l_a + l_b <= high
    assert low <= n_b - l_b + l_a <= high


def test___parent_out_of_bounds_or_of_another_shape___rejected() -> None:
    rng = np.random.default_rng(0)
    shape = LawShape(inputs=("s'1", "s'2"), constants=(0.5,))
    a = random_law(rng, shape)
    short = shape.law([(0, 1, 0, 2)])
    with pytest.raises(ValueError, match=r"1 instructions, outside the bounds 5\.\.30"):
        crossover(rng, a, short, shape)
    other = LawShape(inputs=("s'1", "s'2"), constants=(0.25,))
    with pytest.raises(ValueError, match="does not match the campaign's shape"):
        crossover(rng, a, random_law(rng, other), shape)


def test___same_seed___same_children() -> None:
    shape = LawShape(inputs=("s'1", "s'2", "s'3"), constants=(0.5, -0.5))
    a, b = random_law(np.random.default_rng(1), shape), random_law(np.random.default_rng(2), shape)
    assert crossover(np.random.default_rng(7), a, b, shape) == crossover(
        np.random.default_rng(7), a, b, shape
    )
