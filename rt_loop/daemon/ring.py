"""The per-tick sample ring the tick thread writes and the companion reads, in shared memory.

One anonymous shared mapping (``mmap`` MAP_SHARED, created before the companion is forked,
so both processes see the same pages; a companion on a thread sees them too) holds a header
of counters and ``capacity`` fixed records: tick index, job sequence number, phase, wake
lateness, compute time, missed flag, Cp of the 16 taps (float32), the other analog channels
in volts (Pitot, auxiliaries), the 4 lines written and two plant diagnostics (C_mu terms).

Seqlock discipline: the writer fills record n in slot ``n % capacity`` and only then stores
``n + 1`` in ``H_WRITTEN`` (behind a release fence). A reader takes ``H_WRITTEN`` before
copying, copies, takes it again after: a record older than the second value minus the
capacity may have been overwritten during the copy and is dropped (and counted as lost).
The reader publishes how far it got in ``H_READ``; the unpaced loop waits on it instead of
overwriting what the companion has not read (no deadline there), a paced loop never waits.
"""

from __future__ import annotations

import mmap
from dataclasses import dataclass
from typing import Any

import numpy as np
from llvmlite import ir
from numba import types
from numba.extending import intrinsic
from numpy.typing import NDArray

from rt_loop.law import layout as L
from rt_loop.law._jit import kernel_jit, kernel_jit_inline

# header (int64 words)
H_WRITTEN = 0
"""Records completely written so far (the writer stores it last)."""
H_READ = 1
"""Records the reader has consumed (the reader stores it)."""
H_TICKS = 2
H_MISSED = 3
H_DAQ_ERRORS = 4
H_LATE_SAMPLES = 5
H_LONGEST_OP_NS = 6
"""Longest operation of the tick thread other than the tick itself (ns)."""
H_LINES = 7
"""The 4 lines last written, as bits (line e = bit e)."""
H_STATE = 8
H_LONGEST_OP_CPU_NS = 9
"""The tick thread's CPU time in its most CPU-hungry operation besides the tick (ns)."""
H_OPS = 10
"""Operations of the tick thread besides the tick (frames, steps, sends, housekeeping, ...)."""
H_OPS_OVER_TARGET = 11
"""Those of them that took longer than the 100 us target (``loop.OP_TARGET_NS``)."""
N_HEADER = 16

# integer columns of a record
R_K = 0
R_JOB = 1
R_PHASE = 2
R_LATENESS_NS = 3
R_COMPUTE_NS = 4
R_MISSED = 5
N_INT = 6

# phases in the record
PHASE_NONE = 0
PHASE_SETTLE = 1
PHASE_WINDOW = 2

N_DIAG = 2
"""Plant diagnostics per record: mass flux m and the v^3 term of C_mu (0 without the simulated plant)."""

DEFAULT_CAPACITY = 1 << 16
"""65536 records: 32 s at 2 kHz; the companion reads every few ms."""


@dataclass
class RingArrays:
    """Numpy views on the shared mapping: header, integer, float32, diagnostic and line columns."""

    header: NDArray[np.int64]
    ints: NDArray[np.int64]
    floats: NDArray[np.float32]
    diag: NDArray[np.float64]
    lines: NDArray[np.uint8]

    @property
    def capacity(self) -> int:
        """Records the ring holds."""
        return int(self.ints.shape[0])

    @property
    def n_extra(self) -> int:
        """Analog channels after the 16 sensors (Pitot, auxiliaries) in every record."""
        return int(self.floats.shape[1]) - L.NS


class SampleRing:
    """The shared mapping and its views; ``arrays`` is what the numba writer takes."""

    def __init__(self, n_extra: int, capacity: int = DEFAULT_CAPACITY) -> None:
        if capacity < 2:
            raise ValueError(f"ring capacity {capacity}: give at least 2 records")
        width = L.NS + n_extra
        sizes = [
            N_HEADER * 8,
            capacity * N_INT * 8,
            capacity * N_DIAG * 8,
            capacity * width * 4,
            capacity * L.NL,
        ]
        self._map = mmap.mmap(-1, sum(sizes), flags=mmap.MAP_SHARED)
        offsets = np.cumsum([0, *sizes])
        buffer = memoryview(self._map)
        self.arrays = RingArrays(
            header=np.frombuffer(buffer, np.int64, N_HEADER, int(offsets[0])),
            ints=np.frombuffer(buffer, np.int64, capacity * N_INT, int(offsets[1])).reshape(capacity, N_INT),
            diag=np.frombuffer(buffer, np.float64, capacity * N_DIAG, int(offsets[2])).reshape(
                capacity, N_DIAG
            ),
            floats=np.frombuffer(buffer, np.float32, capacity * width, int(offsets[3])).reshape(
                capacity, width
            ),
            lines=np.frombuffer(buffer, np.uint8, capacity * L.NL, int(offsets[4])).reshape(capacity, L.NL),
        )

    @property
    def capacity(self) -> int:
        """Records the ring holds."""
        return self.arrays.capacity

    def free(self) -> int:
        """Records the writer may add and the reader still trust (the slot being written is not)."""
        header = self.arrays.header
        return self.capacity - 1 - int(header[H_WRITTEN] - header[H_READ])


def _release_fence_typer(typingctx: Any) -> Any:
    """A release fence: stores before it are visible before stores after it (the seqlock's order)."""

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        builder.fence("release")
        return context.get_dummy_value()

    return types.none(), codegen


_release_fence: Any = intrinsic(_release_fence_typer)
_ = ir  # llvmlite types come in through the builder


@kernel_jit_inline
def put_sample(
    header: NDArray[np.int64],
    ints: NDArray[np.int64],
    floats: NDArray[np.float32],
    diag_out: NDArray[np.float64],
    lines_out: NDArray[np.uint8],
    k: int,
    job: int,
    phase: int,
    lateness_ns: int,
    compute_ns: int,
    missed: bool,
    sf: NDArray[np.float64],
    volts: NDArray[np.float64],
    u: NDArray[np.uint8],
    diag: NDArray[np.float64],
    m_index: int,
    v3_index: int,
) -> None:
    """Append one tick's record and publish it (the written count goes last)."""
    n = header[H_WRITTEN]
    slot = n % ints.shape[0]
    ints[slot, R_K] = k
    ints[slot, R_JOB] = job
    ints[slot, R_PHASE] = phase
    ints[slot, R_LATENESS_NS] = lateness_ns
    ints[slot, R_COMPUTE_NS] = compute_ns
    ints[slot, R_MISSED] = 1 if missed else 0
    for c in range(L.NS):
        floats[slot, c] = sf[L.F_CP + c]
    width = floats.shape[1]
    for c in range(L.NS, width):
        floats[slot, c] = volts[c] if c < volts.shape[0] else np.nan
    bits = 0
    for e in range(L.NL):
        lines_out[slot, e] = u[e]
        if u[e]:
            bits |= 1 << e
    if m_index >= 0:
        diag_out[slot, 0] = diag[m_index]
        diag_out[slot, 1] = diag[v3_index]
    else:
        diag_out[slot, 0] = 0.0
        diag_out[slot, 1] = 0.0
    header[H_TICKS] += 1
    if missed:
        header[H_MISSED] += 1
    header[H_LINES] = bits
    _release_fence()
    header[H_WRITTEN] = n + 1


@kernel_jit
def record_sample(
    header: NDArray[np.int64],
    ints: NDArray[np.int64],
    floats: NDArray[np.float32],
    diag_out: NDArray[np.float64],
    lines_out: NDArray[np.uint8],
    k: int,
    job: int,
    phase: int,
    lateness_ns: int,
    compute_ns: int,
    missed: bool,
    sf: NDArray[np.float64],
    volts: NDArray[np.float64],
    u: NDArray[np.uint8],
    diag: NDArray[np.float64],
    m_index: int,
    v3_index: int,
) -> None:
    """``put_sample`` as its own call (the tick thread's paced and three-call paths)."""
    put_sample(
        header,
        ints,
        floats,
        diag_out,
        lines_out,
        k,
        job,
        phase,
        lateness_ns,
        compute_ns,
        missed,
        sf,
        volts,
        u,
        diag,
        m_index,
        v3_index,
    )


@dataclass
class Chunk:
    """Records copied out of the ring, oldest first (columns as in the ring)."""

    ints: NDArray[np.int64]
    floats: NDArray[np.float32]
    diag: NDArray[np.float64]
    lines: NDArray[np.uint8]

    def __len__(self) -> int:
        return int(self.ints.shape[0])


def _copy_span(column: NDArray[Any], start: int, stop: int) -> NDArray[Any]:
    """Records ``start``..``stop`` of one ring column, copied (one or two slices: the ring wraps)."""
    capacity = column.shape[0]
    first = start % capacity
    count = stop - start
    if first + count <= capacity:
        return column[first : first + count].copy()
    return np.concatenate((column[first:], column[: count - (capacity - first)]))


class RingReader:
    """The companion's cursor on the ring: ``read`` copies what is new; ``lost``: records overwritten."""

    def __init__(self, arrays: RingArrays) -> None:
        self.arrays = arrays
        self.position = int(arrays.header[H_WRITTEN])
        self.lost = 0

    def read(self, limit: int = 1 << 15) -> Chunk:
        """Copy up to ``limit`` new records (seqlock: drop any the writer may have overwritten meanwhile)."""
        a = self.arrays
        capacity = a.capacity
        written = int(a.header[H_WRITTEN])
        start = max(self.position, written - capacity + 1)
        self.lost += start - self.position
        stop = min(written, start + limit)
        chunk = Chunk(*(_copy_span(column, start, stop) for column in (a.ints, a.floats, a.diag, a.lines)))
        after = int(a.header[H_WRITTEN])
        valid_from = after - capacity + 1
        if start < valid_from:
            drop = min(valid_from - start, stop - start)
            self.lost += drop
            chunk = Chunk(chunk.ints[drop:], chunk.floats[drop:], chunk.diag[drop:], chunk.lines[drop:])
        self.position = stop
        a.header[H_READ] = stop
        return chunk

    @property
    def behind(self) -> int:
        """Records written but not read yet."""
        return int(self.arrays.header[H_WRITTEN]) - self.position


__all__ = [
    "DEFAULT_CAPACITY",
    "H_DAQ_ERRORS",
    "H_LATE_SAMPLES",
    "H_LINES",
    "H_LONGEST_OP_CPU_NS",
    "H_LONGEST_OP_NS",
    "H_MISSED",
    "H_OPS",
    "H_OPS_OVER_TARGET",
    "H_READ",
    "H_STATE",
    "H_TICKS",
    "H_WRITTEN",
    "PHASE_NONE",
    "PHASE_SETTLE",
    "PHASE_WINDOW",
    "R_COMPUTE_NS",
    "R_JOB",
    "R_K",
    "R_LATENESS_NS",
    "R_MISSED",
    "Chunk",
    "RingArrays",
    "RingReader",
    "SampleRing",
    "put_sample",
    "record_sample",
]
