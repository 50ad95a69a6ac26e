"""Random laws and fit_to_shape keep laws valid and in their shape."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings

from learner.lgp import LawShape, campaign_constants, fit_to_shape, law_from_expression, random_law
from protocol.law import LawSpec
from tests.reference import ref_outputs
from tests.unit.learner.lgp_strategies import SENSOR_INPUTS, seeds, shapes, special_inputs


def assert_valid_member(law: LawSpec, shape: LawShape) -> None:
    """Re-validates from plain data: the law is a LawSpec of this shape within its bounds."""
    again = LawSpec.model_validate(law.model_dump(), context={"max_instructions": shape.max_instructions})
    assert again == law
    shape.check_law(law, lengths=True)
    assert all(dest < law.first_constant_register for *_, dest in law.instructions)


@settings(max_examples=150, deadline=None)
@given(shape=shapes(), seed=seeds)
def test___random_law___valid_member_of_its_shape(shape: LawShape, seed: int) -> None:
    rng = np.random.default_rng(seed)
    for _ in range(5):
        assert_valid_member(random_law(rng, shape), shape)


def test___random_law___every_register_operator_and_destination_drawn() -> None:
    rng = np.random.default_rng(2)
    shape = LawShape(inputs=("s'1", "s'2"), constants=(0.5, 0.25), n_outputs=4)
    rows = np.array([row for _ in range(300) for row in random_law(rng, shape).instructions])
    assert set(rows[:, 0]) == set(range(shape.n_registers))
    assert set(rows[:, 1]) == set(range(shape.n_registers))
    assert set(rows[:, 2]) == set(range(8))
    assert set(rows[:, 3]) == set(range(shape.n_destinations))


def test___same_seed___same_law() -> None:
    shape = LawShape(
        inputs=tuple(SENSOR_INPUTS), constants=tuple(campaign_constants(np.random.default_rng(0)))
    )
    a = random_law(np.random.default_rng(9), shape)
    b = random_law(np.random.default_rng(9), shape)
    assert a == b and a.content_hash() == b.content_hash()
    assert a.constants == list(shape.constants)


@settings(max_examples=60, deadline=None)
@given(shape=shapes(max_length=12), seed=seeds)
def test___fit_to_shape___pads_short_laws_without_changing_commands(shape: LawShape, seed: int) -> None:
    rng = np.random.default_rng(seed)
    short = shape.law([(0, 0, 0, shape.n_inputs)])  # b1 := op(first input, first input)
    fitted = fit_to_shape(rng, short, shape)
    assert_valid_member(fitted, shape)
    assert fitted.instructions[: len(short.instructions)] == short.instructions
    assert fitted.content_hash() == short.content_hash()
    x = special_inputs(rng, 20, shape.n_inputs)
    assert np.array_equal(ref_outputs(fitted, x), ref_outputs(short, x), equal_nan=True)


def test___fit_to_shape___drops_dead_code_of_long_laws_or_explains() -> None:
    rng = np.random.default_rng(4)
    constants = (0.5,)
    wide = LawShape(inputs=("s'1", "s'2"), constants=constants, max_instructions=60)
    narrow = LawShape(inputs=("s'1", "s'2"), constants=constants, min_instructions=2, max_instructions=5)
    dead = [(0, 1, 0, 1)] * 40  # s'2 := s'1 + s'2, never reaching the output
    law = wide.law([*dead, (0, 3, 2, 2)])  # b1 := s'1 * 0.5
    fitted = fit_to_shape(rng, law, narrow)
    assert fitted.instructions == [(0, 3, 2, 2), *fitted.instructions[1:]]
    assert len(fitted.instructions) == 2 and fitted.content_hash() == law.content_hash()
    too_long = wide.law([(0, 3, 2, 2)] + [(2, 3, 0, 2)] * 10)
    with pytest.raises(
        ValueError, match="effective code has 11 instructions, more than max_instructions = 5"
    ):
        fit_to_shape(rng, too_long, narrow)


def test___fit_to_shape___seeded_expression_reaches_min_length() -> None:
    table = [0.622]
    shape = LawShape(inputs=tuple(f"h{j}" for j in range(1, 10)), constants=tuple(table))
    law = law_from_expression("H(h5/h8 - 0.622)", shape.inputs, 1, table)
    fitted = fit_to_shape(np.random.default_rng(0), law, shape)
    assert len(fitted.instructions) == 5
    assert fitted.content_hash() == law.content_hash()
