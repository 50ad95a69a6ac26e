"""Periodic forcing as laws: H(h_j - c) with the threshold c set for a whole number of ON samples.

A threshold on one sine reaches only the ON counts its symmetry allows (a sine sampled N
times has equal values at k and N/2 - k), so some of the paper's (St_H, duty) cases are
reached at the nearest count instead; ``lgpc sweep`` drives exact command sequences.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from protocol.constants import GUARD_MIN_TICKS, HARMONIC_FREQUENCIES_HZ, SAMPLE_RATE_HZ, strouhal

PAPER_DUTIES: dict[int, tuple[float, ...]] = {
    200: (0.25, 0.30, 1 / 3, 0.40, 0.50),
    100: (0.25, 0.30, 1 / 3, 0.40, 0.50),
    40: (0.25, 0.30, 0.40, 0.50),
    20: (0.25, 0.30, 0.40, 0.50),
    10: (0.30, 0.40, 0.50),
    8: (0.25, 0.50),
    6: (1 / 3, 0.50),
    5: (0.40,),
    4: (0.50,),
}
"""The cases of the reference table (sim_plant_model.md section 4), by period in samples."""


@dataclass(frozen=True)
class PeriodicCase:
    """One periodic forcing: harmonic h_j (1-based), period N, ON samples n, threshold c."""

    harmonic: int
    period: int
    on_samples: int
    threshold: float

    @property
    def duty(self) -> float:
        """Fraction of samples ON."""
        return self.on_samples / self.period

    @property
    def strouhal(self) -> float:
        """St_H of the forcing frequency."""
        return strouhal(SAMPLE_RATE_HZ / self.period)

    @property
    def expression(self) -> str:
        """The law in the paper's notation (Heaviside implied)."""
        return f"h{self.harmonic} - {self.threshold!r}"


def _sine_samples(period: int) -> np.ndarray:
    """h_j over one period exactly as the kernel's table holds it."""
    from rt_loop.law.features import harmonic_periods, harmonic_table

    row = list(harmonic_periods()).index(period)
    return np.asarray(harmonic_table()[row, :period], dtype=np.float64)


def reachable_cases(period: int) -> list[PeriodicCase]:
    """Every ON count of H(h - c) over one period with at least 2 samples ON and OFF."""
    periods = [round(SAMPLE_RATE_HZ / f) for f in HARMONIC_FREQUENCIES_HZ]
    harmonic = periods.index(period) + 1
    values = np.sort(_sine_samples(period))[::-1]
    cases = []
    for n in range(GUARD_MIN_TICKS, period - GUARD_MIN_TICKS + 1):
        upper, lower = float(values[n - 1]), float(values[n])
        if upper > lower:
            threshold = round((upper + lower) / 2.0, 6)
            if lower < threshold < upper:
                cases.append(PeriodicCase(harmonic, period, n, threshold))
    return cases


def periodic_grid(selection: str = "paper") -> list[PeriodicCase]:
    """The paper's cases at their nearest reachable ON count ("paper"), or every reachable case ("all")."""
    grid: list[PeriodicCase] = []
    for period, duties in PAPER_DUTIES.items():
        reachable = reachable_cases(period)
        if selection == "all":
            grid.extend(reachable)
            continue
        if selection != "paper":
            raise ValueError(f"periodic grid {selection!r}: use 'paper' or 'all'")
        chosen: list[PeriodicCase] = []
        for duty in duties:
            if not reachable:
                break
            target = duty * period
            best = min(reachable, key=lambda case: (abs(case.on_samples - target), case.on_samples))
            if best not in chosen:
                chosen.append(best)
        grid.extend(chosen)
    return grid
