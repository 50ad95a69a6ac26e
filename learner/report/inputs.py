"""Which inputs the evolution picks (paper figures PIMO_Distribution and aSIMO_Distribution)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from protocol.inputs import parse_input
from protocol.law import LawSpec


def effective_inputs(law: LawSpec) -> set[str]:
    """Canonical names of the inputs the law's effective program reads."""
    return {parse_input(name).name for name in law.inputs_read()}


def input_shares(
    population: Mapping[int, Sequence[LawSpec]], inputs: Sequence[str]
) -> dict[int, dict[str, float]]:
    """Per generation, the fraction of individuals whose effective law reads each input."""
    names = [parse_input(name).name for name in inputs]
    shares: dict[int, dict[str, float]] = {}
    for generation, laws in sorted(population.items()):
        if not laws:
            raise ValueError(f"generation {generation} has no individuals")
        counts = dict.fromkeys(names, 0)
        for law in laws:
            for name in effective_inputs(law):
                if name in counts:
                    counts[name] += 1
        shares[generation] = {name: counts[name] / len(laws) for name in names}
    return shares


def costs_by_input(
    population: Mapping[int, Sequence[tuple[LawSpec, float]]], inputs: Sequence[str]
) -> dict[int, dict[str, list[float]]]:
    """Per generation and input, the J of every (evaluated) individual whose effective law reads it."""
    names = [parse_input(name).name for name in inputs]
    found: dict[int, dict[str, list[float]]] = {}
    for generation, members in sorted(population.items()):
        per_input: dict[str, list[float]] = {name: [] for name in names}
        for law, cost in members:
            for name in effective_inputs(law):
                if name in per_input:
                    per_input[name].append(float(cost))
        found[generation] = per_input
    return found
