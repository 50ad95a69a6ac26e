"""LawSpec's fast paths give exactly what the plain definitions give, on random laws.

The hashed text is written out directly instead of through ``json.dumps``; the inputs read
come out of the backward liveness pass instead of a forward pass; the validators skip
their per-item loops when a whole-list check passes. Each is compared here with the
definition it replaces.
"""

from __future__ import annotations

import hashlib
import json
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pydantic import ValidationError

from protocol.inputs import parse_input
from protocol.law import _CANONICAL_INPUTS, OPERATOR_ARITY, LawSpec
from tests.law_strategies import law_specs

NAMES = sorted(_CANONICAL_INPUTS)
CONSTANTS = st.one_of(
    st.sampled_from([0.0, -0.0, 5e-324, -5e-324, 1.7976931348623157e308, -1.0, 1.0 / 3.0]),
    st.floats(allow_nan=False, allow_infinity=False),
)


def _spelled(name: str, variant: int) -> str:
    """``name`` or an accepted variant of it: surrounding spaces, a zero-padded number."""
    if variant == 1:
        return f" {name}\t"
    if variant == 2:
        head = name.rstrip("0123456789")
        return f"{head}00{name[len(head) :]}"
    return name


@st.composite
def _spelled_inputs(draw: st.DrawFn) -> list[str]:
    names = draw(st.lists(st.sampled_from(NAMES), min_size=1, max_size=14))
    return [_spelled(name, draw(st.integers(0, 5))) for name in names]


def laws() -> st.SearchStrategy[LawSpec]:
    """Valid laws of every shape: any inputs and spellings, operator lists, constants, 1 or 4 outputs."""
    return law_specs(_spelled_inputs(), CONSTANTS, max_constants=6, max_rows=40)


def json_text(law: LawSpec) -> str:
    """The hashed text as defined: json.dumps of the canonical payload, sorted keys, compact."""
    payload: dict[str, Any] = {
        "program": law.canonical_program(),
        "constants": [float(c).hex() for c in law.constants],
        "inputs": [parse_input(name).name for name in law.inputs],
        "n_outputs": law.n_outputs,
    }
    return json.dumps(payload, separators=(",", ":"), sort_keys=True)


def backward_rows(law: LawSpec, outputs: list[int]) -> list[int]:
    """Effective rows by definition: an instruction counts if a later needed register is its destination."""
    needed = {law.n_inputs + e for e in outputs}
    rows = []
    for row in reversed(range(len(law.instructions))):
        op1, op2, op, dest = law.instructions[row]
        if dest in needed:
            rows.append(row)
            needed.discard(dest)
            needed |= {op1, op2} if OPERATOR_ARITY[law.operators[op]] == 2 else {op1}
    return rows[::-1]


def forward_reads(law: LawSpec) -> set[int]:
    """Input registers some effective instruction reads before an effective instruction writes them."""
    written: set[int] = set()
    read: set[int] = set()
    for row in backward_rows(law, list(range(law.n_outputs))):
        op1, op2, op, dest = law.instructions[row]
        operands = [op1, op2] if OPERATOR_ARITY[law.operators[op]] == 2 else [op1]
        read |= {r for r in operands if r < law.n_inputs and r not in written}
        written.add(dest)
    return read


@settings(max_examples=300, deadline=None)
@given(law=laws())
def test___canonical_text___is_byte_for_byte_json_dumps(law: LawSpec) -> None:
    text = json_text(law)
    assert law.canonical_text() == text
    assert law.content_hash() == hashlib.sha256(text.encode()).hexdigest()[:32]


@settings(max_examples=300, deadline=None)
@given(law=laws())
def test___liveness___rows_code_and_reads_match_the_definitions(law: LawSpec) -> None:
    rows = backward_rows(law, list(range(law.n_outputs)))
    assert law.effective_rows() == rows
    assert law.effective_instructions() == [law.instructions[r] for r in rows]
    assert law.registers_read() == forward_reads(law)
    assert law.inputs_read() == [law.inputs[r] for r in sorted(forward_reads(law))]
    for e in range(law.n_outputs):
        assert law.effective_rows([e]) == backward_rows(law, [e])


@pytest.mark.parametrize(
    ("first", "second"),
    [([0.0], [-0.0]), ([-0.0], [0.0]), ([1.5, 0.0], [1.5, -0.0]), ([-0.0, 2.0], [0.0, 2.0])],
)
def test___signed_zero_constants___never_share_a_cached_text(first: list[float], second: list[float]) -> None:
    texts = set()
    for constants in (first, second, first):
        law = LawSpec(instructions=[(0, 2, 0, 1)], constants=constants, inputs=["s'1"])
        assert law.canonical_text() == json_text(law)
        texts.add(law.content_hash())
    assert len(texts) == 2


def test___fast_path_input_names___are_exactly_the_canonical_spellings() -> None:
    assert len(_CANONICAL_INPUTS) == 16 * 3 + 16 * 5 + 9
    for name in _CANONICAL_INPUTS:
        assert parse_input(name).name == name
    law = LawSpec(instructions=[], inputs=[" s'4", "sbar04", "shat4_04 ", "h07"])
    assert law.inputs_read() == [] and json_text(law) == law.canonical_text()


def test___finite_constants_whose_sum_overflows___are_accepted() -> None:
    law = LawSpec(instructions=[], constants=[1.7976931348623157e308, 1.7976931348623157e308], inputs=["h1"])
    assert law.constants[0] == law.constants[1]
    with pytest.raises(ValidationError, match=r"constants\[1\] = inf is not finite"):
        LawSpec(instructions=[], constants=[1.0, float("inf"), float("-inf")], inputs=["h1"])


def test___unknown_operator_after_known_ones___still_named() -> None:
    with pytest.raises(ValidationError, match=r"operators\[2\] = 'exp' is not an operator"):
        LawSpec(instructions=[], operators=["+", "-", "exp"], inputs=["h1"])
