"""The shared-memory sample ring: records in order, wrap-around, overrun counted, seqlock drop."""

from __future__ import annotations

from typing import Any

import numpy as np

from rt_loop.daemon.ring import (
    H_MISSED,
    H_READ,
    H_TICKS,
    H_WRITTEN,
    PHASE_WINDOW,
    R_COMPUTE_NS,
    R_JOB,
    R_K,
    R_LATENESS_NS,
    R_PHASE,
    RingReader,
    SampleRing,
    record_sample,
)
from rt_loop.law import kernel
from rt_loop.law import layout as L


def _write(ring: SampleRing, k: int, missed: bool = False) -> None:
    a = ring.arrays
    state = kernel.new_state()
    state.f[L.F_CP : L.F_CP + L.NS] = np.arange(L.NS) + k
    volts = np.full(L.NS + a.n_extra, 0.5)
    u = np.array([k % 2, 0, 1, 0], dtype=np.uint8)
    diag = np.array([float(k), 2.0 * k, 0.0])
    record_sample(
        a.header, a.ints, a.floats, a.diag, a.lines, k, 7, PHASE_WINDOW, 10 * k, 3 * k, missed,
        state.f, volts, u, diag, 0, 1,
    )  # fmt: skip


def test___records___come_out_in_order_with_every_column() -> None:
    ring = SampleRing(n_extra=2, capacity=8)
    reader = RingReader(ring.arrays)
    for k in range(5):
        _write(ring, k, missed=k == 3)
    chunk = reader.read()
    assert list(chunk.ints[:, R_K]) == [0, 1, 2, 3, 4]
    assert set(chunk.ints[:, R_JOB]) == {7} and set(chunk.ints[:, R_PHASE]) == {PHASE_WINDOW}
    assert list(chunk.ints[:, R_LATENESS_NS]) == [0, 10, 20, 30, 40]
    assert list(chunk.ints[:, R_COMPUTE_NS]) == [0, 3, 6, 9, 12]
    assert (chunk.floats[4, :16] == np.arange(16) + 4).all() and (chunk.floats[4, 16:] == 0.5).all()
    assert list(chunk.lines[:, 0]) == [0, 1, 0, 1, 0] and list(chunk.diag[2]) == [2.0, 4.0]
    header = ring.arrays.header
    assert header[H_WRITTEN] == 5 and header[H_TICKS] == 5 and header[H_MISSED] == 1 and header[H_READ] == 5
    assert len(reader.read()) == 0 and reader.lost == 0


def test___wrap_around___keeps_the_order_and_free_space_follows_the_reader() -> None:
    ring = SampleRing(n_extra=0, capacity=4)
    reader = RingReader(ring.arrays)
    seen: list[int] = []
    for k in range(11):
        _write(ring, k)
        if k % 3 == 2:
            seen += list(reader.read().ints[:, R_K])
            assert ring.free() == 3
    seen += list(reader.read().ints[:, R_K])
    assert seen == list(range(11)) and reader.lost == 0


def test___a_reader_left_behind___skips_to_what_survives_and_counts_the_rest() -> None:
    ring = SampleRing(n_extra=0, capacity=4)
    reader = RingReader(ring.arrays)
    for k in range(10):
        _write(ring, k)
    assert ring.free() == -7
    chunk = reader.read()
    # the oldest slot is the next the writer fills, so the reader does not trust it
    assert list(chunk.ints[:, R_K]) == [7, 8, 9] and reader.lost == 7


def test___records_overwritten_during_the_copy___are_dropped() -> None:
    ring = SampleRing(n_extra=0, capacity=4)
    reader = RingReader(ring.arrays)
    for k in range(4):
        _write(ring, k)
    raced: list[int] = []

    class WriterRacesTheCopy(np.ndarray):
        """The first copy out of the ring lets the writer add two records (as another process would)."""

        def __getitem__(self, index: Any) -> Any:
            copied = np.ndarray.__getitem__(self, index)
            if not raced:
                raced.append(1)
                _write(ring, 4)
                _write(ring, 5)
            return copied

    reader.arrays.ints = ring.arrays.ints.view(WriterRacesTheCopy)
    chunk = reader.read()
    # 4 and 5 overwrote slots 0 and 1 while the copy ran; slot 2 could be next: only record 3 is kept
    assert list(chunk.ints[:, R_K]) == [3] and reader.lost == 3
    assert list(reader.read().ints[:, R_K]) == [4, 5]
