"""Per-tap health from a trace of unforced Cp (``lgpc rig check``): mean, std, NaNs, flags."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray


@dataclass(frozen=True)
class Thresholds:
    """When a tap is flagged: std below ``dead_std`` or above ``noisy_std`` (Cp), or at a range limit."""

    dead_std: float = 1e-4
    noisy_std: float = 0.1
    saturated_fraction: float = 0.0
    nan_fraction: float = 0.0


@dataclass(frozen=True)
class TapHealth:
    """One tap (1-based) over the trace."""

    tap: int
    mean: float
    std: float
    nan_count: int
    saturated_count: int
    flags: list[str] = field(default_factory=list)


def tap_health(
    cp: NDArray[np.floating],
    thresholds: Thresholds,
    limits: Sequence[tuple[float, float]] | None = None,
) -> list[TapHealth]:
    """Health of every row of ``cp`` (taps x samples); ``limits`` are the Cp of each tap's volt range."""
    out = []
    for index, row in enumerate(np.asarray(cp, dtype=np.float64)):
        finite = row[np.isfinite(row)]
        nan_count = int(row.size - finite.size)
        mean = float(finite.mean()) if finite.size else float("nan")
        std = float(finite.std()) if finite.size else float("nan")
        saturated = 0
        if limits is not None and finite.size:
            low, high = limits[index]
            saturated = int(np.count_nonzero((finite <= low) | (finite >= high)))
        flags = []
        if finite.size == 0 or std < thresholds.dead_std:
            flags.append("dead")
        if saturated > thresholds.saturated_fraction * row.size:
            flags.append("saturated")
        if finite.size and std > thresholds.noisy_std:
            flags.append("noisy")
        if nan_count > thresholds.nan_fraction * row.size:
            flags.append("nan")
        out.append(TapHealth(index + 1, mean, std, nan_count, saturated, flags))
    return out
