"""Four-edge seeds for a bistable wake: the best single-input law on every edge, and edge pairs gated.

A lateral (or vertical) bistability is pushed back by forcing one edge of a pair more than the
other, on the side the slow asymmetry says. A gated seed keeps the single-input law ``p`` on
the other pair and drives the pair (e1, e2) with
``H(p - c + c tanh(K x))`` and ``H(p - c - c tanh(K x))``: with K x large the first edge
follows ``p`` and the second is OFF, the reverse when K x is very negative; near 0 both are
mostly OFF. Which edge to force on which sign, the input x (a tap-group difference) and the
gain K are what the campaign selects and then evolves.
"""

from __future__ import annotations

from dataclasses import dataclass

EDGE_NAMES = ("top", "bottom", "left", "right")
GROUP_INPUTS = ("dlr", "dtb", "dlr1s", "dtb1s")
GATE_GAINS = (200.0, 1000.0)
"""K: |x| of a few 0.001 Cp (the bistable footprint is about 0.02) saturates the gate."""
GATE_OFFSET = 5.0
"""c: larger than any value of the periodic law, so a closed gate keeps its edge OFF."""


@dataclass(frozen=True)
class GatedSeed:
    """One four-edge seed: the expression per output (b1..b4) and what it gates."""

    expressions: tuple[str, str, str, str]
    gate_input: str
    gain: float
    pair: tuple[int, int]
    """(edge forced when the input is positive, edge forced when it is negative)."""


def gated_seed(single_input: str, gate_input: str, gain: float, pair: tuple[int, int]) -> GatedSeed:
    """The seed whose edges ``pair`` are gated by ``gain * gate_input`` (the others follow the law)."""
    if gate_input not in GROUP_INPUTS:
        raise ValueError(f"gate input {gate_input!r}: use one of {', '.join(GROUP_INPUTS)}")
    if not gain > 0:
        raise ValueError(f"gain = {gain}: the gate's gain must be positive")
    if len(set(pair)) != 2 or not set(pair) <= {0, 1, 2, 3}:
        raise ValueError(f"pair = {pair}: two different edges out of 0..3 (top, bottom, left, right)")
    p = f"({single_input})"
    c = GATE_OFFSET
    texts = [f"H({p})"] * 4
    texts[pair[0]] = f"H({p} - {c!r} + {c!r}*tanh({gain!r}*{gate_input}))"
    texts[pair[1]] = f"H({p} - {c!r} - {c!r}*tanh({gain!r}*{gate_input}))"
    return GatedSeed((texts[0], texts[1], texts[2], texts[3]), gate_input, gain, pair)


def gated_seeds(single_input: str, gate_inputs: tuple[str, ...] = GROUP_INPUTS) -> list[GatedSeed]:
    """Every gate of the left-right pair by a left-right input and of the top-bottom pair by a top-bottom one.

    Both orders of the pair and every gain of ``GATE_GAINS``: which side to force when is what
    the campaign learns.
    """
    seeds = []
    for gate_input in gate_inputs:
        first, second = (2, 3) if gate_input.startswith("dlr") else (0, 1)
        for gain in GATE_GAINS:
            for pair in ((first, second), (second, first)):
                seeds.append(gated_seed(single_input, gate_input, gain, pair))
    return seeds
