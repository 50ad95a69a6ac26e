"""The law's data model: an LGP register program with its constants and input bindings.

Registers are ``[inputs (N_s) | outputs (N_b) | constants (N_c)]``; an instruction is
``[operand1, operand2, operator, destination]`` (0-based register indices, operator as an
index into ``operators``). See ARCHITECTURE.md, "One meaning for a law, everywhere".
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Mapping, Sequence
from functools import cached_property, lru_cache
from typing import Annotated, Any, Literal, NamedTuple

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    StrictInt,
    StrictStr,
    ValidationInfo,
    field_validator,
    model_validator,
)
from pydantic import Strict as _Strict

from protocol.constants import HARMONIC_FREQUENCIES_HZ, MORLET_CENTRE_FREQUENCIES_HZ, N_SENSORS
from protocol.inputs import INPUT_SYNTAX_HELP, InputKind, parse_input

OPERATOR_NAMES: tuple[str, ...] = ("+", "-", "*", "/", "sin", "cos", "tanh", "log10")
"""Every operator the kernel knows; the position is the kernel's opcode."""

OPERATOR_ARITY: dict[str, int] = {
    "+": 2,
    "-": 2,
    "*": 2,
    "/": 2,
    "sin": 1,
    "cos": 1,
    "tanh": 1,
    "log10": 1,
}
OPCODE: dict[str, int] = {name: code for code, name in enumerate(OPERATOR_NAMES)}
_KNOWN_OPERATORS: frozenset[str] = frozenset(OPERATOR_NAMES)
_CANONICAL_INPUTS: frozenset[str] = frozenset(
    [f"{kind}{s}" for kind in ("s'", "sbar", "s") for s in range(1, N_SENSORS + 1)]
    + [
        f"shat{s}_{k}"
        for s in range(1, N_SENSORS + 1)
        for k in range(1, len(MORLET_CENTRE_FREQUENCIES_HZ) + 1)
    ]
    + [f"h{j}" for j in range(1, len(HARMONIC_FREQUENCIES_HZ) + 1)]
)
"""Every canonical input spelling: the validators' fast path (other spellings take the parser)."""

DEFAULT_MAX_INSTRUCTIONS: int = 256
"""Upper bound used when the validating context names none (the loop sets its own)."""

Row = tuple[StrictInt, StrictInt, StrictInt, StrictInt]
"""[operand1, operand2, operator, destination]: integers only (no bool, float or string)."""
StrictFloat = Annotated[float, _Strict()]
"""A float or an integer, never a bool or a string."""


def check_operator_names(names: Sequence[str]) -> None:
    """Raise ValueError naming the first unknown operator (or an empty list) and what to use."""
    for position, name in enumerate(names):
        if name not in OPERATOR_ARITY:
            raise ValueError(
                f"operators[{position}] = {name!r} is not an operator; use one of {', '.join(OPERATOR_NAMES)}"
            )
    if not names:
        raise ValueError(f"operators is empty; list at least one of {', '.join(OPERATOR_NAMES)}")


def check_input_names(names: Sequence[str]) -> None:
    """Raise ValueError naming the first unknown input and the accepted spellings."""
    for position, name in enumerate(names):
        try:
            parse_input(name)
        except ValueError as exc:
            raise ValueError(f"inputs[{position}]: {exc}") from None


class LawSpec(BaseModel):
    """A self-contained control law as it travels on the wire and sits in the store.

    Validate with ``LawSpec.model_validate(data, context={"max_instructions": n})`` to
    enforce a configured maximum program length.
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    instructions: list[Row] = Field(
        description="N_i x 4 rows: operand1, operand2, operator index, destination (0-based)",
    )
    operators: list[StrictStr] = Field(default_factory=lambda: list(OPERATOR_NAMES))
    constants: list[StrictFloat] = Field(default_factory=list, max_length=256)
    inputs: list[StrictStr] = Field(min_length=1, max_length=256)
    n_outputs: Literal[1, 4] = 1

    @property
    def n_inputs(self) -> int:
        """N_s, the number of input registers."""
        return len(self.inputs)

    @property
    def n_registers(self) -> int:
        """N_r = N_s + N_b + N_c."""
        return len(self.inputs) + self.n_outputs + len(self.constants)

    @property
    def output_registers(self) -> range:
        """Register indices of the outputs (line e follows output e)."""
        return range(len(self.inputs), len(self.inputs) + self.n_outputs)

    @property
    def first_constant_register(self) -> int:
        """Index of the first (write-protected) constant register."""
        return len(self.inputs) + self.n_outputs

    @field_validator("operators")
    @classmethod
    def _known_operators(cls, value: list[str]) -> list[str]:
        if not value or not _KNOWN_OPERATORS.issuperset(value):
            check_operator_names(value)
        return value

    @field_validator("constants")
    @classmethod
    def _finite_constants(cls, value: list[float]) -> list[float]:
        total = sum(value)
        if total - total == 0.0:  # a NaN or infinity anywhere makes the sum non-finite
            return value
        for position, c in enumerate(value):
            if not math.isfinite(c):
                raise ValueError(
                    f"constants[{position}] = {c!r} is not finite; constants must be finite numbers"
                )
        return value

    @field_validator("inputs")
    @classmethod
    def _known_inputs(cls, value: list[str]) -> list[str]:
        if not _CANONICAL_INPUTS.issuperset(value):
            check_input_names(value)
        return value

    @field_validator("n_outputs", mode="before")
    @classmethod
    def _integer_outputs(cls, value: Any) -> Any:
        if type(value) is not int:
            raise ValueError(f"n_outputs must be 1 or 4 (an integer); got {value!r:.20}")
        return value

    @field_validator("instructions", mode="before")
    @classmethod
    def _length_within_limit(cls, value: Any, info: ValidationInfo) -> Any:
        """Checked before any row is validated, so an oversized program is refused at once."""
        limit = DEFAULT_MAX_INSTRUCTIONS
        if isinstance(info.context, dict):
            limit = int(info.context.get("max_instructions", limit))
        if isinstance(value, list | tuple) and len(value) > limit:
            raise ValueError(
                f"{len(value)} instructions exceed the configured maximum of {limit}; "
                "shorten the program (remove non-effective instructions) or raise max_instructions"
            )
        return value

    @model_validator(mode="after")
    def _registers_in_range(self) -> LawSpec:
        n_operators = len(self.operators)
        n_registers = self.n_registers
        first_constant = self.first_constant_register
        for row, (op1, op2, op, dest) in enumerate(self.instructions):
            if not (
                0 <= op < n_operators
                and 0 <= op1 < n_registers
                and 0 <= op2 < n_registers
                and 0 <= dest < first_constant
            ):
                raise ValueError(self._row_error(row))
        return self

    def _row_error(self, row: int) -> str:
        """The message for the first out-of-range field of instruction ``row``."""
        op1, op2, op, dest = self.instructions[row]
        n_registers = self.n_registers
        first_constant = self.first_constant_register
        if not 0 <= op < len(self.operators):
            return (
                f"instructions[{row}][2]: operator index {op} is out of range; "
                f"use 0..{len(self.operators) - 1} (operators = {self.operators})"
            )
        for column, register in ((0, op1), (1, op2)):
            if not 0 <= register < n_registers:
                return (
                    f"instructions[{row}][{column}]: register {register} is out of range; "
                    f"use 0..{n_registers - 1} ({self.n_inputs} inputs, {self.n_outputs} "
                    f"outputs, {len(self.constants)} constants)"
                )
        if first_constant <= dest < n_registers:
            return (
                f"instructions[{row}][3]: destination {dest} is a constant register "
                f"(constants are write-protected, registers {first_constant}.."
                f"{n_registers - 1}); use an input or output register 0..{first_constant - 1}"
            )
        return (
            f"instructions[{row}][3]: destination {dest} is out of range; "
            f"use an input or output register 0..{first_constant - 1}"
        )

    def model_copy(self, *, update: Mapping[str, Any] | None = None, deep: bool = False) -> LawSpec:
        """A validated copy (never carries over cached analysis of the original program)."""
        data = self.model_dump()
        data.update(update or {})
        return LawSpec.model_validate(data)

    def operator_name(self, row: int) -> str:
        """Name of the operator of instruction ``row``."""
        return self.operators[self.instructions[row][2]]

    def effective_rows(self, outputs: Sequence[int] | None = None) -> list[int]:
        """Indices of instructions that affect the given outputs (0-based; default all)."""
        if outputs is None:
            return list(self._analysis.rows)
        return _liveness(self, outputs).rows

    def effective_instructions(self) -> list[tuple[int, int, int, int]]:
        """The instructions that affect some output, in program order (``effective_rows`` of them)."""
        return list(self._analysis.code)

    @cached_property
    def _analysis(self) -> _Analysis:
        """Effective rows and code for all outputs and the input registers read, once per law."""
        return _liveness(self, range(self.n_outputs))

    @cached_property
    def _arity(self) -> tuple[int, ...]:
        return _operator_arity(tuple(self.operators))

    def effective(self) -> LawSpec:
        """The same law with non-effective instructions removed (commands unchanged)."""
        rows = self.effective_rows()
        data = self.model_dump()
        data["instructions"] = [self.instructions[r] for r in rows]
        return LawSpec.model_validate(data)

    def canonical_program(self) -> list[tuple[int, int, str, int]]:
        """Effective instructions with operator names and the unused operand set to -1."""
        arity = self._arity
        names = self.operators
        return [
            (op1, op2 if arity[op] == 2 else -1, names[op], dest)
            for op1, op2, op, dest in self._analysis.code
        ]

    def content_hash(self) -> str:
        """Stable hash: effective code, constants' exact bits, inputs, outputs."""
        return self._content_hash

    @cached_property
    def _content_hash(self) -> str:
        return hashlib.sha256(self.canonical_text().encode()).hexdigest()[:32]

    def canonical_text(self) -> str:
        """The hashed text: ``json.dumps`` of {program, constants, inputs, n_outputs}, sorted, compact.

        Written out directly, byte for byte what ``json.dumps(..., separators=(",", ":"),
        sort_keys=True)`` gives: every string in it (operator names, canonical input names,
        ``float.hex`` of finite constants) is plain ASCII without quotes or backslashes.
        """
        number = _NUMBER_TEXT
        arity = self._arity
        middle = _operator_text(tuple(self.operators))
        rows: list[str] = []
        for op1, op2, op, dest in self._analysis.code:
            if arity[op] == 2:
                rows.append(f"[{number[op1]},{number[op2]}{middle[op]}{number[dest]}]")
            else:
                rows.append(f"[{number[op1]}{middle[op]}{number[dest]}]")
        program = ",".join(rows)
        if 0.0 in self.constants:  # -0.0 == 0.0: a cache keyed by value would mix them up
            constants = _constants_text_uncached(self.constants)
        else:
            constants = _constants_text(tuple(self.constants))
        inputs = _inputs_text(tuple(self.inputs))
        return (
            f'{{"constants":[{constants}],"inputs":[{inputs}],'
            f'"n_outputs":{self.n_outputs},"program":[{program}]}}'
        )

    def reads_only_harmonics(self) -> bool:
        """True when the effective law reads no sensor (a purely open-loop forcing)."""
        used = self.registers_read()
        return all(parse_input(self.inputs[r]).kind is InputKind.HARMONIC for r in used)

    def registers_read(self) -> set[int]:
        """Input registers whose initial (signal) value the effective law reads."""
        return set(self._analysis.read)

    def inputs_read(self) -> list[str]:
        """Names of the inputs the effective law reads, in register order."""
        return [self.inputs[r] for r in sorted(self.registers_read())]


class _Analysis(NamedTuple):
    rows: list[int]
    code: list[tuple[int, int, int, int]]
    read: frozenset[int]


def _liveness(law: LawSpec, outputs: Sequence[int]) -> _Analysis:
    """Backward liveness over the program, starting from the wanted output registers.

    The registers still needed before the first instruction are exactly those some
    effective instruction reads before any instruction writes them: the inputs read.
    """
    n_inputs = len(law.inputs)
    needed = {n_inputs + e for e in outputs}
    arity = law._arity
    instructions = law.instructions
    rows: list[int] = []
    code: list[tuple[int, int, int, int]] = []
    for row in range(len(instructions) - 1, -1, -1):
        instruction = instructions[row]
        if instruction[3] in needed:
            op1, op2, op, dest = instruction
            rows.append(row)
            code.append(instruction)
            needed.remove(dest)
            needed.add(op1)
            if arity[op] == 2:
                needed.add(op2)
    rows.reverse()
    code.reverse()
    return _Analysis(rows, code, frozenset([r for r in needed if r < n_inputs]))


_NUMBER_TEXT: tuple[str, ...] = tuple(str(r) for r in range(1024))
"""Decimal text of every register index a valid law can hold (at most 256 + 4 + 256)."""


@lru_cache(maxsize=256)
def _operator_arity(operators: tuple[str, ...]) -> tuple[int, ...]:
    return tuple([OPERATOR_ARITY[name] for name in operators])


@lru_cache(maxsize=256)
def _operator_text(operators: tuple[str, ...]) -> tuple[str, ...]:
    """What follows operand 1 (unary) or operand 2 (binary) in a hashed instruction, by index."""
    return tuple([f',"{name}",' if OPERATOR_ARITY[name] == 2 else f',-1,"{name}",' for name in operators])


def _constants_text_uncached(constants: Sequence[float]) -> str:
    return ",".join([f'"{float(c).hex()}"' for c in constants])


@lru_cache(maxsize=256)
def _constants_text(constants: tuple[float, ...]) -> str:
    """The constants' part of the hashed text (keyed by value: only for tuples without zeros)."""
    return _constants_text_uncached(constants)


@lru_cache(maxsize=256)
def _inputs_text(inputs: tuple[str, ...]) -> str:
    return ",".join([f'"{_canonical_input(name)}"' for name in inputs])


@lru_cache(maxsize=4096)
def _canonical_input(name: str) -> str:
    return parse_input(name).name


__all__ = [
    "DEFAULT_MAX_INSTRUCTIONS",
    "INPUT_SYNTAX_HELP",
    "OPCODE",
    "OPERATOR_ARITY",
    "OPERATOR_NAMES",
    "LawSpec",
    "check_input_names",
    "check_operator_names",
]
