"""The next generation from a ranked one: elitism, then replication, crossover and mutation.

Parents come from tournaments of N_t distinct individuals of the ranked generation (the
best rank wins). Every random choice takes the campaign's ``numpy.random.Generator``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from learner.config import EvolutionConfig
from learner.lgp import LawShape, crossover, mutate
from protocol.law import LawSpec


@dataclass(frozen=True)
class Ranked:
    """One individual of a ranked generation: its place, law and identity."""

    rank: int
    position: int
    generation: int
    law: LawSpec


@dataclass(frozen=True)
class Offspring:
    """A new individual and how it was made."""

    law: LawSpec
    operator: str
    parents: tuple[tuple[int, int], ...]


def tournament(rng: np.random.Generator, ranked: Sequence[Ranked], size: int) -> Ranked:
    """The best-ranked of ``size`` distinct individuals drawn uniformly."""
    contestants = rng.choice(len(ranked), size=size, replace=False)
    return ranked[int(contestants.min())]


def breed(
    rng: np.random.Generator, ranked: Sequence[Ranked], shape: LawShape, evolution: EvolutionConfig
) -> list[Offspring]:
    """A full generation of ``evolution.population`` individuals; the top ``elitism`` copied first.

    ``ranked`` must be sorted best first (rank 1 at index 0), so elitism never loses the best.
    """
    population = evolution.population
    children: list[Offspring] = [
        Offspring(elite.law, "elitism", ((elite.generation, elite.position),))
        for elite in ranked[: evolution.elitism]
    ]
    size = min(evolution.tournament, len(ranked))
    cut_replication = evolution.replication
    cut_crossover = evolution.replication + evolution.crossover
    while len(children) < population:
        draw = rng.random()
        if draw < cut_replication:
            parent = tournament(rng, ranked, size)
            children.append(Offspring(parent.law, "replication", ((parent.generation, parent.position),)))
        elif draw < cut_crossover:
            first = tournament(rng, ranked, size)
            second = tournament(rng, ranked, size)
            child_a, child_b = crossover(rng, first.law, second.law, shape)
            parents = ((first.generation, first.position), (second.generation, second.position))
            children.append(Offspring(child_a, "crossover", parents))
            if len(children) < population:
                children.append(Offspring(child_b, "crossover", parents))
        else:
            parent = tournament(rng, ranked, size)
            children.append(
                Offspring(
                    mutate(rng, parent.law, shape),
                    "mutation",
                    ((parent.generation, parent.position),),
                )
            )
    return children


def mutant(
    rng: np.random.Generator, ranked: Sequence[Ranked], shape: LawShape, evolution: EvolutionConfig
) -> Offspring:
    """One mutation of a tournament winner: the replacement of an offspring that adds nothing new."""
    parent = tournament(rng, ranked, min(evolution.tournament, len(ranked)))
    return Offspring(mutate(rng, parent.law, shape), "mutation", ((parent.generation, parent.position),))
