"""LGP operator benchmark: microseconds per random law, crossover, mutation, rendering and parsing,
and the breeding of one generation of 50 against the 100 ms learner budget. Run: python bench/lgp.py"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import numpy as np

from learner.lgp import (
    LawShape,
    campaign_constants,
    crossover,
    exact_expression,
    law_from_expression,
    mutate,
    random_law,
    simplified_expression,
)
from protocol.law import LawSpec

POPULATION = 50


def best_us(run: Callable[[], object], repeat: int = 5, number: int = 200) -> float:
    """Best of ``repeat`` mean times of ``number`` calls, in microseconds."""
    best = np.inf
    for _ in range(repeat):
        start = time.perf_counter()
        for _ in range(number):
            run()
        best = min(best, (time.perf_counter() - start) / number)
    return float(best * 1e6)


def main() -> None:
    rng = np.random.default_rng(0)
    shape = LawShape(
        inputs=tuple(f"s'{i}" for i in range(1, 13)),
        constants=tuple(campaign_constants(rng)),
        min_instructions=5,
        max_instructions=30,
    )
    pool = [random_law(rng, shape) for _ in range(POPULATION)]

    def pick() -> LawSpec:
        return pool[int(rng.integers(0, POPULATION))]

    def breed() -> None:
        """A paper generation: 1 elite, 10 % replication, 50 % crossover, 40 % mutation."""
        children: list[LawSpec] = [pool[0]]
        while len(children) < POPULATION:
            draw = rng.random()
            if draw < 0.1:
                children.append(pick())
            elif draw < 0.6:
                children.extend(crossover(rng, pick(), pick(), shape))
            else:
                children.append(mutate(rng, pick(), shape))

    texts = [exact_expression(law) for law in pool]
    validate = best_us(lambda: LawSpec.model_validate(pool[0].model_dump()))
    print(f"lawspec_validate_us: {validate:.1f}")
    print(f"random_law_us: {best_us(lambda: random_law(rng, shape)):.1f}")
    print(f"crossover_us: {best_us(lambda: crossover(rng, pick(), pick(), shape)):.1f}")
    print(f"mutate_us: {best_us(lambda: mutate(rng, pick(), shape)):.1f}")
    print(f"breed_generation_of_50_ms: {best_us(breed, number=20) / 1000:.2f}")
    print(f"exact_expression_us: {best_us(lambda: exact_expression(pick())):.1f}")
    parse_us = best_us(
        lambda: law_from_expression(texts[int(rng.integers(0, POPULATION))], shape.inputs, 1, shape.constants)
    )
    print(f"law_from_expression_us: {parse_us:.1f}")
    simplified_expression(pool[0])  # import sympy outside the timing
    times = []
    for law in pool:
        start = time.perf_counter()
        simplified_expression(law)
        times.append(time.perf_counter() - start)
    print(f"simplified_expression_median_ms: {np.median(times) * 1e3:.2f}")
    print(f"simplified_expression_max_ms: {np.max(times) * 1e3:.1f}")
    bounded_rendering()


SLOW_LAWS = 60
UNBOUNDED_CAP_S = 30.0


def bounded_rendering() -> None:
    """Rendering of slow laws (MIMO-like: 20..50 instructions, four outputs) within the budget."""
    from learner.lgp.rendering import DEFAULT_BUDGET_S, BoundedRenderer

    rng = np.random.default_rng(3)
    shape = LawShape(
        inputs=tuple(f"s'{i}" for i in range(1, 13)),
        constants=tuple(campaign_constants(rng)),
        n_outputs=4,
        min_instructions=20,
        max_instructions=50,
    )
    laws = [random_law(rng, shape) for _ in range(SLOW_LAWS)]
    times = []
    with BoundedRenderer(DEFAULT_BUDGET_S) as renderer:
        renderer.simplified(laws[0])  # the worker's start (sympy import) outside the timing
        renderer.cut_off.clear()
        for law in laws:
            start = time.perf_counter()
            renderer.simplified(law)
            times.append(time.perf_counter() - start)
        cut = list(renderer.cut_off)
    worst = max(times)
    print(f"render_budget_s: {DEFAULT_BUDGET_S:g}")
    print(f"render_worst_law_s: {worst:.2f}")
    print(f"render_median_law_s: {np.median(times):.3f}")
    print(f"render_cut_off_laws: {len(cut)} of {SLOW_LAWS}")
    print(f"render_worst_over_budget: {worst / DEFAULT_BUDGET_S:.2f}")
    slow = [law for law in laws if law.content_hash() in cut][:3]
    if slow:
        unbounded = []
        with BoundedRenderer(UNBOUNDED_CAP_S) as renderer:
            renderer.simplified(laws[0])
            for law in slow:
                start = time.perf_counter()
                renderer.simplified(law)
                unbounded.append(time.perf_counter() - start)
        capped = f" (cap {UNBOUNDED_CAP_S:g} s)" if max(unbounded) >= UNBOUNDED_CAP_S else ""
        print(f"render_unbounded_worst_of_{len(slow)}_cut_off_laws_s: {max(unbounded):.1f}{capped}")


if __name__ == "__main__":
    main()
