"""Every kind of bad law keeps its exact error: pydantic's error list and the loop's message.

The expected texts were recorded from the validators before the decode fast path; clients
and the lead's documentation quote them, so a faster check must reproduce them exactly. Four
changed on purpose when the wire became strict (a string or a float is no register, a string
no constant, "4" no n_outputs): "string constant", "n_outputs string", "fractional register",
"string register".
"""

from __future__ import annotations

import hashlib
from typing import Any

import pytest
from pydantic import ValidationError

from protocol import codec
from protocol.errors import ProtocolError
from protocol.law import LawSpec

BASE: dict[str, Any] = {
    "instructions": [(0, 1, 3, 3), (3, 4, 1, 3), (2, 0, 6, 3)],
    "constants": [0.622, -1.5],
    "inputs": ["s'1", "h5", "shat4_4"],
}
"""3 inputs, 1 output (register 3), constants at registers 4 and 5."""

CASES: list[tuple[str, dict[str, Any]]] = [
    ("op1 out of range", {"instructions": [(0, 1, 3, 3), (6, 1, 0, 3)]}),
    ("op2 out of range", {"instructions": [(0, 17, 3, 3)]}),
    ("op1 negative", {"instructions": [(-1, 1, 3, 3)]}),
    ("dest constant", {"instructions": [(0, 1, 3, 5)]}),
    ("dest out of range", {"instructions": [(0, 1, 3, 9)]}),
    ("dest negative", {"instructions": [(0, 1, 3, -2)]}),
    ("operator index", {"instructions": [(0, 1, 8, 3)]}),
    ("operator index negative", {"instructions": [(0, 1, -1, 3)]}),
    ("operator index of a short list", {"operators": ["+", "tanh"], "instructions": [(0, 1, 2, 3)]}),
    ("two bad rows", {"instructions": [(0, 1, 3, 3), (0, 1, 3, 4), (9, 9, 9, 9)]}),
    ("every field bad", {"instructions": [(9, 9, 9, 9)]}),
    ("unknown operator", {"operators": ["+", "exp"]}),
    ("empty operators", {"operators": []}),
    ("operator not a string", {"operators": ["+", 3]}),
    ("nan constant", {"constants": [0.5, float("nan")]}),
    ("inf constant", {"constants": [float("-inf")]}),
    ("string constant", {"constants": ["abc"]}),
    ("too many constants", {"constants": [0.5] * 257}),
    ("unknown input", {"inputs": ["s'1", "p3"]}),
    ("sensor out of range", {"inputs": ["s'17"]}),
    ("morlet out of range", {"inputs": ["shat4_6"]}),
    ("harmonic out of range", {"inputs": ["h10"]}),
    ("empty inputs", {"inputs": []}),
    ("too many inputs", {"inputs": ["h1"] * 257}),
    ("input not a string", {"inputs": [4]}),
    ("n_outputs 2", {"n_outputs": 2}),
    ("n_outputs string", {"n_outputs": "4"}),
    ("extra key", {"bogus": 1}),
    ("row of three", {"instructions": [(0, 1, 3)]}),
    ("row of five", {"instructions": [(0, 1, 3, 3, 3)]}),
    ("fractional register", {"instructions": [(0, 1.5, 3, 3)]}),
    ("string register", {"instructions": [(0, "a", 3, 3)]}),
    ("null register", {"instructions": [(0, None, 3, 3)]}),
    ("row not a list", {"instructions": [7]}),
    ("instructions not a list", {"instructions": "none"}),
    ("too long for the loop", {"instructions": [(0, 1, 0, 3)] * 31}),
    ("too long and out of range", {"instructions": [(0, 1, 0, 3)] * 30 + [(9, 1, 0, 3)]}),
    ("bad operator and bad register", {"operators": ["exp"], "instructions": [(9, 1, 0, 3)]}),
    ("nan constant and bad input", {"constants": [float("nan")], "inputs": ["q1"]}),
    ("four bad fields", {"constants": [float("nan")], "inputs": ["q1"], "operators": [], "n_outputs": 3}),
    ("bad register with four outputs", {"n_outputs": 4, "instructions": [(0, 1, 3, 7), (0, 1, 3, 8)]}),
]

MISSING: list[tuple[str, str]] = [("missing instructions", "instructions"), ("missing inputs", "inputs")]


def _law(name: str) -> Any:
    for case, changes in CASES:
        if case == name:
            return {**BASE, **changes}
    for case, key in MISSING:
        if case == name:
            return {k: v for k, v in BASE.items() if k != key}
    return {"law not a map": ["s'1"], "law a string": "x = s'1"}[name]


NAMES = [name for name, _ in CASES] + [name for name, _ in MISSING] + ["law not a map", "law a string"]


def _errors_digest(exc: ValidationError) -> str:
    errors = [
        (e["type"], e["loc"], e["msg"], repr(e.get("input")), repr(e.get("ctx")))
        for e in exc.errors(include_url=False)
    ]
    return hashlib.sha256(repr(errors).encode()).hexdigest()[:16]


EXPECTED: dict[str, tuple[str, str, str]] = {
    "op1 out of range": (
        "invalid_law",
        (
            "law: Value error, instructions[1][0]: register 6 is out of range; use 0..5 (3 "
            "inputs, 1 outputs, 2 constants)"
        ),
        "9e68c59b41233fff",
    ),
    "op2 out of range": (
        "invalid_law",
        (
            "law: Value error, instructions[0][1]: register 17 is out of range; use 0..5 (3 "
            "inputs, 1 outputs, 2 constants)"
        ),
        "d59f518bb2c34fa0",
    ),
    "op1 negative": (
        "invalid_law",
        (
            "law: Value error, instructions[0][0]: register -1 is out of range; use 0..5 (3 "
            "inputs, 1 outputs, 2 constants)"
        ),
        "0f130abd50e9dda7",
    ),
    "dest constant": (
        "invalid_law",
        (
            "law: Value error, instructions[0][3]: destination 5 is a constant register "
            "(constants are write-protected, registers 4..5); use an input or output register 0..3"
        ),
        "84c31f68c1c1c5eb",
    ),
    "dest out of range": (
        "invalid_law",
        (
            "law: Value error, instructions[0][3]: destination 9 is out of range; use an input or "
            "output register 0..3"
        ),
        "60a13defa8ace4d5",
    ),
    "dest negative": (
        "invalid_law",
        (
            "law: Value error, instructions[0][3]: destination -2 is out of range; use an input "
            "or output register 0..3"
        ),
        "1664929cf93f7692",
    ),
    "operator index": (
        "invalid_law",
        (
            "law: Value error, instructions[0][2]: operator index 8 is out of range; use 0..7 "
            "(operators = ['+', '-', '*', '/', 'sin', 'cos', 'tanh', 'log10'])"
        ),
        "1c95dfc7d90314e7",
    ),
    "operator index negative": (
        "invalid_law",
        (
            "law: Value error, instructions[0][2]: operator index -1 is out of range; use 0..7 "
            "(operators = ['+', '-', '*', '/', 'sin', 'cos', 'tanh', 'log10'])"
        ),
        "ec51ed2da782cc87",
    ),
    "operator index of a short list": (
        "invalid_law",
        (
            "law: Value error, instructions[0][2]: operator index 2 is out of range; use 0..1 "
            "(operators = ['+', 'tanh'])"
        ),
        "eb6a53661d9a1dba",
    ),
    "two bad rows": (
        "invalid_law",
        (
            "law: Value error, instructions[1][3]: destination 4 is a constant register "
            "(constants are write-protected, registers 4..5); use an input or output register 0..3"
        ),
        "3ec44dcef0f07a57",
    ),
    "every field bad": (
        "invalid_law",
        (
            "law: Value error, instructions[0][2]: operator index 9 is out of range; use 0..7 "
            "(operators = ['+', '-', '*', '/', 'sin', 'cos', 'tanh', 'log10'])"
        ),
        "7a70cd2c6017f204",
    ),
    "unknown operator": (
        "invalid_law",
        (
            "law.operators: Value error, operators[1] = 'exp' is not an operator; use one of +, "
            "-, *, /, sin, cos, tanh, log10"
        ),
        "ede55c7587258db4",
    ),
    "empty operators": (
        "invalid_law",
        (
            "law.operators: Value error, operators is empty; list at least one of +, -, *, /, "
            "sin, cos, tanh, log10"
        ),
        "8a91a80553201b65",
    ),
    "operator not a string": (
        "invalid_law",
        ("law.operators.1: Input should be a valid string"),
        "0d861ac1bdcf6b03",
    ),
    "nan constant": (
        "invalid_law",
        ("law.constants: Value error, constants[1] = nan is not finite; constants must be finite numbers"),
        "dcc38b7a873375a2",
    ),
    "inf constant": (
        "invalid_law",
        ("law.constants: Value error, constants[0] = -inf is not finite; constants must be finite numbers"),
        "68bd68b98fe1eda7",
    ),
    "string constant": (
        "invalid_law",
        ("law.constants.0: Input should be a valid number"),
        "c2655d03f1bef619",
    ),
    "too many constants": (
        "invalid_law",
        ("law.constants: List should have at most 256 items after validation, not 257"),
        "cb9882a1d24661a8",
    ),
    "unknown input": (
        "invalid_law",
        (
            "law.inputs: Value error, inputs[1]: unknown input 'p3': use s'i, sbari, si or "
            "shati_k with sensor i in 1..16 and Morlet filter k in 1..5, or hj with j in 1..9"
        ),
        "ac8250a787d61cbc",
    ),
    "sensor out of range": (
        "invalid_law",
        (
            'law.inputs: Value error, inputs[0]: unknown input "s\'17": sensor out of range; use '
            "s'i, sbari, si or shati_k with sensor i in 1..16 and Morlet filter k in 1..5, or hj "
            "with j in 1..9"
        ),
        "1c778bd46a8e73cf",
    ),
    "morlet out of range": (
        "invalid_law",
        (
            "law.inputs: Value error, inputs[0]: unknown input 'shat4_6': Morlet filter out of "
            "range; use s'i, sbari, si or shati_k with sensor i in 1..16 and Morlet filter k in "
            "1..5, or hj with j in 1..9"
        ),
        "9db510d76c21eb00",
    ),
    "harmonic out of range": (
        "invalid_law",
        (
            "law.inputs: Value error, inputs[0]: unknown input 'h10': harmonic out of range; use "
            "s'i, sbari, si or shati_k with sensor i in 1..16 and Morlet filter k in 1..5, or hj "
            "with j in 1..9"
        ),
        "c25856736b707e93",
    ),
    "empty inputs": (
        "invalid_law",
        ("law.inputs: List should have at least 1 item after validation, not 0"),
        "d867065753c7ca04",
    ),
    "too many inputs": (
        "invalid_law",
        ("law.inputs: List should have at most 256 items after validation, not 257"),
        "b3cf5c2ddaf1d6bd",
    ),
    "input not a string": (
        "invalid_law",
        ("law.inputs.0: Input should be a valid string"),
        "cd3af448628cf6c1",
    ),
    "n_outputs 2": (
        "invalid_law",
        ("law.n_outputs: Input should be 1 or 4"),
        "4ea090db684d1257",
    ),
    "n_outputs string": (
        "invalid_law",
        ("law.n_outputs: Value error, n_outputs must be 1 or 4 (an integer); got '4'"),
        "6fefe364eb9a2ba3",
    ),
    "extra key": (
        "invalid_law",
        ("law.bogus: Extra inputs are not permitted"),
        "505536da366a2308",
    ),
    "row of three": (
        "invalid_law",
        ("law.instructions.0.3: Field required"),
        "7f7cbb1cf526978d",
    ),
    "row of five": (
        "invalid_law",
        ("law.instructions.0: Tuple should have at most 4 items after validation, not 5"),
        "1b28805876dec766",
    ),
    "fractional register": (
        "invalid_law",
        ("law.instructions.0.1: Input should be a valid integer"),
        "9c027893c339a2a8",
    ),
    "string register": (
        "invalid_law",
        ("law.instructions.0.1: Input should be a valid integer"),
        "684d092b601b1d23",
    ),
    "null register": (
        "invalid_law",
        ("law.instructions.0.1: Input should be a valid integer"),
        "554cfd7445c0115b",
    ),
    "row not a list": (
        "invalid_law",
        ("law.instructions.0: Input should be a valid tuple"),
        "f55196c6b5abe6f2",
    ),
    "instructions not a list": (
        "invalid_law",
        ("law.instructions: Input should be a valid list"),
        "367f20b3325201f5",
    ),
    "too long for the loop": (
        "invalid_law",
        (
            "law.instructions: Value error, 31 instructions exceed the configured maximum of 30; "
            "shorten the program (remove non-effective instructions) or raise max_instructions"
        ),
        "5a65a9c3125458fb",
    ),
    "too long and out of range": (
        "invalid_law",
        (
            "law.instructions: Value error, 31 instructions exceed the configured maximum of 30; "
            "shorten the program (remove non-effective instructions) or raise max_instructions"
        ),
        "53c3aff7668180bb",
    ),
    "bad operator and bad register": (
        "invalid_law",
        (
            "law.operators: Value error, operators[0] = 'exp' is not an operator; use one of +, "
            "-, *, /, sin, cos, tanh, log10"
        ),
        "67564e0cd5943ba8",
    ),
    "nan constant and bad input": (
        "invalid_law",
        (
            "law.constants: Value error, constants[0] = nan is not finite; constants must be "
            "finite numbers; law.inputs: Value error, inputs[0]: unknown input 'q1': use s'i, "
            "sbari, si or shati_k with sensor i in 1..16 and Morlet filter k in 1..5, or hj with "
            "j in 1..9"
        ),
        "5ffe6e2f9b4d9c17",
    ),
    "four bad fields": (
        "invalid_law",
        (
            "law.operators: Value error, operators is empty; list at least one of +, -, *, /, "
            "sin, cos, tanh, log10; law.constants: Value error, constants[0] = nan is not finite; "
            "constants must be finite numbers; law.inputs: Value error, inputs[0]: unknown input "
            "'q1': use s'i, sbari, si or shati_k with sensor i in 1..16 and Morlet filter k in "
            "1..5, or hj with j in 1..9; and 1 more"
        ),
        "1c962b262b1c04cc",
    ),
    "bad register with four outputs": (
        "invalid_law",
        (
            "law: Value error, instructions[0][3]: destination 7 is a constant register "
            "(constants are write-protected, registers 7..8); use an input or output register 0..6"
        ),
        "abd88d4c0910ae8a",
    ),
    "missing instructions": (
        "invalid_law",
        ("law.instructions: Field required"),
        "473dbc8291263d78",
    ),
    "missing inputs": (
        "invalid_law",
        ("law.inputs: Field required"),
        "57ac35235a06b96a",
    ),
    "law not a map": (
        "invalid_law",
        ("law: Input should be a valid dictionary or instance of LawSpec"),
        "",
    ),
    "law a string": (
        "invalid_law",
        ("law: Input should be a valid dictionary or instance of LawSpec"),
        "",
    ),
}


@pytest.mark.parametrize("name", NAMES)
def test___bad_law___same_errors_and_message_as_recorded(name: str) -> None:
    law = _law(name)
    code, message, digest = EXPECTED[name]
    with pytest.raises(ProtocolError) as caught:
        codec.decode_request(
            codec.encode_map({"v": 1, "type": "evaluate", "id": 5, "eval_id": "e", "law": law}),
            max_instructions=30,
        )
    assert (caught.value.code.value, caught.value.message, caught.value.request_id) == (code, message, 5)
    if isinstance(law, dict):
        with pytest.raises(ValidationError) as invalid:
            LawSpec.model_validate(law, context={"max_instructions": 30})
        assert _errors_digest(invalid.value) == digest


def test___base_law___is_valid() -> None:
    assert LawSpec.model_validate(BASE).effective_rows() == [2]
