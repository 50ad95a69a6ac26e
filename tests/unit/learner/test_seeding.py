"""Seeds: laws moved onto a campaign's registers keep their commands; a 1-output law drives 4 edges."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pytest

from learner.lgp import LawShape, campaign_constants, law_from_expression, literals_in_expression
from learner.preeval import CommandRunner
from learner.seeding import adapt_law
from protocol.law import LawSpec
from rt_loop.law.compile import compile_law
from tests.unit.learner.campaign_fakes import unforced_cp

SISO = ("shat4_1", "shat4_2", "shat4_3", "shat4_4", "shat4_5", "sbar4", "s'4")


def commands(law: LawSpec, samples: int = 3000) -> np.ndarray:
    return CommandRunner().commands(compile_law(law), np.ascontiguousarray(unforced_cp(8, samples)))


def law(
    expression: str, inputs: Sequence[str], constants: list[float] | None = None, n_outputs: int = 1
) -> LawSpec:
    table = literals_in_expression(expression) if constants is None else constants
    return law_from_expression(expression, list(inputs), n_outputs, table)


@pytest.mark.parametrize(
    "expression", ["tanh(shat4_4) - 0.13", "tanh(tanh(s'4)) - 0.01", "sbar4 * s'4 + 0.001"]
)
def test___single_output_seed___drives_all_four_edges_alike(expression: str) -> None:
    literals = literals_in_expression(expression)
    constants = campaign_constants(np.random.default_rng(0), 6, extra_literals=literals)
    shape = LawShape(inputs=SISO, constants=tuple(constants), n_outputs=4)
    single = law(expression, SISO)
    four = adapt_law(single, shape)
    shape.check_law(four)
    u1, u4 = commands(single), commands(four)
    assert u1[:, 0].any() and not u1[:, 0].all()
    assert np.array_equal(u4, np.repeat(u1[:, :1], 4, axis=1))


def test___inputs_move_by_name_and_constants_by_value() -> None:
    source = law("tanh(s'4) - 0.05", ["s'1", "s'2", "s'3", "s'4"])
    shape = LawShape(inputs=("h7", "s'4", "s'9"), constants=(0.3, 0.05, -0.7))
    moved = adapt_law(source, shape)
    assert moved.inputs_read() == ["s'4"]
    assert np.array_equal(commands(moved), commands(source))


def test___missing_input_operator_or_constant___is_a_clear_error() -> None:
    source = law("tanh(s'4) - 0.05", ["s'4"])
    with pytest.raises(ValueError, match="reads s'4"):
        adapt_law(source, LawShape(inputs=("s'3",), constants=(0.05,)))
    with pytest.raises(ValueError, match="operator 'tanh'"):
        adapt_law(source, LawShape(inputs=("s'4",), constants=(0.05,), operators=("+", "-")))
    with pytest.raises(ValueError, match="not in the campaign's constant table"):
        adapt_law(source, LawShape(inputs=("s'4",), constants=(0.5,)))
    four = law("b1 = s'4; b2 = s'4; b3 = s'4; b4 = s'4", ["s'4"], [], 4)
    with pytest.raises(ValueError, match="4-output law cannot seed a single-output"):
        adapt_law(four, LawShape(inputs=("s'4",), constants=()))
