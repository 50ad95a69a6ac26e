"""LawSpec: every kind of bad law is rejected with a message naming the field and the fix."""

from __future__ import annotations

import pytest
from pydantic import ValidationError

from protocol.inputs import InputKind, parse_input
from protocol.law import LawSpec

INPUTS = ["h5", "h8"]


def make(**changes: object) -> dict[str, object]:
    law: dict[str, object] = {
        "instructions": [(0, 1, 3, 2), (2, 3, 1, 2)],
        "constants": [0.622],
        "inputs": INPUTS,
    }
    law.update(changes)
    return law


@pytest.mark.parametrize(
    ("changes", "fragments"),
    [
        ({"instructions": [(0, 9, 3, 2)]}, ["instructions[0][1]", "register 9 is out of range", "use 0..3"]),
        (
            {"instructions": [(0, 1, 3, 3)]},
            ["instructions[0][3]", "constant register", "use an input or output"],
        ),
        ({"instructions": [(0, 1, 3, -1)]}, ["instructions[0][3]", "out of range"]),
        ({"instructions": [(0, 1, 8, 2)]}, ["instructions[0][2]", "operator index 8"]),
        ({"operators": ["+", "exp"]}, ["operators[1]", "'exp' is not an operator", "use one of"]),
        ({"constants": [float("nan")]}, ["constants[0]", "not finite"]),
        ({"constants": [float("inf")]}, ["constants[0]", "not finite"]),
        ({"inputs": ["h5", "p3"]}, ["inputs[1]", "unknown input 'p3'", "use s'i"]),
        ({"inputs": ["s'17"]}, ["unknown input", "sensor out of range"]),
        ({"inputs": ["shat4_6"]}, ["Morlet filter out of range"]),
        ({"inputs": ["h10"]}, ["harmonic out of range"]),
        ({"n_outputs": 2}, ["n_outputs"]),
        ({"bogus": 1}, ["bogus", "Extra inputs are not permitted"]),
    ],
)
def test___bad_law___rejected_with_field_and_fix(changes: dict[str, object], fragments: list[str]) -> None:
    with pytest.raises(ValidationError) as caught:
        LawSpec.model_validate(make(**changes))
    message = str(caught.value)
    for fragment in fragments:
        assert fragment in message, message


def test___too_many_instructions___rejected_against_the_configured_maximum() -> None:
    rows = [(0, 1, 0, 2)] * 31
    LawSpec.model_validate(make(instructions=rows))
    with pytest.raises(ValidationError, match="31 instructions exceed the configured maximum of 30"):
        LawSpec.model_validate(make(instructions=rows), context={"max_instructions": 30})


def test___input_names___parse_to_kinds_and_back() -> None:
    for name, kind in [
        ("s'4", InputKind.FLUCTUATION),
        ("sbar4", InputKind.MOVING_AVERAGE),
        ("s4", InputKind.RAW),
        ("shat4_4", InputKind.MORLET),
        ("h7", InputKind.HARMONIC),
    ]:
        binding = parse_input(name)
        assert binding.kind is kind
        assert binding.name == name


def test___effective_analysis___per_output_and_inputs_read() -> None:
    law = LawSpec(
        instructions=[(0, 0, 6, 3), (1, 1, 0, 4), (0, 2, 2, 0), (3, 3, 4, 3)],
        inputs=["s'1", "s'2", "s'3"],
        n_outputs=4,
    )
    assert law.effective_rows([0]) == [0, 3]
    assert law.effective_rows([1]) == [1]
    assert law.effective_rows() == [0, 1, 3]
    assert law.inputs_read() == ["s'1", "s'2"]
    harmonic = LawSpec(instructions=[(0, 1, 3, 2)], inputs=["h5", "h8"])
    assert harmonic.reads_only_harmonics()
    assert not law.reads_only_harmonics()
