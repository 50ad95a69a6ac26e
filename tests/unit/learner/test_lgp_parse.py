"""law_from_expression: seeding laws from text, with exact code and precise errors."""

from __future__ import annotations

import numpy as np
import pytest

from learner.lgp import LawShape, campaign_constants, law_from_expression, literals_in_expression, seed_law
from protocol.law import OPERATOR_NAMES
from tests.reference import ref_commands, ref_harmonic_inputs, ref_outputs
from tests.unit.learner.lgp_strategies import special_inputs

HARMONICS = [f"h{j}" for j in range(1, 10)]


def outputs_of(
    text: str, inputs: list[str], table: list[float], x: np.ndarray, n_outputs: int = 1
) -> np.ndarray:
    return ref_outputs(law_from_expression(text, inputs, n_outputs, table), x)


def test___paper_seed___computes_h5_over_h8_minus_constant() -> None:
    table = [0.622]
    x = ref_harmonic_inputs(HARMONICS, 400)
    with np.errstate(all="ignore"):
        expected = x[:, 4] / x[:, 7] - 0.622
    for text in ("H(h5/h8 - 0.622)", "h5/h8 - 0.622", "b = H(h5/h8 - 0.622)", " b1=H( h5 / h8-0.622 ) ;"):
        got = outputs_of(text, HARMONICS, table, x)[:, 0]
        assert np.array_equal(got, expected, equal_nan=True)
    assert np.isnan(expected[0])  # k = 0: h5 = h8 = 0, 0/0


def test___paper_seed___uses_two_instructions_and_scratch_only_where_free() -> None:
    law = law_from_expression("H(tanh(tanh(s'4)) - 0.1)", ["s'4"], 1, [0.1])
    assert len(law.instructions) == 3
    assert law.inputs_read() == ["s'4"]
    x = special_inputs(np.random.default_rng(0), 200, 1)
    with np.errstate(all="ignore"):
        expected = np.tanh(np.tanh(x[:, 0])) - 0.1
    assert np.array_equal(ref_outputs(law, x)[:, 0], expected, equal_nan=True)


def test___negative_literal_and_unary_minus___exact_without_a_zero_constant() -> None:
    x = special_inputs(np.random.default_rng(1), 300, 2)
    got = outputs_of("H(-0.479*h7)", ["h7", "h3"], [-0.479], x)[:, 0]
    with np.errstate(all="ignore"):
        assert np.array_equal(got, -0.479 * x[:, 0], equal_nan=True)
        got = outputs_of("H(-(h7) - -h3)", ["h7", "h3"], [], x)[:, 0]
        assert np.array_equal(got, (0.0 - x[:, 0]) - (0.0 - x[:, 1]), equal_nan=True)
    got = outputs_of("H(-h7)", ["h7"], [0.0], x[:, :1])[:, 0]  # a table 0.0 is used when present
    with np.errstate(all="ignore"):
        assert np.array_equal(got, 0.0 - x[:, 0], equal_nan=True)


def test___literals_in_expression___distinct_by_bits_without_plain_zero() -> None:
    assert literals_in_expression("H(h5/h8 - 0.622)") == [0.622]
    found = literals_in_expression("-0.479*h7 + 0.5 - .5 + 5e-1 - -0.0 + 0.0 - -(h1)")
    assert [v.hex() for v in found] == [(-0.479).hex(), (0.5).hex(), (-0.0).hex()]
    table = campaign_constants(np.random.default_rng(0), extra_literals=found)
    law_from_expression("-0.479*h7 + 0.5 - .5 + 5e-1 - -0.0 + 0.0 - -(h7)", ["h7", "h1"], 1, table)


def test___temporaries___shared_value_computed_once() -> None:
    law = law_from_expression("t1 = h5*h8; H(t1/t1 - 0.5)", ["h5", "h8"], 1, [0.5])
    assert len(law.instructions) == 3
    inline = law_from_expression("H(h5*h8/(h5*h8) - 0.5)", ["h5", "h8"], 1, [0.5])
    assert inline.instructions == law.instructions  # identical sub-expressions share one value


def test___four_outputs___each_line_its_own_law() -> None:
    text = "b3 = H(0.0); b1 = H(s'1); b2 = H(-0.5*s'2); b4 = H(s'1)"
    x = special_inputs(np.random.default_rng(2), 200, 2)
    y = outputs_of(text, ["s'1", "s'2"], [-0.5], x, n_outputs=4)
    assert np.array_equal(y[:, 0], x[:, 0] + 0.0, equal_nan=True)
    assert np.array_equal(y[:, 1], -0.5 * x[:, 1], equal_nan=True)
    assert np.all(y[:, 2] == 0.0)
    assert np.array_equal(y[:, 3], x[:, 0] + 0.0, equal_nan=True)


def test___copy_with_only_minus___still_exact() -> None:
    law = law_from_expression("H(h1)", ["h1"], 1, [], operators=["-"])
    x = special_inputs(np.random.default_rng(3), 100, 1)
    assert np.array_equal(ref_outputs(law, x)[:, 0], x[:, 0], equal_nan=True)


def test___seed_law___fits_the_campaign_shape() -> None:
    text = "H(h5/h8 - 0.622)"
    table = campaign_constants(np.random.default_rng(0), extra_literals=literals_in_expression(text))
    shape = LawShape(inputs=tuple(HARMONICS), constants=tuple(table))
    law = seed_law(np.random.default_rng(1), text, shape)
    shape.check_law(law, lengths=True)
    x = ref_harmonic_inputs(HARMONICS, 200)
    direct = law_from_expression(text, HARMONICS, 1, table)
    assert np.array_equal(ref_commands(law, x), ref_commands(direct, x))


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("H(h5/h8 - 0.62", r"expected '\)' closing H\(, found the end at position 15"),
        ("H(h5 $ h8)", r"unexpected character '\$' at position 6"),
        ("H(exp(h5))", r"unknown function 'exp'; use one of sin, cos, tanh, log10 at position 3"),
        ("H(h5/h10)", r"unknown name 'h10': .* hj with j in 1..9\) at position 6"),
        (
            "H(h5/h8)",
            r"input h8 is not among the law's inputs \['h5', 'h1'\]; add it to inputs at position 6",
        ),
        (
            "H(h5 - 0.7)",
            r"literal 0.7 is not in the campaign's constant table; add it first .* at position 8",
        ),
        ("H(h5) - 0.5", r"H\(...\) must enclose the whole output; found more after it at position 7"),
        ("sin(H(h5))", r"H\(...\) may only enclose a whole output at position 5"),
        ("H(b1 + h5)", "output b1 cannot be read"),
        ("H(x1)", "unknown name 'x1'"),
        ("H(2h5)", "unexpected 'h' after the number at position 4"),
        ("H(h5 h1)", r"expected '\)' closing H\(, found 'h1' at position 6"),
        ("", r"expected a number, an input, a function or '\(', found the end at position 1"),
        ("H(h5 +)", r"expected a number, an input, a function or '\(', found '\)' at position 7"),
        ("h5 = 0.5; H(h5)", "h5 is an input and cannot be assigned"),
        ("t1 = H(h5); H(t1)", r"H\(...\) encloses an output, not t1"),
        ("t1 = h5; t1 = h1; H(t1)", "t1 is defined twice"),
        ("H(t2); t2 = h5", "unknown name 't2'"),
        ("H(h5); H(h1)", "output b1 is defined twice"),
        ("b2 = H(h5)", "b2: this law has only output b1"),
        ("sin = h5; H(sin)", "sin is a function and cannot be assigned"),
        ("t1 = h5", "expression defines no b1"),
        ("h5 h1", r"expected an operator, ';' or the end, found 'h1' at position 4"),
        ("H(" + "tanh(" * 400 + "h5" + ")" * 401, "nested too deeply"),
    ],
)
def test___bad_expression___rejected_with_position_and_fix(text: str, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        law_from_expression(text, ["h5", "h1"], 1, [0.5])


def test___four_output_errors___say_what_is_expected() -> None:
    with pytest.raises(ValueError, match="a 4-output law names each output: b1 = H"):
        law_from_expression("H(h5)", ["h5"], 4, [])
    with pytest.raises(ValueError, match="expression defines no b3, b4"):
        law_from_expression("b1 = H(h5); b2 = H(h5)", ["h5"], 4, [])
    with pytest.raises(ValueError, match="n_outputs = 2: use 1 or 4"):
        law_from_expression("H(h5)", ["h5"], 2, [])


def test___not_enough_registers___explains_how_to_add_scratch() -> None:
    text = "H(((h5 + h8)*(h5 - h8))/(h5*h8 - h8/h5))"
    with pytest.raises(
        ValueError, match=r"needs more registers than the law has .* add inputs the expression does not read"
    ):
        law_from_expression(text, ["h5", "h8"], 1, [])
    law = law_from_expression(text, ["h5", "h8", "h9"], 1, [])
    x = special_inputs(np.random.default_rng(4), 200, 3)
    h5, h8 = x[:, 0], x[:, 1]
    with np.errstate(all="ignore"):
        expected = ((h5 + h8) * (h5 - h8)) / (h5 * h8 - h8 / h5)
    assert np.array_equal(ref_outputs(law, x)[:, 0], expected, equal_nan=True)


def test___operator_outside_the_law_list___rejected() -> None:
    with pytest.raises(ValueError, match=r"uses '\*', which is not among the law's operators \['\+', '-'\]"):
        law_from_expression("H(h5*h5)", ["h5"], 1, [], operators=["+", "-"])
    with pytest.raises(ValueError, match="copying a value into an output needs '\\+' or '-'"):
        law_from_expression("H(h5)", ["h5"], 1, [], operators=["*"])


def test___bad_inputs_list___names_the_entry() -> None:
    with pytest.raises(ValueError, match=r"inputs\[1\]: unknown input 'z3'"):
        law_from_expression("H(h5)", ["h5", "z3"], 1, [])


def test___default_operators___all_eight() -> None:
    law = law_from_expression("H(log10(h5))", ["h5"], 1, [])
    assert law.operators == list(OPERATOR_NAMES)
