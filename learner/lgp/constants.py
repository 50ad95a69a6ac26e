"""The campaign's shared constant table: drawn once, shared by every law of the campaign."""

from __future__ import annotations

import math
from collections.abc import Iterable

import numpy as np


def campaign_constants(
    rng: np.random.Generator,
    n: int = 6,
    low: float = -1.0,
    high: float = 1.0,
    extra_literals: Iterable[float] = (),
    *,
    decimals: int | None = None,
) -> list[float]:
    """N_c values drawn uniformly from [low, high), then the seeded laws' literals not yet present.

    One table per campaign, so crossover never changes what a constant register means.
    ``decimals`` rounds the drawn values (readable exact expressions); literals are kept
    bit for bit and a literal equal (same bits) to a drawn value is not added twice.
    """
    if n < 0:
        raise ValueError(f"n = {n}: the number of drawn constants must be >= 0")
    if not (math.isfinite(low) and math.isfinite(high) and low < high):
        raise ValueError(f"constant range [{low}, {high}]: need finite low < high")
    drawn = rng.uniform(low, high, size=n)
    if decimals is not None:
        drawn = np.round(drawn, decimals) + 0.0  # + 0.0 turns a rounded -0.0 into 0.0
    table = [float(c) for c in drawn]
    seen = {c.hex() for c in table}
    for literal in extra_literals:
        value = float(literal)
        if not math.isfinite(value):
            raise ValueError(f"literal {literal!r} is not finite; constants must be finite numbers")
        if value.hex() not in seen:
            seen.add(value.hex())
            table.append(value)
    return table
