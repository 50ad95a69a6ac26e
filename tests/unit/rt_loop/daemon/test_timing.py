"""Histograms and the sleep-then-spin clock."""

from __future__ import annotations

import time

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rt_loop.daemon.timing import Histogram, run_floor, timing_stats, wait_until


def test___quantiles___are_bin_upper_edges_capped_at_the_maximum() -> None:
    h = Histogram()
    for us in range(1, 1001):
        h.record(us * 1000 - 500)
    assert h.count == 1000
    assert h.quantile_us(0.5) == 500.0
    assert h.quantile_us(0.99) == 990.0
    assert h.quantile_us(0.999) == 999.0
    assert h.max_us == pytest.approx(999.5)
    assert h.quantile_us(1.0) == pytest.approx(999.5)


def test___values_beyond_the_range___land_in_the_last_bin_with_the_exact_max() -> None:
    h = Histogram(n_bins=10)
    h.record(-5)
    h.record(50_000_000)
    assert h.bins[0] == 1 and h.bins[-1] == 1
    assert h.max_us == 50_000.0 and h.quantile_us(0.99) == 50_000.0


def test___reset_and_merge() -> None:
    a, b = Histogram(), Histogram()
    a.record(2_500)
    b.record(7_200)
    a.merge(b)
    assert a.count == 2 and a.max_us == pytest.approx(7.2)
    a.reset()
    assert a.count == 0 and a.quantile_us(0.5) == 0.0 and sum(a.bins) == 0


def test___wait_until___never_returns_before_the_deadline() -> None:
    for offset_ns in (0, 50_000, 300_000):
        deadline = time.perf_counter_ns() + offset_ns
        assert wait_until(deadline, 100_000) >= deadline


def test___floor_loop___counts_ticks_and_lateness() -> None:
    floor = run_floor(0.02, 500_000, 100_000)
    assert floor.ticks == 40 and floor.lateness.count == 40
    assert 0 <= floor.missed <= 40


def test___timing_stats___orders_its_quantiles() -> None:
    lateness, compute = Histogram(), Histogram()
    for n in range(100):
        lateness.record(n * 1000)
        compute.record(5000 + n * 10)
    stats = timing_stats("software", 100, lateness, compute, 3, 1, True)
    assert stats.lateness_p50_us <= stats.lateness_p99_us <= stats.lateness_p999_us <= stats.lateness_max_us
    assert (
        stats.compute_p50_us == pytest.approx(5.99)
        and stats.missed_deadlines == 3
        and stats.late_samples == 1
    )
    assert stats.realtime_granted and stats.ticks == 100


@settings(max_examples=200, deadline=None)
@given(
    st.lists(st.integers(min_value=-5_000, max_value=8_000_000), max_size=300),
    st.integers(min_value=2, max_value=6000),
)
def test___record_many___counts_as_recording_one_at_a_time(values: list[int], n_bins: int) -> None:
    one_by_one = Histogram(n_bins)
    for value in values:
        one_by_one.record(value)
    at_once = Histogram(n_bins)
    at_once.record_many(np.asarray(values, dtype=np.int64))
    assert np.array_equal(at_once.bins, one_by_one.bins)
    assert (at_once.count, at_once.max_ns) == (one_by_one.count, one_by_one.max_ns)
