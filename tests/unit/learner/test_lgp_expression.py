"""Rendering: exact expressions keep the program's operation tree; simplified ones read like the paper."""

from __future__ import annotations

import numpy as np
import pytest

from learner.lgp import (
    LawShape,
    exact_expression,
    law_from_expression,
    program_listing,
    simplified_expression,
)
from learner.lgp.expression import CANCELLED_NOTE
from protocol.law import OPCODE, LawSpec
from tests.reference import ref_harmonic_inputs, ref_outputs

HARMONICS = [f"h{j}" for j in range(1, 10)]
ADD, SUB, MUL, DIV, SIN, COS, TANH, LOG10 = (
    OPCODE[n] for n in ("+", "-", "*", "/", "sin", "cos", "tanh", "log10")
)


def harmonic_law(rows: list[tuple[int, int, int, int]], constants: list[float]) -> LawSpec:
    """Registers: h1..h9 = 0..8, b1 = 9, constants from 10."""
    return LawSpec(instructions=rows, inputs=HARMONICS, constants=constants)


def test___paper_law_h5_over_h8___renders_as_in_the_paper() -> None:
    law = harmonic_law(
        [(4, 7, DIV, 9), (0, 1, ADD, 0), (9, 10, SUB, 9), (3, 3, MUL, 2)],  # rows 1 and 3 are dead code
        [0.6221934, -0.3],
    )
    assert simplified_expression(law) == "H(h5/h8 - 0.622)"
    assert exact_expression(law) == "H(h5/h8 - 0.6221934)"


def test___paper_law_tanh_tanh___renders_as_in_the_paper() -> None:
    law = LawSpec(
        instructions=[(0, 0, TANH, 0), (0, 2, TANH, 0), (0, 2, SUB, 1)],  # tanh ignores operand 2
        inputs=["s'4"],
        constants=[0.1],
    )
    assert simplified_expression(law) == "H(tanh(tanh(s'4)) - 0.1)"
    assert exact_expression(law) == "H(tanh(tanh(s'4)) - 0.1)"


def test___evaluation_order___kept_with_minimal_parentheses() -> None:
    cases = {
        "H(h1 + h2 + h3)": [(0, 1, ADD, 9), (9, 2, ADD, 9)],
        "H(h1 + (h2 + h3))": [(1, 2, ADD, 1), (0, 1, ADD, 9)],
        "H(h1 - (h2 - h3))": [(1, 2, SUB, 1), (0, 1, SUB, 9)],
        "H(h1*h2/h3)": [(0, 1, MUL, 0), (0, 2, DIV, 9)],
        "H(h1*(h2/h3))": [(1, 2, DIV, 1), (0, 1, MUL, 9)],
        "H((h1 + h2)*h3)": [(0, 1, ADD, 0), (0, 2, MUL, 9)],
        "H(h1/h1)": [(0, 0, DIV, 9)],
        "H(log10(sin(h1)) - cos(h2))": [(0, 0, SIN, 0), (0, 0, LOG10, 0), (1, 1, COS, 1), (0, 1, SUB, 9)],
        "H(0.0 + h1)": [(9, 0, ADD, 9)],  # the output register starts at 0
        "H(0.0)": [(0, 1, ADD, 0)],  # nothing reaches the output
    }
    for text, rows in cases.items():
        assert exact_expression(harmonic_law(rows, [])) == text


def test___constants___repr_exact_and_negative_without_parentheses() -> None:
    c = 0.1 + 0.2  # 0.30000000000000004
    law = harmonic_law([(0, 10, MUL, 0), (11, 0, SUB, 9)], [-0.5, c])
    assert exact_expression(law) == "H(0.30000000000000004 - h1*-0.5)"
    assert simplified_expression(law) == "H(0.5*h1 + 0.3)"


def test___nan_cases___kept_exact_erased_only_in_display() -> None:
    law = harmonic_law([(0, 0, SUB, 1), (1, 1, DIV, 9)], [])  # (h1 - h1)/(h1 - h1)
    assert exact_expression(law) == "H((h1 - h1)/(h1 - h1))"
    assert simplified_expression(law) == "H((h1 - h1)/(h1 - h1))"  # sympy's nan: show what runs
    law = harmonic_law([(0, 0, DIV, 9)], [])
    assert simplified_expression(law) == "H(1)" + CANCELLED_NOTE


@pytest.mark.parametrize(
    ("rows", "noted"),
    [
        ([(0, 0, DIV, 9), (9, 9, SIN, 9)], True),  # sin(h1/h1) -> sin(1)
        ([(0, 1, MUL, 9), (9, 1, DIV, 9)], True),  # (h1*h2)/h2 -> h1
        ([(4, 7, DIV, 9)], False),  # h5/h8 stays a quotient
        ([(0, 1, ADD, 9)], False),  # no division
    ],
)
def test___simplified_form___notes_a_cancelled_division_only_when_sympy_removed_one(
    rows: list[tuple[int, int, int, int]], noted: bool
) -> None:
    assert simplified_expression(harmonic_law(rows, [])).endswith(CANCELLED_NOTE) is noted


def test___four_outputs___each_named_b1_to_b4() -> None:
    law = LawSpec(
        instructions=[(0, 6, MUL, 2), (2, 1, ADD, 3), (0, 0, TANH, 5)],
        inputs=["s'1", "s'2"],
        constants=[0.25],
        n_outputs=4,
    )  # registers: s'1 0, s'2 1, b1..b4 2..5, constant 6
    assert exact_expression(law) == "b1 = H(s'1*0.25); b2 = H(s'1*0.25 + s'2); b3 = H(0.0); b4 = H(tanh(s'1))"
    assert simplified_expression(law) == (
        "b1 = H(0.25*s'1); b2 = H(0.25*s'1 + s'2); b3 = H(0); b4 = H(tanh(s'1))"
    )


def test___exponential_sharing___named_once_linear_size() -> None:
    rows = [(0, 0, ADD, 0)] * 40 + [(0, 10, MUL, 9)]  # h1 doubled 40 times: a tree of 2^41 nodes
    law = harmonic_law(rows, [0.5])
    text = exact_expression(law)
    assert text.startswith("t1 = h1 + h1; t2 = t1 + t1; t3 = t2 + t2;")
    assert text.endswith("t39 = t38 + t38; H((t39 + t39)*0.5)")
    assert len(text) < 1000
    display = simplified_expression(law)
    assert display.endswith("H((t39 + t39)*0.5)") and len(display) < 1000
    again = law_from_expression(text, HARMONICS, 1, [0.5])
    x = ref_harmonic_inputs(HARMONICS, 30)
    assert np.array_equal(ref_outputs(again, x), ref_outputs(law, x), equal_nan=True)


def test___small_shared_subexpression___inlined_unless_forced() -> None:
    law = LawSpec(instructions=[(0, 0, TANH, 0), (0, 0, MUL, 1)], inputs=["s'4"], constants=[])
    assert exact_expression(law) == "H(tanh(s'4)*tanh(s'4))"
    assert exact_expression(law, max_inline_nodes=0) == "t1 = tanh(s'4); H(t1*t1)"
    assert simplified_expression(law) == "H(tanh(s'4)**2)"


def test___large_law___display_falls_back_to_rounded_exact_form() -> None:
    law = harmonic_law([(0, 10, MUL, 9)] + [(9, 10, ADD, 9)] * 30, [0.123456])
    assert simplified_expression(law, sympy_max_nodes=10).startswith("H(h1*0.123 + 0.123 + 0.123")


def test___program_listing___names_registers_and_marks_dead_code() -> None:
    law = harmonic_law([(4, 7, DIV, 9), (0, 1, ADD, 0), (9, 10, SUB, 9), (3, 3, SIN, 2)], [0.622])
    assert program_listing(law) == [
        "   0: b1 := h5 / h8",
        "#  1: h1 := h1 + h2",
        "   2: b1 := b1 - 0.622",
        "#  3: h3 := sin(h4)",
    ]


def test___rendering___does_not_depend_on_dead_code_or_shape_helpers() -> None:
    shape = LawShape(inputs=tuple(HARMONICS), constants=(0.622,))
    law = shape.law([(4, 7, DIV, 9), (9, 9, SIN, 3), (9, 9, SUB, 9)])
    assert exact_expression(law) == exact_expression(law.effective()) == "H(h5/h8 - h5/h8)"


def test___non_finite_constant_subexpression___shown_as_the_program_runs_not_accumbounds() -> None:
    from learner.lgp import simplified_expression
    from protocol.law import LawSpec

    law = LawSpec(instructions=[(1, 1, 7, 1), (1, 1, 4, 1)], inputs=["h1"])  # sin(log10(0))
    text = simplified_expression(law)
    assert "AccumBounds" not in text
    assert text == "H(sin(log10(0)))"
