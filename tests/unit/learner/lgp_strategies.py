"""Hypothesis strategies shared by the LGP tests: law shapes, seeds, input blocks."""

from __future__ import annotations

import numpy as np
from hypothesis import strategies as st

from learner.lgp import LawShape, campaign_constants
from protocol.law import OPERATOR_NAMES

SENSOR_INPUTS = [f"s'{i}" for i in range(1, 13)]
HARMONIC_INPUTS = [f"h{j}" for j in range(1, 10)]
MIXED_INPUTS = ["s'4", "sbar4", "s4", "shat4_1", "shat4_4", "h7", "h3"]


@st.composite
def shapes(draw: st.DrawFn, max_length: int = 40) -> LawShape:
    """Any campaign shape: 1..12 inputs, 1 or 4 outputs, an operator subset, 0..8 constants."""
    pool = draw(st.sampled_from([SENSOR_INPUTS, HARMONIC_INPUTS, MIXED_INPUTS]))
    inputs = draw(st.lists(st.sampled_from(pool), min_size=1, max_size=len(pool), unique=True))
    operators = draw(st.lists(st.sampled_from(OPERATOR_NAMES), min_size=1, max_size=8, unique=True))
    low = draw(st.integers(1, max_length))
    high = draw(st.integers(low, max_length))
    seed = draw(st.integers(0, 2**32 - 1))
    n_constants = draw(st.integers(0, 8))
    return LawShape(
        inputs=tuple(inputs),
        constants=tuple(campaign_constants(np.random.default_rng(seed), n=n_constants)),
        n_outputs=draw(st.sampled_from([1, 4])),
        operators=tuple(operators),
        min_instructions=low,
        max_instructions=high,
    )


seeds = st.integers(0, 2**63 - 1)


def special_inputs(rng: np.random.Generator, n_ticks: int, n_inputs: int) -> np.ndarray:
    """Gaussian values with zeros, +-inf and NaN sprinkled in (division and log edge cases)."""
    scale = rng.choice([1e-3, 1.0, 1e3], size=(n_ticks, 1))
    x: np.ndarray = rng.normal(size=(n_ticks, n_inputs)) * scale
    x[rng.random(x.shape) < 0.15] = 0.0
    x[rng.random(x.shape) < 0.03] = np.inf
    x[rng.random(x.shape) < 0.03] = -np.inf
    x[rng.random(x.shape) < 0.03] = np.nan
    return x
