"""The plant's generator: seeding, reproducibility, the table and the sample moments."""

from __future__ import annotations

import numpy as np
import pytest

from sim_plant.rng import NORMAL_TABLE_SIZE, fill_normals, normal_table, seed_word, xorshift_next

N_DRAWS = 2_000_000


def _draws(seed: int, n: int = N_DRAWS) -> np.ndarray:
    out = np.empty(n, dtype=np.float64)
    fill_normals(np.array([seed_word(seed)], dtype=np.uint64), normal_table(), out)
    return out


def test___table___is_antisymmetric_with_unit_variance() -> None:
    t = normal_table()
    assert t.shape == (NORMAL_TABLE_SIZE,)
    assert np.array_equal(t, -t[::-1])
    assert float(np.mean(t)) == 0.0
    assert float(np.mean(t * t)) == pytest.approx(1.0, abs=1e-12)
    assert float(np.mean(t**4)) == pytest.approx(3.0, abs=0.002)
    assert 4.2 < t.max() < 4.4
    assert np.all(np.diff(t) > 0)
    assert not t.flags.writeable


def test___xorshift64star___matches_the_published_recurrence() -> None:
    x = 0x0123456789ABCDEF
    mask = (1 << 64) - 1
    x ^= x >> 12
    x ^= (x << 25) & mask
    x ^= x >> 27
    assert int(xorshift_next(np.uint64(0x0123456789ABCDEF))) == x


def test___same_seed___same_draws_and_different_seeds_differ() -> None:
    a, b, c = _draws(7, 4096), _draws(7, 4096), _draws(8, 4096)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)


def test___seed_word___is_nonzero_and_validates() -> None:
    assert all(seed_word(s) != 0 for s in range(1000))
    assert len({seed_word(s) for s in range(1000)}) == 1000
    with pytest.raises(ValueError, match="out of range"):
        seed_word(-1)
    with pytest.raises(TypeError, match="integer"):
        seed_word(1.5)  # type: ignore[arg-type]


@pytest.mark.parametrize("seed", [0, 12345])
def test___sample_moments___are_standard_normal(seed: int) -> None:
    g = _draws(seed)
    se = 1.0 / np.sqrt(N_DRAWS)
    assert abs(g.mean()) < 5 * se
    assert g.var() == pytest.approx(1.0, abs=5 * np.sqrt(2) * se)
    skew = np.mean(g**3)
    assert abs(skew) < 5 * np.sqrt(15) * se
    kurt = np.mean(g**4)
    assert kurt == pytest.approx(3.0, abs=5 * np.sqrt(96) * se)
    assert np.mean(np.abs(g) > 3.0) == pytest.approx(0.0027, rel=0.1)


def test___draws___are_uncorrelated_across_lanes_and_lags() -> None:
    g = _draws(3)
    lanes = g.reshape(-1, 4)
    limit = 5 / np.sqrt(lanes.shape[0])
    corr = np.corrcoef(lanes.T)
    assert np.all(np.abs(corr[np.triu_indices(4, 1)]) < limit)
    for lag in (1, 2, 4, 40):
        assert abs(np.corrcoef(g[:-lag], g[lag:])[0, 1]) < 5 / np.sqrt(N_DRAWS)
    words = g.reshape(-1, 40)
    assert abs(np.corrcoef(words[:-1, 0], words[1:, 0])[0, 1]) < 5 / np.sqrt(words.shape[0])
