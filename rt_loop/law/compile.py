"""Law compilation: validate, keep the effective instructions, pack into int32/float64 arrays.

Compiling is packing arrays only; the one tick kernel was JIT-compiled at start-up.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from functools import lru_cache
from itertools import chain

import numpy as np
from numpy.typing import NDArray

from protocol.inputs import InputBinding, InputKind, parse_input
from protocol.law import OPCODE, OPERATOR_ARITY, LawSpec
from rt_loop.law import layout as L


@lru_cache(maxsize=4096)
def _binding(name: str) -> InputBinding:
    return parse_input(name)


@dataclass(frozen=True)
class CompiledLaw:
    """A law packed for the kernel, with the facts the loop and the learner ask of it."""

    law_i: NDArray[np.int32]
    law_f: NDArray[np.float64]
    law_hash: str
    n_outputs: int
    inputs_read: tuple[str, ...]
    n_effective: int


def compile_law(spec: LawSpec) -> CompiledLaw:
    """Pack ``spec``'s effective program; inputs the effective law never reads are not computed.

    ``law_i`` is filled in one pass (``np.fromiter``): header, program rows (operator as
    kernel opcode), bindings (kind, sensor, filter/harmonic or pair index per input; -1
    where the effective law does not read it), Morlet (sensor, filter) pairs.
    """
    if spec.n_registers > L.MAX_REGISTERS:
        raise ValueError(f"law has {spec.n_registers} registers; the kernel holds at most {L.MAX_REGISTERS}")
    code = spec.effective_instructions()
    read = spec.registers_read()
    inputs = spec.inputs
    n_inputs = len(inputs)
    opcodes = _opcodes(tuple(spec.operators))
    program: Iterable[int]
    if opcodes is None:
        program = chain.from_iterable(code)
    else:
        program = [v for op1, op2, op, dest in code for v in (op1, op2, opcodes[op], dest)]
    bindings = [-1] * (3 * n_inputs)
    morlet: list[int] = []
    for register in read:
        binding = _binding(inputs[register])
        at = 3 * register
        bindings[at : at + 3] = (binding.kind, binding.sensor, binding.index)
        if binding.kind is InputKind.MORLET:
            morlet.append(register)
    pairs: list[tuple[int, int]] = []
    if len(morlet) > 1:
        morlet = [r for r in _pair_numbering_order(spec, code) if r in morlet]
    for register in morlet:
        binding = _binding(inputs[register])
        pair = (binding.sensor, binding.index)
        if pair not in pairs:
            pairs.append(pair)
        bindings[3 * register + 2] = pairs.index(pair)
    header = [0] * L.L_HEADER
    header[L.L_N_INSTRUCTIONS] = len(code)
    header[L.L_N_INPUTS] = n_inputs
    header[L.L_N_OUTPUTS] = spec.n_outputs
    header[L.L_N_CONSTANTS] = len(spec.constants)
    header[L.L_N_PAIRS] = len(pairs)
    header[L.L_PROGRAM] = L.L_HEADER
    header[L.L_BINDINGS] = L.L_HEADER + 4 * len(code)
    header[L.L_PAIRS] = L.L_HEADER + 4 * len(code) + len(bindings)
    size = L.L_HEADER + 4 * len(code) + len(bindings) + 2 * len(pairs)
    law_i = np.fromiter(chain(header, program, bindings, chain.from_iterable(pairs)), np.int32, size)
    law_f = np.array(spec.constants, dtype=np.float64) if spec.constants else np.zeros(1, dtype=np.float64)
    return CompiledLaw(
        law_i=law_i,
        law_f=law_f,
        law_hash=spec.content_hash(),
        n_outputs=spec.n_outputs,
        inputs_read=tuple([inputs[r] for r in sorted(read)]),
        n_effective=len(code),
    )


@lru_cache(maxsize=256)
def _opcodes(operators: tuple[str, ...]) -> tuple[int, ...] | None:
    """Kernel opcode of each operator index, or None when every index is its own opcode."""
    codes = tuple([OPCODE[name] for name in operators])
    return None if codes == tuple(range(len(codes))) else codes


def _pair_numbering_order(spec: LawSpec, code: list[tuple[int, int, int, int]]) -> set[int]:
    """The read registers in the order Morlet pairs have always been numbered in.

    That is the iteration order of a set filled in first-read order, frozen, then copied
    (what ``registers_read`` returned before the liveness fast path); kept so that a law
    reading several (sensor, filter) pairs packs to the same ``law_i`` as before.
    """
    arity = [OPERATOR_ARITY[name] for name in spec.operators]
    n_inputs = spec.n_inputs
    written: set[int] = set()
    read: set[int] = set()
    for op1, op2, op, dest in code:
        if op1 < n_inputs and op1 not in written:
            read.add(op1)
        if arity[op] == 2 and op2 < n_inputs and op2 not in written:
            read.add(op2)
        written.add(dest)
    return set(frozenset(read))


OFF_SPEC = LawSpec(instructions=[], constants=[], inputs=["h1"], n_outputs=1)
"""The law whose output is always 0: what runs while valves must go (or stay) OFF."""

OFF_LAW: CompiledLaw = compile_law(OFF_SPEC)
