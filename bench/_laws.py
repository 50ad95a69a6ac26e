"""Deterministic benchmark laws: (a) 30 effective instructions on s'1..12, (b) SISO Morlet, (c) 4 outputs."""

from __future__ import annotations

import numpy as np

from protocol.law import OPERATOR_ARITY, OPERATOR_NAMES, LawSpec

FEEDBACK_INPUTS = [f"s'{i}" for i in range(1, 13)]
SISO_INPUTS = [f"shat4_{k}" for k in range(1, 6)] + ["sbar4", "s'4"]
CONSTANTS = [0.61, -0.27, 0.93, -0.48, 0.12, -0.85]


def _effective_law(seed: int, inputs: list[str], n_outputs: int, n_effective: int) -> LawSpec:
    """Build, from the last instruction backwards, a program whose every instruction is effective.

    Each destination is a register a later instruction (or an output) still needs; the
    operator mix is uniform over the paper's eight operators.
    """
    rng = np.random.default_rng(seed)
    n_inputs = len(inputs)
    n_writable = n_inputs + n_outputs
    n_registers = n_writable + len(CONSTANTS)
    while True:
        needed = {n_inputs + e for e in range(n_outputs)}
        rows: list[tuple[int, int, int, int]] = []
        while len(rows) < n_effective:
            writable_needed = sorted(r for r in needed if r < n_writable)
            if not writable_needed:
                break
            first = len(rows) < n_outputs
            dest = n_inputs + len(rows) if first else int(rng.choice(writable_needed))
            op = int(rng.integers(len(OPERATOR_NAMES)))
            op1 = int(rng.integers(n_writable)) if rng.random() < 0.8 else int(rng.integers(n_registers))
            op2 = int(rng.integers(n_registers))
            rows.append((op1, op2, op, dest))
            needed.discard(dest)
            needed.add(op1)
            if OPERATOR_ARITY[OPERATOR_NAMES[op]] == 2:
                needed.add(op2)
        rows.reverse()
        law = LawSpec(instructions=rows, constants=CONSTANTS, inputs=inputs, n_outputs=n_outputs)
        if len(rows) == n_effective and len(law.effective_rows()) == n_effective:
            return law


def law_a() -> LawSpec:
    """30 effective instructions reading s'1..s'12, single output."""
    return _effective_law(1, FEEDBACK_INPUTS, 1, 30)


def law_b() -> LawSpec:
    """The paper's SISO Morlet law H(tanh(s_hat_4,320Hz) - 0.13) on the 7 SISO inputs."""
    out = len(SISO_INPUTS)
    constant = out + 1
    return LawSpec(
        instructions=[(3, 0, 6, out), (out, constant, 1, out)],
        constants=[0.13],
        inputs=SISO_INPUTS,
    )


def law_c() -> LawSpec:
    """A 4-output law on s'1..s'12 with 40 effective instructions."""
    return _effective_law(3, FEEDBACK_INPUTS, 4, 40)
