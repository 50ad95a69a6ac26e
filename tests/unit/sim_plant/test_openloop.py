"""Open-loop evaluations: periodic cases, guard-safe patterns, the output latch, window means."""

from __future__ import annotations

import numpy as np
import pytest

from sim_plant.config import PlantConfig
from sim_plant.openloop import (
    PeriodicCase,
    evaluate_pattern,
    reference_j,
    seconds_to_samples,
    validate_pattern,
)
from sim_plant.plant import Plant


def test___periodic_case___properties() -> None:
    case = PeriodicCase(6, 2)
    assert case.frequency_hz() == pytest.approx(1000.0 / 3.0)
    assert case.st_h() == pytest.approx(6.6)
    assert case.duty == pytest.approx(1 / 3)
    assert case.pattern()[:, 0].tolist() == [1, 1, 0, 0, 0, 0]
    assert case.pattern().shape == (6, 4)


@pytest.mark.parametrize(
    ("period", "n_on", "message"), [(3, 2, "at least 4"), (6, 1, "2..4"), (6, 5, "2..4")]
)
def test___periodic_case___refuses_what_the_guard_would_alter(period: int, n_on: int, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        PeriodicCase(period, n_on)


def test___validate_pattern___checks_runs_cyclically() -> None:
    validate_pattern(np.array([1, 1, 0, 0], dtype=np.uint8))
    validate_pattern(np.zeros(3, dtype=np.uint8))
    with pytest.raises(ValueError, match="run of 1"):
        validate_pattern(np.array([1, 0, 0, 1, 1, 0], dtype=np.uint8))
    with pytest.raises(ValueError, match="run of 1"):
        validate_pattern(np.array([0, 1, 1, 0, 0, 0, 1], dtype=np.uint8))
    with pytest.raises(ValueError, match="0 or 1"):
        validate_pattern(np.array([2, 2, 0, 0], dtype=np.uint8))
    with pytest.raises(ValueError, match="shape"):
        validate_pattern(np.zeros((4, 3), dtype=np.uint8))


def test___evaluate_pattern___applies_the_output_latch() -> None:
    """The command of law sample k reaches the plant at step k + 1: equal to a hand-shifted run."""
    config = PlantConfig()
    rest, settle, window = 0.1, 0.05, 0.3
    n_rest, n_settle, n_window = (seconds_to_samples(s, config) for s in (rest, settle, window))
    case = PeriodicCase(10, 3)
    means = evaluate_pattern(case.pattern(), 9, rest, settle, window, config)
    law = np.tile(case.pattern()[:, 0], (n_settle + n_window) // 10 + 1)[: n_settle + n_window]
    handed = np.concatenate([np.zeros(n_rest + 1, dtype=np.uint8), law[:-1]])
    trace = Plant(config, seed=9).run(handed)
    start = n_rest + n_settle
    assert means.mean_cp == pytest.approx(trace.mean_cp[start:].mean(), abs=1e-13)
    np.testing.assert_allclose(means.mean_cp_per_tap, trace.cp[start:].mean(axis=0), atol=1e-13)
    assert means.m == pytest.approx(trace.column("m")[start:].mean(), rel=1e-12)
    assert means.p0_bar == pytest.approx(trace.column("p0_bar")[start:].mean(), rel=1e-12)
    assert means.window_samples == n_window
    assert means.duty_cycle == pytest.approx((0.3,) * 4)
    window_lines = law[n_settle:]
    previous = law[n_settle - 1]
    expected = int(np.count_nonzero(np.diff(np.concatenate([[previous], window_lines]))))
    assert means.switch_count == (expected,) * 4


def test___evaluate_pattern___multi_edge_pattern_needs_multi_input() -> None:
    pattern = np.zeros((4, 4), dtype=np.uint8)
    pattern[:2, 0] = 1
    means = evaluate_pattern(pattern, 0, 0.05, 0.0, 0.1)
    assert means.duty_cycle == pytest.approx((0.5, 0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="multi_input=True"):
        evaluate_pattern(pattern, 0, 0.05, 0.0, 0.1, multi_input=False)


def test___evaluate_pattern___rejects_bad_durations() -> None:
    with pytest.raises(ValueError, match="negative"):
        evaluate_pattern(PeriodicCase(6, 2).pattern(), 0, -1.0, 0.0, 1.0)
    with pytest.raises(ValueError, match="at least one sample"):
        evaluate_pattern(PeriodicCase(6, 2).pattern(), 0, 0.0, 0.0, 0.0)


def test___reference_j___unforced_is_near_one_and_forcing_lowers_it() -> None:
    j_off, means = reference_j(None, 0, forced_s=2.0)
    assert j_off == pytest.approx(1.0, abs=0.03)
    assert means.c_mu == 0.0
    j_on, forced = reference_j(PeriodicCase(6, 2).pattern(), 0, forced_s=2.0)
    assert j_on < 0.75
    assert forced.c_mu > 0.005
