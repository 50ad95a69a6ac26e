"""compile_law against the straightforward numpy packer it replaced, on random laws.

The reference below is the packing as first written: the read set filled forward in
first-read order (whose iteration order numbers the Morlet pairs), arrays filled row by
row and concatenated, the hash through ``json.dumps``.
"""

from __future__ import annotations

import hashlib
import json

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from protocol.inputs import InputKind, parse_input
from protocol.law import OPCODE, OPERATOR_ARITY, LawSpec
from rt_loop.law import layout as L
from rt_loop.law.compile import CompiledLaw, _pair_numbering_order, compile_law
from tests.law_strategies import law_specs

POOL = (
    [f"s'{i}" for i in range(1, 17)]
    + [f"sbar{i}" for i in (1, 5, 16)]
    + [f"s{i}" for i in (2, 9)]
    + [f"shat{i}_{k}" for i in range(1, 17) for k in range(1, 6)]
    + [f"h{j}" for j in range(1, 10)]
)


def laws() -> st.SearchStrategy[LawSpec]:
    """Random laws, Morlet inputs over-represented so several (sensor, filter) pairs are read."""
    inputs = st.lists(st.sampled_from(POOL), min_size=1, max_size=16)
    return law_specs(inputs, st.floats(-3, 3, allow_nan=False), max_constants=5, max_rows=50)


def reference_read(spec: LawSpec, rows: list[int]) -> set[int]:
    """The read registers as a set filled forward, frozen and copied (its iteration order matters)."""
    written: set[int] = set()
    read: set[int] = set()
    for row in rows:
        op1, op2, op, dest = spec.instructions[row]
        binary = OPERATOR_ARITY[spec.operators[op]] == 2
        if op1 < spec.n_inputs and op1 not in written:
            read.add(op1)
        if binary and op2 < spec.n_inputs and op2 not in written:
            read.add(op2)
        written.add(dest)
    return set(frozenset(read))


def reference_compile(spec: LawSpec) -> CompiledLaw:
    """The original packer, kept as the definition of law_i / law_f / law_hash."""
    rows = spec.effective_rows()
    read = reference_read(spec, rows)
    pairs: list[tuple[int, int]] = []
    bindings = np.full((spec.n_inputs, 3), -1, dtype=np.int32)
    for register in read:
        binding = parse_input(spec.inputs[register])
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
    header[L.L_N_INPUTS] = spec.n_inputs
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
    payload = {
        "program": spec.canonical_program(),
        "constants": [float(c).hex() for c in spec.constants],
        "inputs": [parse_input(name).name for name in spec.inputs],
        "n_outputs": spec.n_outputs,
    }
    text = json.dumps(payload, separators=(",", ":"), sort_keys=True)
    return CompiledLaw(
        law_i=np.ascontiguousarray(law_i, dtype=np.int32),
        law_f=law_f,
        law_hash=hashlib.sha256(text.encode()).hexdigest()[:32],
        n_outputs=spec.n_outputs,
        inputs_read=tuple(spec.inputs[r] for r in sorted(read)),
        n_effective=len(rows),
    )


def assert_same(got: CompiledLaw, expected: CompiledLaw) -> None:
    for array, want in ((got.law_i, expected.law_i), (got.law_f, expected.law_f)):
        assert array.dtype == want.dtype and array.shape == want.shape and array.flags.c_contiguous
        assert array.tobytes() == want.tobytes()
    assert (got.law_hash, got.n_outputs, got.inputs_read, got.n_effective) == (
        expected.law_hash,
        expected.n_outputs,
        expected.inputs_read,
        expected.n_effective,
    )


@settings(max_examples=400, deadline=None)
@given(spec=laws())
def test___random_law___packs_exactly_like_the_reference(spec: LawSpec) -> None:
    assert_same(compile_law(spec), reference_compile(spec))


@settings(max_examples=200, deadline=None)
@given(spec=laws())
def test___pair_numbering_order___is_the_read_set_in_its_original_iteration_order(spec: LawSpec) -> None:
    order = _pair_numbering_order(spec, spec.effective_instructions())
    expected = reference_read(spec, spec.effective_rows())
    assert order == spec.registers_read() == expected
    assert list(order) == list(expected)


def test___several_morlet_pairs___numbered_in_set_order_not_register_order() -> None:
    # Registers 3 and 9 read shat pairs; a set of {3, 9} iterates 9 first (9 % 8 == 1).
    inputs = ["s'1", "s'2", "s'3", "shat2_1", "s'4", "s'5", "s'6", "s'7", "s'8", "shat5_3"]
    out = len(inputs)
    spec = LawSpec(instructions=[(3, 9, 0, out)], inputs=inputs)
    law = compile_law(spec)
    pairs_at = int(law.law_i[L.L_PAIRS])
    assert law.law_i[L.L_N_PAIRS] == 2
    assert law.law_i[pairs_at : pairs_at + 4].tolist() == [4, 2, 1, 0]
    assert_same(law, reference_compile(spec))
