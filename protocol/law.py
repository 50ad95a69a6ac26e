"""The law's data model: an LGP register program with its constants and input bindings.

Registers are ``[inputs (N_s) | outputs (N_b) | constants (N_c)]``; an instruction is
``[operand1, operand2, operator, destination]`` (0-based register indices, operator as an
index into ``operators``). See ARCHITECTURE.md, "One meaning for a law, everywhere".
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Mapping, Sequence
from functools import cached_property, lru_cache
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationInfo, field_validator, model_validator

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

DEFAULT_MAX_INSTRUCTIONS: int = 256
"""Upper bound used when the validating context names none (the loop sets its own)."""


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

    instructions: list[tuple[int, int, int, int]] = Field(
        description="N_i x 4 rows: operand1, operand2, operator index, destination (0-based)",
    )
    operators: list[str] = Field(default_factory=lambda: list(OPERATOR_NAMES))
    constants: list[float] = Field(default_factory=list, max_length=256)
    inputs: list[str] = Field(min_length=1, max_length=256)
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
        check_operator_names(value)
        return value

    @field_validator("constants")
    @classmethod
    def _finite_constants(cls, value: list[float]) -> list[float]:
        for position, c in enumerate(value):
            if not math.isfinite(c):
                raise ValueError(
                    f"constants[{position}] = {c!r} is not finite; constants must be finite numbers"
                )
        return value

    @field_validator("inputs")
    @classmethod
    def _known_inputs(cls, value: list[str]) -> list[str]:
        check_input_names(value)
        return value

    @field_validator("instructions")
    @classmethod
    def _length_within_limit(
        cls, value: list[tuple[int, int, int, int]], info: ValidationInfo
    ) -> list[tuple[int, int, int, int]]:
        limit = DEFAULT_MAX_INSTRUCTIONS
        if isinstance(info.context, dict):
            limit = int(info.context.get("max_instructions", limit))
        if len(value) > limit:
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
            return list(self._analysis[0])
        return _effective_rows(self, outputs)

    @cached_property
    def _analysis(self) -> tuple[tuple[int, ...], frozenset[int]]:
        """(effective rows for all outputs, input registers read), computed once per law."""
        rows = _effective_rows(self, range(self.n_outputs))
        written: set[int] = set()
        read: set[int] = set()
        arity = self._arity
        n_inputs = len(self.inputs)
        instructions = self.instructions
        for row in rows:
            op1, op2, op, dest = instructions[row]
            if op1 < n_inputs and op1 not in written:
                read.add(op1)
            if arity[op] == 2 and op2 < n_inputs and op2 not in written:
                read.add(op2)
            written.add(dest)
        return tuple(rows), frozenset(read)

    @cached_property
    def _arity(self) -> tuple[int, ...]:
        return tuple(OPERATOR_ARITY[name] for name in self.operators)

    def effective(self) -> LawSpec:
        """The same law with non-effective instructions removed (commands unchanged)."""
        rows = self.effective_rows()
        data = self.model_dump()
        data["instructions"] = [self.instructions[r] for r in rows]
        return LawSpec.model_validate(data)

    def canonical_program(self) -> list[tuple[int, int, str, int]]:
        """Effective instructions with operator names and the unused operand set to -1."""
        program: list[tuple[int, int, str, int]] = []
        for row in self._analysis[0]:
            op1, op2, op, dest = self.instructions[row]
            program.append((op1, op2 if self._arity[op] == 2 else -1, self.operators[op], dest))
        return program

    def content_hash(self) -> str:
        """Stable hash: effective code, constants' exact bits, inputs, outputs."""
        payload: dict[str, Any] = {
            "program": self.canonical_program(),
            "constants": [float(c).hex() for c in self.constants],
            "inputs": [_canonical_input(name) for name in self.inputs],
            "n_outputs": self.n_outputs,
        }
        text = json.dumps(payload, separators=(",", ":"), sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:32]

    def reads_only_harmonics(self) -> bool:
        """True when the effective law reads no sensor (a purely open-loop forcing)."""
        used = self.registers_read()
        return all(parse_input(self.inputs[r]).kind is InputKind.HARMONIC for r in used)

    def registers_read(self) -> set[int]:
        """Input registers whose initial (signal) value the effective law reads."""
        return set(self._analysis[1])

    def inputs_read(self) -> list[str]:
        """Names of the inputs the effective law reads, in register order."""
        return [self.inputs[r] for r in sorted(self.registers_read())]


def _effective_rows(law: LawSpec, outputs: Sequence[int]) -> list[int]:
    """Backward liveness over the program, starting from the wanted output registers."""
    needed = {len(law.inputs) + e for e in outputs}
    arity = law._arity
    instructions = law.instructions
    effective: list[int] = []
    for row in range(len(instructions) - 1, -1, -1):
        op1, op2, op, dest = instructions[row]
        if dest not in needed:
            continue
        effective.append(row)
        needed.discard(dest)
        needed.add(op1)
        if arity[op] == 2:
            needed.add(op2)
    effective.reverse()
    return effective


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
