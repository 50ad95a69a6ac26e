"""The plant's fast seedable noise: xorshift64* words, four 16-bit indices into a normal table.

numba's ``np.random`` costs about 50 ns a draw and the plant needs about 37 draws per
sample, so the plant uses its own generator (sim_plant_model.md allows it):

- state: one non-zero uint64, seeded from the user's integer by splitmix64;
- word: xorshift64* (Vigna 2016: shifts 12, 25, 27, multiplier 2685821657736338717);
- draws: the word's four 16-bit lanes, lowest first, each an index into a table of
  65 536 standard-normal quantiles Phi^-1((j + 0.5) / 65536), made exactly antisymmetric
  and rescaled to unit variance. The table's mean is 0 and its variance 1 exactly; its
  tails stop at +-4.3 and its kurtosis is 2.99 (tests check the sample moments).
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
from numpy.typing import NDArray

from sim_plant._jit import plant_jit, plant_jit_inline

NORMAL_TABLE_BITS: int = 16
NORMAL_TABLE_SIZE: int = 1 << NORMAL_TABLE_BITS
LANE_MASK = np.uint64(NORMAL_TABLE_SIZE - 1)
XORSHIFT_MULTIPLIER = np.uint64(2685821657736338717)
_S12 = np.uint64(12)
_S25 = np.uint64(25)
_S27 = np.uint64(27)
_S16 = np.uint64(16)
_S32 = np.uint64(32)
_S48 = np.uint64(48)

_MASK64 = (1 << 64) - 1


def seed_word(seed: int) -> int:
    """Non-zero 64-bit xorshift state for ``seed`` (splitmix64 finaliser); same seed, same word."""
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer):
        raise TypeError(f"seed must be an integer, got {type(seed).__name__}")
    seed = int(seed)
    if not 0 <= seed < 1 << 64:
        raise ValueError(f"seed = {seed} is out of range; use an integer in 0 .. 2**64 - 1")
    z = (seed + 0x9E3779B97F4A7C15) & _MASK64
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & _MASK64
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & _MASK64
    z ^= z >> 31
    return z if z != 0 else 0x9E3779B97F4A7C15


def _inverse_normal_cdf(p: NDArray[np.float64]) -> NDArray[np.float64]:
    """Phi^-1(p) for p in (0, 1): Acklam's rational start, then two Newton steps on erfc."""
    a = (
        -3.969683028665376e01,
        2.209460984245205e02,
        -2.759285104469687e02,
        1.383577518672690e02,
        -3.066479806614716e01,
        2.506628277459239e00,
    )
    b = (
        -5.447609879822406e01,
        1.615858368580409e02,
        -1.556989798598866e02,
        6.680131188771972e01,
        -1.328068155288572e01,
    )
    c = (
        -7.784894002430293e-03,
        -3.223964580411365e-01,
        -2.400758277161838e00,
        -2.549732539343734e00,
        4.374664141464968e00,
        2.938163982698783e00,
    )
    d = (7.784695709041462e-03, 3.224671290700398e-01, 2.445134137142996e00, 3.754408661907416e00)
    z = np.empty_like(p)
    low = p < 0.02425
    high = p > 1 - 0.02425
    mid = ~(low | high)
    q = np.sqrt(-2 * np.log(p[low]))
    z[low] = (((((c[0] * q + c[1]) * q + c[2]) * q + c[3]) * q + c[4]) * q + c[5]) / (
        (((d[0] * q + d[1]) * q + d[2]) * q + d[3]) * q + 1
    )
    q = np.sqrt(-2 * np.log(1 - p[high]))
    z[high] = -(((((c[0] * q + c[1]) * q + c[2]) * q + c[3]) * q + c[4]) * q + c[5]) / (
        (((d[0] * q + d[1]) * q + d[2]) * q + d[3]) * q + 1
    )
    q = p[mid] - 0.5
    r = q * q
    z[mid] = (
        (((((a[0] * r + a[1]) * r + a[2]) * r + a[3]) * r + a[4]) * r + a[5])
        * q
        / (((((b[0] * r + b[1]) * r + b[2]) * r + b[3]) * r + b[4]) * r + 1)
    )
    erfc = np.vectorize(math.erfc, otypes=[np.float64])
    for _ in range(2):
        cdf = 0.5 * erfc(-z / math.sqrt(2.0))
        z = z - (cdf - p) * math.sqrt(2.0 * math.pi) * np.exp(0.5 * z * z)
    return z


@lru_cache(maxsize=1)
def _normal_table_cached() -> NDArray[np.float64]:
    half = NORMAL_TABLE_SIZE // 2
    p = (np.arange(half, dtype=np.float64) + 0.5) / NORMAL_TABLE_SIZE
    lower = _inverse_normal_cdf(p)
    table = np.concatenate([lower, -lower[::-1]])
    table /= math.sqrt(float(np.mean(table * table)))
    table.setflags(write=False)
    return table


def normal_table() -> NDArray[np.float64]:
    """The 65 536 standardised normal quantiles (read-only, built once per process)."""
    return _normal_table_cached()


@plant_jit_inline
def xorshift_next(word: np.uint64) -> np.uint64:
    """One xorshift64* step: the new state (the caller multiplies for the output)."""
    word ^= word >> _S12
    word ^= word << _S25
    word ^= word >> _S27
    return word


@plant_jit
def fill_normals(state: NDArray[np.uint64], table: NDArray[np.float64], out: NDArray[np.float64]) -> None:
    """Fill ``out`` with draws in the plant's lane order (4 per word, lowest lane first)."""
    word = state[0]
    n = out.shape[0]
    i = 0
    while i < n:
        word = xorshift_next(word)
        out_word = word * XORSHIFT_MULTIPLIER
        for lane in range(4):
            if i < n:
                out[i] = table[(out_word >> np.uint64(16 * lane)) & LANE_MASK]
                i += 1
    state[0] = word
