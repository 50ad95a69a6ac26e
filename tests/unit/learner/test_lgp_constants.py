"""The campaign constant table."""

from __future__ import annotations

import math

import numpy as np
import pytest

from learner.lgp import campaign_constants


def test___default_table___six_values_in_range_reproducible() -> None:
    table = campaign_constants(np.random.default_rng(5))
    assert len(table) == 6
    assert all(-1.0 <= c < 1.0 for c in table)
    assert table == campaign_constants(np.random.default_rng(5))
    assert table != campaign_constants(np.random.default_rng(6))
    assert all(type(c) is float for c in table)


def test___extra_literals___appended_once_bit_exact() -> None:
    table = campaign_constants(np.random.default_rng(1), n=2, extra_literals=[0.622, 0.1, 0.622, -0.0])
    assert table[2:] == [0.622, 0.1, -0.0]
    assert math.copysign(1.0, table[4]) == -1.0
    assert campaign_constants(np.random.default_rng(1), n=2, extra_literals=[table[0]]) == table[:2]


def test___decimals___rounds_drawn_values_without_negative_zero() -> None:
    table = campaign_constants(np.random.default_rng(3), n=200, decimals=1)
    assert all(round(c, 1) == c for c in table)
    assert all(math.copysign(1.0, c) == 1.0 for c in table if c == 0.0)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"n": -1}, "n = -1"),
        ({"low": 1.0, "high": -1.0}, r"constant range \[1.0, -1.0\]"),
        ({"high": math.inf}, "need finite low < high"),
        ({"extra_literals": [math.nan]}, "literal nan is not finite"),
    ],
)
def test___bad_arguments___rejected(kwargs: dict[str, object], message: str) -> None:
    with pytest.raises(ValueError, match=message):
        campaign_constants(np.random.default_rng(0), **kwargs)  # type: ignore[arg-type]
