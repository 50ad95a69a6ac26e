"""Breeding: operators keep the population valid, elitism copies the best, tournaments pick the best drawn."""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest

from learner.breeding import Ranked, breed, tournament
from learner.config import EvolutionConfig
from learner.lgp import LawShape, campaign_constants, random_law

H = tuple(f"h{j}" for j in range(1, 10))


def shape(seed: int, n_outputs: int = 1, bounds: tuple[int, int] = (5, 30)) -> LawShape:
    rng = np.random.default_rng(seed)
    return LawShape(
        inputs=H,
        constants=tuple(campaign_constants(rng)),
        n_outputs=n_outputs,
        min_instructions=bounds[0],
        max_instructions=bounds[1],
    )


def ranked_population(rng: np.random.Generator, law_shape: LawShape, size: int) -> list[Ranked]:
    return [Ranked(rank + 1, rank, 1, random_law(rng, law_shape)) for rank in range(size)]


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize(("n_outputs", "bounds"), [(1, (5, 30)), (4, (20, 50)), (1, (1, 1))])
def test___every_child___is_a_valid_law_of_the_shape(
    seed: int, n_outputs: int, bounds: tuple[int, int]
) -> None:
    rng = np.random.default_rng(seed)
    law_shape = shape(seed, n_outputs, bounds)
    evolution = EvolutionConfig(population=30)
    ranked = ranked_population(rng, law_shape, 30)
    for _ in range(4):
        children = breed(rng, ranked, law_shape, evolution)
        assert len(children) == 30
        for child in children:
            law_shape.check_law(child.law, lengths=True)
            assert child.law.n_outputs == n_outputs
        ranked = [Ranked(i + 1, i, 2, child.law) for i, child in enumerate(children)]


def test___elitism___copies_the_best_ranked_first() -> None:
    rng = np.random.default_rng(1)
    law_shape = shape(1)
    ranked = ranked_population(rng, law_shape, 20)
    children = breed(rng, ranked, law_shape, EvolutionConfig(population=20, elitism=2))
    assert [c.operator for c in children[:2]] == ["elitism", "elitism"]
    assert children[0].law == ranked[0].law and children[1].law == ranked[1].law
    assert children[0].parents == ((1, 0),)


def test___operators___follow_their_probabilities() -> None:
    rng = np.random.default_rng(2)
    law_shape = shape(2)
    ranked = ranked_population(rng, law_shape, 50)
    counts: Counter[str] = Counter()
    for _ in range(40):
        counts.update(c.operator for c in breed(rng, ranked, law_shape, EvolutionConfig()))
    bred = 40 * 49
    assert counts["elitism"] == 40
    assert abs(counts["replication"] / bred - 0.1 / (0.1 + 2 * 0.5 + 0.4)) < 0.03
    assert abs(counts["mutation"] / bred - 0.4 / (0.1 + 2 * 0.5 + 0.4)) < 0.04


def test___tournament___returns_the_best_ranked_of_the_contestants() -> None:
    rng = np.random.default_rng(3)
    law_shape = shape(3)
    ranked = ranked_population(rng, law_shape, 10)
    for seed in range(20):
        drawn = np.random.default_rng(seed).choice(10, size=4, replace=False)
        winner = tournament(np.random.default_rng(seed), ranked, 4)
        assert winner.rank == int(drawn.min()) + 1
    assert tournament(rng, ranked, 10).rank == 1
