"""The companion's collector: per-job samples from ring chunks equal a record-by-record reading."""

from __future__ import annotations

from typing import Any

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from rt_loop.daemon.collector import SampleCollector, job_spans, late_runs
from rt_loop.daemon.jobs import Job
from rt_loop.daemon.ring import PHASE_NONE, PHASE_SETTLE, PHASE_WINDOW, SampleRing, record_sample
from rt_loop.law import kernel
from rt_loop.law import layout as L
from rt_loop.law.compile import OFF_LAW

N_AUX = 2
RECORD = st.tuples(
    st.sampled_from([0, 1, 2]),  # job (0: none)
    st.sampled_from([PHASE_NONE, PHASE_SETTLE, PHASE_WINDOW]),
    st.integers(min_value=0, max_value=3000),  # lateness ns
    st.booleans(),  # missed
    st.integers(min_value=0, max_value=15),  # lines as bits
)


def _job(seq: int, n: int, unforced: int) -> Job:
    return Job(
        kind="law", eval_id=f"e{seq}", request_id=seq, compiled=OFF_LAW, law_hash="h", settle_ticks=n,
        window_ticks=n, record_trace=True, unforced_ticks=unforced, seq=seq,
    )  # fmt: skip


def _write(ring: SampleRing, k: int, record: tuple[int, int, int, bool, int]) -> None:
    job, phase, lateness, missed, bits = record
    a = ring.arrays
    state = kernel.new_state()
    state.f[L.F_CP : L.F_CP + L.NS] = np.arange(L.NS) * 0.01 + k
    volts = np.arange(L.NS + a.n_extra, dtype=np.float64) + 0.5 * k
    u = np.array([(bits >> e) & 1 for e in range(4)], dtype=np.uint8)
    diag = np.array([0.25 * k, 0.5 * k, 0.0])
    record_sample(
        a.header, a.ints, a.floats, a.diag, a.lines, k, job, phase, lateness, 700 + k, missed,
        state.f, volts, u, diag, 0, 1,
    )  # fmt: skip


@settings(max_examples=60, deadline=None)
@given(st.lists(RECORD, min_size=1, max_size=120), st.lists(st.integers(1, 40), min_size=1, max_size=30))
def test___chunks_of_any_size___give_what_each_record_alone_gives(
    records: list[tuple[int, int, int, bool, int]], reads: list[int]
) -> None:
    ring = SampleRing(N_AUX + 1, capacity=64)
    collector = SampleCollector(ring.arrays, n_aux=N_AUX, aux_offset=1)
    jobs = {seq: _job(seq, len(records), unforced=5) for seq in (1, 2)}
    for job in jobs.values():
        collector.watch(job)
    k = 0
    schedule = iter(reads * (len(records) // len(reads) + 1))
    while k < len(records):
        for _ in range(min(next(schedule), len(records) - k)):
            _write(ring, k, records[k])
            k += 1
        collector.poll()
    assert collector.reader.lost == 0
    assert collector.run_lateness.count == len(records)
    for seq in jobs:
        samples = collector.release(seq)
        assert samples is not None and samples.trace is not None
        mine = [(k, r) for k, r in enumerate(records) if r[0] == seq]
        active = [k for k, r in mine if r[1] != PHASE_NONE]
        window = [(k, r) for k, r in mine if r[1] == PHASE_WINDOW]
        assert samples.trace.n == len(active)
        assert np.array_equal(samples.trace.cp[: len(active), 0], np.asarray(active, dtype=np.float32))
        aux_expected = np.float32(L.NS + 1) + 0.5 * np.asarray(active, np.float32)
        assert np.array_equal(samples.trace.aux_volts[: len(active), 0], aux_expected)
        assert samples.window_rows == len(window)
        assert samples.lateness.count == len(window) and samples.compute.count == len(window)
        assert samples.m_sum == sum(0.25 * k for k, _ in window)
        longest, _ = late_runs(np.array([r[3] for _, r in window], dtype=bool), 0)
        assert samples.longest_late_run == longest
        unforced = samples.unforced_cp()
        assert unforced is not None
        assert np.array_equal(unforced[:, 0], np.asarray([k for k, _ in window][:5], dtype=np.float32))
        assert samples.open_rows == sum(1 for _, r in window if r[4])


def test___job_spans___are_the_runs_of_non_zero_jobs() -> None:
    jobs = np.array([0, 3, 3, 0, 0, 4, 4, 4, 3], dtype=np.int64)
    assert job_spans(jobs) == [(3, 1, 3), (4, 5, 8), (3, 8, 9)]
    assert job_spans(np.zeros(0, dtype=np.int64)) == []


def test___records_written_during_a_poll___wait_for_the_next_poll() -> None:
    ring = SampleRing(N_AUX + 1, capacity=64)
    collector = SampleCollector(ring.arrays, n_aux=N_AUX, aux_offset=1)
    for k in range(10):
        _write(ring, k, (1, PHASE_WINDOW, 0, False, 0))
    reader_read = collector.reader.read
    written = [10]

    def read_while_the_writer_ticks(limit: int = 1 << 15) -> Any:
        chunk = reader_read(limit)
        if written[0] < 15:
            _write(ring, written[0], (1, PHASE_WINDOW, 0, False, 0))
            written[0] += 1
        return chunk

    collector.reader.read = read_while_the_writer_ticks  # type: ignore[method-assign]
    assert collector.poll() == 10
    assert collector.reader.behind == 1
    assert collector.poll() == 1
    assert collector.last_k == 10
