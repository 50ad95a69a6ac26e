"""Tick timing: the sleep-then-spin software clock and preallocated microsecond histograms.

Deadline k is ``t0 + k * period`` (absolute, so no drift); the loop sleeps until
``margin`` before it and spins the rest. A late tick runs at once (catch-up), so the
sample count always equals the elapsed periods. Histograms are numpy counters filled
one value at a time or a chunk at a time (the companion's view of the sample ring).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from protocol.results import TimingStats

HISTOGRAM_BINS_US: int = 5000
"""1 us bins from 0 to 5 ms; longer values land in the last bin (the exact maximum is kept)."""


class Histogram:
    """Counts of durations in 1 us bins (numpy), with the exact maximum and the count."""

    __slots__ = ("bins", "count", "max_ns")

    def __init__(self, n_bins: int = HISTOGRAM_BINS_US) -> None:
        self.bins: NDArray[np.int64] = np.zeros(n_bins, dtype=np.int64)
        self.count = 0
        self.max_ns = 0

    def record(self, ns: int) -> None:
        """Add one duration in nanoseconds (negative counts as 0)."""
        if ns < 0:
            ns = 0
        b = ns // 1000
        last = self.bins.shape[0] - 1
        self.bins[b if b < last else last] += 1
        self.count += 1
        if ns > self.max_ns:
            self.max_ns = ns

    def record_many(self, ns: NDArray[np.int64]) -> None:
        """Add many durations at once (the companion's per-chunk update)."""
        if ns.shape[0] == 0:
            return
        n_bins = self.bins.shape[0]
        top = int(ns.max())
        if top < 1000 and int(ns.min()) >= 0:
            self.bins[0] += ns.shape[0]  # all in the first bin (the unpaced loop's lateness)
        elif top < 1000 * (n_bins - 1) and int(ns.min()) >= 0:
            counts = np.bincount(ns // 1000)  # as long as the longest value's bin, not all n_bins
            self.bins[: counts.shape[0]] += counts
        else:
            index = np.clip(ns // 1000, 0, n_bins - 1)
            self.bins += np.bincount(index, minlength=n_bins)[:n_bins]
        self.count += int(ns.shape[0])
        self.max_ns = max(self.max_ns, top)

    def reset(self) -> None:
        """Zero every bin."""
        self.bins[:] = 0
        self.count = 0
        self.max_ns = 0

    def merge(self, other: Histogram) -> None:
        """Add ``other``'s counts into this histogram."""
        self.bins += other.bins
        self.count += other.count
        self.max_ns = max(self.max_ns, other.max_ns)

    def quantile_us(self, q: float) -> float:
        """Upper edge of the bin holding the q-quantile, capped at the maximum (0 if empty).

        The last bin is open-ended, so a quantile that falls in it is reported as the maximum.
        """
        if self.count == 0:
            return 0.0
        rank = max(1, math.ceil(q * self.count - 1e-9))
        b = int(np.searchsorted(np.cumsum(self.bins), rank))
        last = self.bins.shape[0] - 1
        if b >= last:
            return self.max_us
        return min(float(b + 1), self.max_us)

    @property
    def max_us(self) -> float:
        """The largest recorded duration in microseconds."""
        return self.max_ns / 1000.0


def wait_until(deadline_ns: int, margin_ns: int) -> int:
    """Sleep until ``margin_ns`` before the deadline, spin to it; return the wake time (ns)."""
    sleep_until(deadline_ns, margin_ns)
    now = time.perf_counter_ns()
    while now < deadline_ns:
        now = time.perf_counter_ns()
    return now


def sleep_until(deadline_ns: int, margin_ns: int) -> None:
    """Sleep until ``margin_ns`` before the deadline (the caller spins the rest)."""
    remaining = deadline_ns - time.perf_counter_ns()
    if remaining > margin_ns:
        time.sleep((remaining - margin_ns) * 1e-9)


@dataclass(frozen=True)
class FloorStats:
    """The empty sleep-then-spin loop: what the machine alone allows."""

    ticks: int
    missed: int
    lateness: Histogram
    reference_op: Histogram


def run_floor(
    seconds: float,
    period_ns: int,
    margin_ns: int,
    reference_op: Callable[[], object] | None = None,
    reference_every: int = 1000,
) -> FloorStats:
    """Run the bare clock for ``seconds``: wake lateness and missed deadlines with no work at all.

    With ``reference_op``, also time that call right after every ``reference_every``-th wake:
    what the machine charges for a small piece of Python run as rarely as the loop runs its
    per-evaluation operations (caches gone cold, the vCPU just woken).
    """
    lateness = Histogram()
    reference = Histogram()
    n_ticks = int(seconds * 1e9 / period_ns)
    missed = 0
    t0 = time.perf_counter_ns() + period_ns
    for k in range(n_ticks):
        deadline = t0 + k * period_ns
        wake = wait_until(deadline, margin_ns)
        lateness.record(wake - deadline)
        if reference_op is not None and k % reference_every == reference_every - 1:
            start = time.perf_counter_ns()
            reference_op()
            reference.record(time.perf_counter_ns() - start)
        if time.perf_counter_ns() > deadline + period_ns:
            missed += 1
    return FloorStats(ticks=n_ticks, missed=missed, lateness=lateness, reference_op=reference)


def timing_stats(
    clock: str,
    ticks: int,
    lateness: Histogram,
    compute: Histogram,
    missed: int,
    late_samples: int,
    realtime_granted: bool,
) -> TimingStats:
    """The TimingStats of a window from its histograms and counters."""
    return TimingStats(
        clock=clock,
        ticks=ticks,
        lateness_p50_us=lateness.quantile_us(0.5),
        lateness_p99_us=lateness.quantile_us(0.99),
        lateness_p999_us=lateness.quantile_us(0.999),
        lateness_max_us=lateness.max_us,
        compute_p50_us=compute.quantile_us(0.5),
        compute_p99_us=compute.quantile_us(0.99),
        compute_max_us=compute.max_us,
        missed_deadlines=missed,
        late_samples=late_samples,
        realtime_granted=realtime_granted,
    )


__all__ = [
    "HISTOGRAM_BINS_US",
    "FloorStats",
    "Histogram",
    "run_floor",
    "sleep_until",
    "timing_stats",
    "wait_until",
]
