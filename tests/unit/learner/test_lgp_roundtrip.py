"""parse(render(law)) gives the same commands as the law, bit for bit, NaN cases included."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from learner.lgp import LawShape, campaign_constants, exact_expression, law_from_expression, random_law
from protocol.law import OPERATOR_NAMES, LawSpec
from tests.reference import (
    ref_commands,
    ref_harmonic_inputs,
    ref_lines,
    ref_operator,
    ref_outputs,
    ref_run_program,
)
from tests.unit.learner.lgp_strategies import (
    HARMONIC_INPUTS,
    MIXED_INPUTS,
    SENSOR_INPUTS,
    seeds,
    shapes,
    special_inputs,
)

TOLERATED = ("needs more registers than the law has", "copying a value into an output needs")


def reparse(law: LawSpec, max_inline_nodes: int = 200) -> tuple[str, LawSpec | None]:
    """The exact text and the law compiled back from it (None if the law's registers cannot hold it)."""
    text = exact_expression(law, max_inline_nodes=max_inline_nodes)
    try:
        return text, law_from_expression(text, law.inputs, law.n_outputs, law.constants, law.operators)
    except ValueError as exc:
        if any(reason in str(exc) for reason in TOLERATED):
            return text, None
        raise


def assert_same_commands(a: LawSpec, b: LawSpec, x: np.ndarray) -> None:
    ya, yb = ref_outputs(a, x), ref_outputs(b, x)
    assert np.array_equal(ya, yb, equal_nan=True), (exact_expression(a), a.instructions, b.instructions)
    assert np.array_equal(ref_lines(ya).lines, ref_lines(yb).lines)


@settings(max_examples=200, deadline=None)
@given(shape=shapes(), seed=seeds, forced_names=st.booleans())
def test___round_trip___same_outputs_on_random_special_inputs(
    shape: LawShape, seed: int, forced_names: bool
) -> None:
    rng = np.random.default_rng(seed)
    law = random_law(rng, shape)
    text, again = reparse(law, 0 if forced_names else 200)
    assume(again is not None)
    assert again is not None
    assert_same_commands(law, again, special_inputs(rng, 60, shape.n_inputs))
    assert exact_expression(again, max_inline_nodes=0 if forced_names else 200) == text


@settings(max_examples=100, deadline=None)
@given(seed=seeds, n_outputs=st.sampled_from([1, 4]), count=st.integers(1, 9))
def test___round_trip___same_commands_on_real_harmonics_from_k_0(
    seed: int, n_outputs: int, count: int
) -> None:
    rng = np.random.default_rng(seed)
    inputs = tuple(rng.choice(HARMONIC_INPUTS, size=count, replace=False))
    shape = LawShape(inputs=inputs, constants=tuple(campaign_constants(rng)), n_outputs=n_outputs)
    x = ref_harmonic_inputs(list(inputs), 401)
    assert np.all(x[0] == 0.0)
    law = random_law(rng, shape)
    _, again = reparse(law)
    assume(again is not None)
    assert again is not None
    assert np.array_equal(ref_commands(law, x), ref_commands(again, x))
    assert_same_commands(law, again, x)


def test___division_by_zero_at_k_0___holds_and_round_trips() -> None:
    law = law_from_expression("H(h5/h8 - 0.622)", HARMONIC_INPUTS, 1, [0.622])
    x = ref_harmonic_inputs(HARMONIC_INPUTS, 400)
    y = ref_outputs(law, x)[:, 0]
    assert np.isnan(y[0]) and np.isnan(y[200])  # 0/0 at every common period
    lines = ref_lines(y[:, None])
    assert lines.nan_holds[0] >= 2 and lines.lines[0, 0] == 0
    _, again = reparse(law)
    assert again is not None
    assert_same_commands(law, again, x)


@pytest.mark.parametrize(
    ("inputs", "n_outputs", "bounds"),
    [
        (HARMONIC_INPUTS, 1, (5, 30)),  # SIMFF
        (SENSOR_INPUTS, 1, (20, 50)),  # SIMO
        (MIXED_INPUTS, 1, (5, 30)),  # SISO-like, filtered and raw signals
        (SENSOR_INPUTS, 4, (5, 30)),  # MIMO
        (HARMONIC_INPUTS, 4, (5, 30)),  # MIMFF
    ],
)
def test___paper_shapes___every_random_law_round_trips(
    inputs: list[str], n_outputs: int, bounds: tuple[int, int]
) -> None:
    rng = np.random.default_rng(hash((len(inputs), n_outputs, bounds)) % 2**32)
    shape = LawShape(
        inputs=tuple(inputs),
        constants=tuple(campaign_constants(rng)),
        n_outputs=n_outputs,
        min_instructions=bounds[0],
        max_instructions=bounds[1],
    )
    x = special_inputs(rng, 25, len(inputs))
    for _ in range(150):
        law = random_law(rng, shape)
        _, again = reparse(law)
        assert again is not None, exact_expression(law)
        assert_same_commands(law, again, x)


def test___reference_operators___follow_the_architecture_table() -> None:
    inf, nan = np.float64(np.inf), np.float64(np.nan)
    zero, one = np.float64(0.0), np.float64(1.0)
    assert np.isnan(ref_operator("-", inf, inf)) and np.isnan(ref_operator("*", zero, inf))
    assert ref_operator("/", one, zero) == inf and ref_operator("/", -one, zero) == -inf
    assert np.isnan(ref_operator("/", zero, zero))
    assert np.isnan(ref_operator("sin", inf, zero)) and np.isnan(ref_operator("cos", -inf, zero))
    assert ref_operator("tanh", inf, zero) == 1.0 and ref_operator("tanh", -inf, zero) == -1.0
    assert (
        ref_operator("log10", zero, zero) == -inf and ref_operator("log10", np.float64(-100.0), zero) == 2.0
    )
    assert np.isnan(ref_operator("log10", nan, zero))
    assert set(OPERATOR_NAMES) <= {"+", "-", "*", "/", "sin", "cos", "tanh", "log10"}
    with pytest.raises(ValueError, match="unknown operator"):
        ref_operator("exp", one, one)


def test___reference_program___outputs_start_at_zero_constants_from_the_law() -> None:
    law = LawSpec(instructions=[(1, 2, 0, 1)], inputs=["s'1"], constants=[0.25])  # b1 := b1 + 0.25
    assert ref_run_program(law, [7.0]).tolist() == [0.25]
    assert ref_run_program(law, [7.0, 1.0, 0.25]).tolist() == [1.25]
    with pytest.raises(ValueError, match="expected 1 input values"):
        ref_run_program(law, [1.0, 2.0])


def test___reference_lines___hold_heaviside_and_two_tick_guard() -> None:
    y = np.array([1, -1, -1, 1, np.nan, np.inf, -2, 3, -3, 0, 0, 0], dtype=float)[:, None]
    result = ref_lines(y)
    # requests: 1 0 0 1 (1) (1) 0 1 0 0 0 0 ; start OFF with ticks_in_state = 2 (first change at once)
    assert result.lines[:, 0].tolist() == [1, 1, 0, 0, 1, 1, 0, 0, 0, 0, 0, 0]
    assert np.all(result.lines == result.lines[:, :1])  # one output drives all four lines
    assert result.nan_holds.tolist() == [2, 2, 2, 2]
    assert result.switches.tolist() == [4, 4, 4, 4]
    assert result.deferrals.tolist() == [3, 3, 3, 3]  # ticks 1, 3 and 7


def test___reference_lines___four_outputs_drive_their_own_line() -> None:
    y = np.array([[1, -1, 1, -1], [1, -1, -1, 1], [1, 1, -1, 1]], dtype=float)
    assert ref_lines(y).lines.tolist() == [[1, 0, 1, 0], [1, 0, 1, 1], [1, 1, 0, 1]]  # line 2 deferred once


def test___reference_harmonics___periods_and_zero_at_k_0() -> None:
    x = ref_harmonic_inputs(["h7", "h1"], 400)
    assert np.all(x[0] == 0.0)
    assert np.array_equal(x[6:12, 0], x[0:6, 0]) and np.array_equal(x[200:400, 1], x[0:200, 1])
    assert x[1, 0] == np.sin(2 * np.pi / 6)
    with pytest.raises(ValueError, match="s'1 is not a harmonic input"):
        ref_harmonic_inputs(["s'1"], 3)
