"""Which inputs the evolution picks: shares and costs of a hand-made population (effective inputs only)."""

from __future__ import annotations

import pytest

from learner.report.inputs import costs_by_input, effective_inputs, input_shares
from protocol.law import OPCODE, LawSpec

INPUTS = ["s'1", "s'2", "s'3", "s'4"]
ADD, SUB, MUL = OPCODE["+"], OPCODE["-"], OPCODE["*"]
# Registers: s'1..s'4 = 0..3, b1 = 4, constant = 5.


def law(*rows: tuple[int, int, int, int]) -> LawSpec:
    return LawSpec(instructions=list(rows), inputs=INPUTS, constants=[0.1])


READS_1 = law((0, 5, SUB, 4))
READS_2_AND_4 = law((1, 3, MUL, 4))
READS_4_DEAD_3 = law((2, 2, ADD, 2), (3, 5, SUB, 4))  # the s'3 row writes a register nobody reads
READS_3_VIA_REGISTER = law((2, 2, ADD, 0), (0, 5, SUB, 4))  # s'1's register overwritten by s'3 first
READS_NOTHING = law((5, 5, ADD, 4))


def test___effective_inputs___ignore_dead_code_and_overwritten_registers() -> None:
    assert effective_inputs(READS_1) == {"s'1"}
    assert effective_inputs(READS_2_AND_4) == {"s'2", "s'4"}
    assert effective_inputs(READS_4_DEAD_3) == {"s'4"}
    assert effective_inputs(READS_3_VIA_REGISTER) == {"s'3"}
    assert effective_inputs(READS_NOTHING) == set()


def test___hand_made_population___shares_per_generation() -> None:
    population = {
        1: [READS_1, READS_2_AND_4, READS_4_DEAD_3, READS_NOTHING],
        2: [READS_4_DEAD_3, READS_4_DEAD_3, READS_3_VIA_REGISTER, READS_2_AND_4, READS_1],
    }
    shares = input_shares(population, INPUTS)
    assert shares[1] == {"s'1": 0.25, "s'2": 0.25, "s'3": 0.0, "s'4": 0.5}
    assert shares[2] == {"s'1": 0.2, "s'2": 0.2, "s'3": 0.2, "s'4": 0.6}


def test___costs_by_input___each_individual_counts_under_every_input_it_reads() -> None:
    costs = costs_by_input({3: [(READS_2_AND_4, 0.7), (READS_4_DEAD_3, 0.9), (READS_NOTHING, 1.0)]}, INPUTS)
    assert costs[3] == {"s'1": [], "s'2": [0.7], "s'3": [], "s'4": [0.7, 0.9]}


def test___input_names___are_canonicalised_and_an_empty_generation_is_an_error() -> None:
    assert input_shares({1: [READS_1]}, [" s'1", "s'2"])[1] == {"s'1": 1.0, "s'2": 0.0}
    with pytest.raises(ValueError, match="generation 4 has no individuals"):
        input_shares({4: []}, INPUTS)
