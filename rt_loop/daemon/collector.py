"""The companion's side of the sample ring: timing over every tick, and each job's samples.

Every few milliseconds the companion copies what is new in the ring (``RingReader``) and
hands it here: lateness and compute of every tick go into the run histograms (``status``);
the settle and window ticks of each job it knows go into that job's ``JobSamples`` (its
trace, the unforced Cp of a baseline, the window's timing histograms and longest run of
missed deadlines, the plant diagnostics C_mu is computed from). All of it is numpy on
whole chunks; nothing here runs per tick.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from protocol.constants import N_SENSORS
from rt_loop.daemon.jobs import Job
from rt_loop.daemon.recorder import TraceBuffer
from rt_loop.daemon.ring import (
    H_WRITTEN,
    PHASE_NONE,
    PHASE_WINDOW,
    R_COMPUTE_NS,
    R_JOB,
    R_K,
    R_LATENESS_NS,
    R_MISSED,
    R_PHASE,
    Chunk,
    RingArrays,
    RingReader,
)
from rt_loop.daemon.timing import Histogram

_CHUNK = 1 << 15
"""Most records taken into numpy at once."""


@dataclass
class JobSamples:
    """What the ring told about one job: trace rows, unforced Cp, window timing and diagnostics."""

    job: Job
    trace: TraceBuffer | None
    unforced: NDArray[np.float32] | None
    unforced_n: int = 0
    lateness: Histogram = field(default_factory=Histogram)
    compute: Histogram = field(default_factory=Histogram)
    window_rows: int = 0
    longest_late_run: int = 0
    """The window's longest run of consecutive missed deadlines (ticks)."""
    trailing_late_run: int = 0
    m_sum: float = 0.0
    v3_sum: float = 0.0
    lost: int = 0
    open_rows: int = 0
    """Window samples with any valve line ON."""
    aux_open_sum_v: NDArray[np.float64] | None = None
    """Per auxiliary channel, the sum of its volts over those samples (None before the first)."""

    def unforced_cp(self) -> NDArray[np.float32] | None:
        """The baseline's first window rows of Cp (N x 16), or None."""
        return None if self.unforced is None else self.unforced[: self.unforced_n]


class SampleCollector:
    """Reads the ring into run histograms and per-job samples (``watch`` a job before it starts)."""

    def __init__(self, arrays: RingArrays, n_aux: int, aux_offset: int) -> None:
        self.reader = RingReader(arrays)
        self.n_aux = n_aux
        self.aux_offset = aux_offset
        self.run_lateness = Histogram()
        self.run_compute = Histogram()
        self.last_k = -1
        self.jobs: dict[int, JobSamples] = {}

    def watch(self, job: Job) -> None:
        """Collect this job's samples once they appear (buffers allocated here, off the tick thread)."""
        trace = TraceBuffer(job.settle_ticks + job.window_ticks, self.n_aux) if job.record_trace else None
        unforced = np.zeros((job.unforced_ticks, N_SENSORS), dtype=np.float32) if job.unforced_ticks else None
        self.jobs[job.seq] = JobSamples(job, trace, unforced)

    def release(self, seq: int) -> JobSamples | None:
        """Stop collecting for ``seq`` and return what was collected."""
        return self.jobs.pop(seq, None)

    def poll(self) -> int:
        """Read what the ring holds now; the number of records read.

        Records the writer adds meanwhile wait for the next poll: chasing an unpaced writer (a
        tick a microsecond) would take them a few hundred at a time, each chunk paying numpy's
        per-call costs again.
        """
        total = 0
        reader = self.reader
        target = int(reader.arrays.header[H_WRITTEN])
        while reader.position < target:
            before = reader.lost
            chunk = reader.read(limit=min(target - reader.position, _CHUNK))
            lost = reader.lost - before
            if lost:
                for samples in self.jobs.values():
                    samples.lost += lost
            if len(chunk):
                total += len(chunk)
                self._take(chunk)
        return total

    def _take(self, chunk: Chunk) -> None:
        ints = chunk.ints
        self.run_lateness.record_many(ints[:, R_LATENESS_NS])
        self.run_compute.record_many(ints[:, R_COMPUTE_NS])
        self.last_k = int(ints[-1, R_K])
        if not self.jobs:
            return
        for seq, start, stop in job_spans(ints[:, R_JOB]):
            samples = self.jobs.get(seq)
            if samples is not None:
                self._take_job(samples, chunk, slice(start, stop))

    def _take_job(self, samples: JobSamples, chunk: Chunk, rows: slice) -> None:
        """Add one job's consecutive records (views on the chunk, no copies but the trace's)."""
        ints = chunk.ints[rows]
        floats = chunk.floats[rows]
        lines = chunk.lines[rows]
        phase = ints[:, R_PHASE]
        if samples.trace is not None:
            active = _span_of(phase != PHASE_NONE)
            aux = floats[active, N_SENSORS + self.aux_offset : N_SENSORS + self.aux_offset + self.n_aux]
            samples.trace.extend(
                floats[active, :N_SENSORS],
                lines[active],
                (ints[active, R_LATENESS_NS] * 1e-3).astype(np.float32),
                aux,
            )
        window = _span_of(phase == PHASE_WINDOW)
        window_ints = ints[window]
        if not window_ints.shape[0]:
            return
        samples.lateness.record_many(window_ints[:, R_LATENESS_NS])
        samples.compute.record_many(window_ints[:, R_COMPUTE_NS])
        missed = window_ints[:, R_MISSED] != 0
        longest, samples.trailing_late_run = late_runs(missed, samples.trailing_late_run)
        samples.longest_late_run = max(samples.longest_late_run, longest)
        diag = chunk.diag[rows][window]
        samples.m_sum += float(diag[:, 0].sum())
        samples.v3_sum += float(diag[:, 1].sum())
        samples.window_rows += int(window_ints.shape[0])
        self._take_open(samples, floats[window], lines[window])
        if samples.unforced is not None and samples.unforced_n < samples.unforced.shape[0]:
            cp = floats[window, :N_SENSORS]
            take = min(cp.shape[0], samples.unforced.shape[0] - samples.unforced_n)
            samples.unforced[samples.unforced_n : samples.unforced_n + take] = cp[:take]
            samples.unforced_n += take

    def _take_open(self, samples: JobSamples, floats: NDArray[np.float32], lines: NDArray[np.uint8]) -> None:
        """Add the auxiliary volts of the window samples with any valve ON (the reservoir while blowing)."""
        if not self.n_aux:
            return
        is_open = lines.any(axis=1)
        count = int(is_open.sum())
        if not count:
            return
        start = N_SENSORS + self.aux_offset
        sums = floats[is_open, start : start + self.n_aux].sum(axis=0, dtype=np.float64)
        if samples.aux_open_sum_v is None:
            samples.aux_open_sum_v = np.zeros(self.n_aux, dtype=np.float64)
        samples.aux_open_sum_v += sums
        samples.open_rows += count


def job_spans(jobs: NDArray[np.int64]) -> list[tuple[int, int, int]]:
    """(job, start, stop) of each run of equal non-zero job numbers in a chunk's job column."""
    n = int(jobs.shape[0])
    if n == 0:
        return []
    starts = np.flatnonzero(jobs[1:] != jobs[:-1]) + 1
    bounds = [0, *starts.tolist(), n]
    return [(int(jobs[start]), start, stop) for start, stop in itertools.pairwise(bounds) if jobs[start]]


def _span_of(mask: NDArray[np.bool_]) -> slice | NDArray[np.bool_]:
    """``mask`` as a slice when its True rows are consecutive (a view instead of a copy), else itself."""
    hits = np.flatnonzero(mask)
    if hits.shape[0] == 0:
        return slice(0, 0)
    first, last = int(hits[0]), int(hits[-1])
    if last - first + 1 == hits.shape[0]:
        return slice(first, last + 1)
    return mask


def late_runs(missed: NDArray[np.bool_], carry: int) -> tuple[int, int]:
    """The longest run of True in ``missed`` and the run still open at its end.

    ``carry`` is the run open before ``missed`` (its first run counts that many more).
    """
    n = int(missed.shape[0])
    if n == 0:
        return 0, carry
    edges = np.diff(np.concatenate(([0], missed.astype(np.int8), [0])))
    starts = np.flatnonzero(edges == 1)
    ends = np.flatnonzero(edges == -1)
    if starts.shape[0] == 0:
        return 0, 0
    lengths = ends - starts
    if starts[0] == 0:
        lengths[0] += carry
    trailing = int(lengths[-1]) if ends[-1] == n else 0
    return int(lengths.max()), trailing


__all__ = ["JobSamples", "SampleCollector", "job_spans", "late_runs"]
