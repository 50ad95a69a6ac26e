"""Effective code per output: dropping the other rows never changes that output."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings

from learner.lgp import LawShape, effective_fraction, effective_rows_per_output, random_law
from protocol.law import LawSpec
from tests.reference import ref_outputs
from tests.unit.learner.lgp_strategies import seeds, shapes, special_inputs


@settings(max_examples=100, deadline=None)
@given(shape=shapes(), seed=seeds)
def test___rows_effective_for_an_output___alone_compute_it(shape: LawShape, seed: int) -> None:
    rng = np.random.default_rng(seed)
    law = random_law(rng, shape)
    x = special_inputs(rng, 30, shape.n_inputs)
    full = ref_outputs(law, x)
    per_output = effective_rows_per_output(law)
    assert len(per_output) == shape.n_outputs
    assert sorted(set().union(*per_output)) == law.effective_rows()
    for e, rows in enumerate(per_output):
        only = shape.law([law.instructions[r] for r in rows])
        assert np.array_equal(ref_outputs(only, x)[:, e], full[:, e], equal_nan=True)
    assert np.array_equal(ref_outputs(law.effective(), x), full, equal_nan=True)


def test___four_outputs___each_gets_its_own_rows() -> None:
    # registers: s'1 0, b1..b4 1..4, constant 5
    law = LawSpec(
        instructions=[(0, 5, 2, 1), (0, 0, 6, 0), (0, 5, 0, 3), (1, 1, 0, 2), (0, 0, 0, 0)],
        inputs=["s'1"],
        constants=[0.5],
        n_outputs=4,
    )
    assert effective_rows_per_output(law) == [[0], [0, 3], [1, 2], []]
    assert effective_fraction(law) == 4 / 5
    assert effective_fraction(LawSpec(instructions=[], inputs=["s'1"])) == 0.0
