"""Law compilation: validate, keep the effective instructions, pack into int32/float64 arrays.

Compiling is packing arrays only; the one tick kernel was JIT-compiled at start-up.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numpy.typing import NDArray

from protocol.inputs import InputBinding, InputKind, parse_input
from protocol.law import OPCODE, LawSpec
from rt_loop import layout as L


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
    """Pack ``spec``'s effective program; inputs the effective law never reads are not computed."""
    if spec.n_registers > L.MAX_REGISTERS:
        raise ValueError(f"law has {spec.n_registers} registers; the kernel holds at most {L.MAX_REGISTERS}")
    rows = spec.effective_rows()
    read = spec.registers_read()
    n_inputs = spec.n_inputs
    pairs: list[tuple[int, int]] = []
    bindings = np.full((n_inputs, 3), -1, dtype=np.int32)
    for register in read:
        binding = _binding(spec.inputs[register])
        bindings[register, 0] = int(binding.kind)
        bindings[register, 1] = binding.sensor
        if binding.kind is InputKind.MORLET:
            pair = (binding.sensor, binding.index)
            if pair not in pairs:
                pairs.append(pair)
            bindings[register, 2] = pairs.index(pair)
        else:
            bindings[register, 2] = binding.index
    program = np.empty((len(rows), 4), dtype=np.int32)
    for out_row, row in enumerate(rows):
        op1, op2, op, dest = spec.instructions[row]
        program[out_row] = (op1, op2, OPCODE[spec.operators[op]], dest)
    header = np.zeros(L.L_HEADER, dtype=np.int32)
    header[L.L_N_INSTRUCTIONS] = len(rows)
    header[L.L_N_INPUTS] = n_inputs
    header[L.L_N_OUTPUTS] = spec.n_outputs
    header[L.L_N_CONSTANTS] = len(spec.constants)
    header[L.L_N_PAIRS] = len(pairs)
    header[L.L_PROGRAM] = L.L_HEADER
    header[L.L_BINDINGS] = L.L_HEADER + program.size
    header[L.L_PAIRS] = L.L_HEADER + program.size + bindings.size
    pair_array = np.array(pairs, dtype=np.int32).reshape(-1, 2)
    law_i = np.concatenate([header, program.ravel(), bindings.ravel(), pair_array.ravel()])
    law_f = np.array(spec.constants, dtype=np.float64)
    if law_f.size == 0:
        law_f = np.zeros(1, dtype=np.float64)
    return CompiledLaw(
        law_i=np.ascontiguousarray(law_i, dtype=np.int32),
        law_f=law_f,
        law_hash=spec.content_hash(),
        n_outputs=spec.n_outputs,
        inputs_read=tuple(spec.inputs[r] for r in sorted(read)),
        n_effective=len(rows),
    )


OFF_SPEC = LawSpec(instructions=[], constants=[], inputs=["h1"], n_outputs=1)
"""The law whose output is always 0: what runs while valves must go (or stay) OFF."""

OFF_LAW: CompiledLaw = compile_law(OFF_SPEC)
