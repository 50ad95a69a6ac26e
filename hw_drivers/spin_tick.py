"""Spin to the deadline and run the fused simulated tick in the same numba call.

The loop sleeps until shortly before the deadline and enters ``spin_tick``, which prefetches
the working set of the coming tick, spins on CLOCK_MONOTONIC to the deadline and runs
``fused.sim_tick``; no Python or dispatcher code lies between the wake and the tick. The clock
is read through a ``clock_gettime`` call declared by symbol name (no process addresses), so
numba's on-disk cache stays valid across processes.
"""

from __future__ import annotations

import sys
import time
from typing import Any

import numpy as np
from llvmlite import ir
from numba import types
from numba.core import cgutils as _cgutils
from numba.extending import intrinsic
from numpy.typing import NDArray

from hw_drivers.fused import sim_tick
from rt_loop.law import kernel
from rt_loop.law._jit import keep_alive, kernel_jit, kernel_jit_inline
from rt_loop.law.compile import OFF_LAW
from sim_plant.rng import LANE_MASK, XORSHIFT_MULTIPLIER, xorshift_next
from sim_plant.state import PlantState

if sys.platform != "linux":  # pragma: no cover - the loop runs on Linux only
    raise ImportError("hw_drivers.spin_tick reads CLOCK_MONOTONIC through glibc's clock_gettime (Linux only)")

CLOCK_MONOTONIC: int = time.CLOCK_MONOTONIC
"""The clock ``time.perf_counter_ns`` reads on Linux."""

T_WAKE = 0
"""Index of the wake time (ns, CLOCK_MONOTONIC) in the ``times`` array ``spin_tick`` fills."""
T_DONE = 1
"""Index of the time the tick finished (ns, CLOCK_MONOTONIC)."""
N_TIMES = 2

PLANT_WORDS_PER_STEP = 10
"""Noise words ``sim_plant.model.plant_step`` draws per sample (wake 2, taps 4, electronics 4)."""

_CACHE_LINE_BYTES = 64

cgutils: Any = _cgutils  # numba's code-generation helpers are untyped


def _clock_monotonic_ns_typer(typingctx: Any) -> Any:
    """int64 nanoseconds of CLOCK_MONOTONIC: glibc's clock_gettime (vDSO) on a stack timespec."""

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        i32 = ir.IntType(32)
        i64 = ir.IntType(64)
        c_long = context.get_value_type(types.intp)  # time_t and long are 64 bits on Linux x86-64/arm64
        timespec = ir.LiteralStructType([c_long, c_long])
        fnty = ir.FunctionType(i32, [i32, timespec.as_pointer()])
        clock_gettime = cgutils.get_or_insert_function(builder.module, fnty, "clock_gettime")
        spec = cgutils.alloca_once(builder, timespec)
        builder.call(clock_gettime, [ir.Constant(i32, CLOCK_MONOTONIC), spec])
        seconds = builder.load(cgutils.gep_inbounds(builder, spec, 0, 0))
        nanoseconds = builder.load(cgutils.gep_inbounds(builder, spec, 0, 1))
        return builder.add(builder.mul(seconds, ir.Constant(i64, 1_000_000_000)), nanoseconds)

    return types.int64(), codegen


def _prefetch_typer(typingctx: Any, array: Any, offset: Any) -> Any:
    """A read prefetch (``llvm.prefetch`` into L1) of byte ``offset`` of ``array``'s data; changes nothing."""
    if not isinstance(array, types.Array) or not isinstance(offset, types.Integer):
        return None

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        view = context.make_array(signature.args[0])(context, builder, args[0])
        i8p = ir.IntType(8).as_pointer()
        i32 = ir.IntType(32)
        address = builder.gep(builder.bitcast(view.data, i8p), [args[1]])
        fnty = ir.FunctionType(ir.VoidType(), [i8p, i32, i32, i32])
        prefetch = builder.module.declare_intrinsic("llvm.prefetch", [i8p], fnty)
        # read (0), locality 3 (keep in every level: prefetcht0), data cache (1)
        builder.call(prefetch, [address, i32(0), i32(3), i32(1)])
        return context.get_dummy_value()

    return types.none(array, offset), codegen


_clock_monotonic_ns: Any = intrinsic(_clock_monotonic_ns_typer)
_prefetch: Any = intrinsic(_prefetch_typer)


@kernel_jit
def monotonic_ns() -> int:
    """CLOCK_MONOTONIC in ns from nopython code: the clock of ``time.perf_counter_ns``."""
    now: int = _clock_monotonic_ns()
    return now


@kernel_jit_inline
def _prefetch_all(array: NDArray[Any]) -> None:
    """Prefetch every cache line of a contiguous array."""
    for offset in range(0, array.nbytes, _CACHE_LINE_BYTES):
        _prefetch(array, offset)


@kernel_jit_inline
def _prefetch_noise(table: NDArray[np.float64], rng: NDArray[np.uint64]) -> None:
    """Prefetch the normal-table entries the plant's next step will draw (its generator, not advanced)."""
    word = rng[0]
    for _ in range(PLANT_WORDS_PER_STEP):
        word = xorshift_next(word)
        out = word * XORSHIFT_MULTIPLIER
        for lane in range(4):
            index = np.int64((out >> np.uint64(16 * lane)) & LANE_MASK)
            _prefetch(table, index * table.itemsize)


@kernel_jit
def spin_tick(
    plant: PlantState,
    law_i: NDArray[np.int32],
    law_f: NDArray[np.float64],
    sf: NDArray[np.float64],
    si: NDArray[np.int64],
    k: int,
    in_window: bool,
    u: NDArray[np.uint8],
    deadline_ns: int,
    times: NDArray[np.int64],
) -> None:
    """Prefetch, spin to ``deadline_ns`` (CLOCK_MONOTONIC), run ``sim_tick``; ``times`` gets wake and done.

    Entered at or after the deadline it ticks at once (wake = entry time, no prefetch).
    """
    if times.shape[0] < N_TIMES:
        raise ValueError("spin_tick: times must be int64[2] (wake_ns, done_ns)")
    now: int = _clock_monotonic_ns()
    if now < deadline_ns:
        _prefetch_all(plant.pf)
        _prefetch_all(plant.shapes)
        _prefetch_all(plant.xf)
        _prefetch_all(plant.xi)
        _prefetch_all(plant.rng)
        _prefetch_all(plant.latch)
        _prefetch_all(plant.cp)
        _prefetch_all(plant.diag)
        _prefetch_all(plant.conversion)
        _prefetch_all(plant.volts)
        _prefetch_all(law_i)
        _prefetch_all(law_f)
        _prefetch_all(sf)
        _prefetch_all(si)
        _prefetch_all(u)
        _prefetch_noise(plant.table, plant.rng)
        while now < deadline_ns:
            now = _clock_monotonic_ns()
    times[T_WAKE] = now
    sim_tick(plant, law_i, law_f, sf, si, k, in_window, u)
    times[T_DONE] = _clock_monotonic_ns()
    keep_alive(plant, law_i, law_f, sf, si, u, times)


def new_times() -> NDArray[np.int64]:
    """The preallocated output of ``spin_tick``: int64[2] (wake_ns, done_ns)."""
    return np.zeros(N_TIMES, dtype=np.int64)


def warm_up_spin_tick(plant: PlantState) -> None:
    """Compile (or load) ``spin_tick`` before deadlines matter, on a scratch copy of the plant.

    ``plant`` is what ``fused.fused_arguments`` returns; both the early (prefetch and spin)
    and the late path run once.
    """
    scratch = plant.scratch_copy()
    state = kernel.new_state()
    u = np.zeros(4, dtype=np.uint8)
    times = new_times()
    tick: Any = spin_tick
    for ahead_ns in (20_000, -1):
        deadline = time.perf_counter_ns() + ahead_ns
        tick(scratch, OFF_LAW.law_i, OFF_LAW.law_f, state.f, state.i, 0, False, u, deadline, times)


__all__ = [
    "CLOCK_MONOTONIC",
    "N_TIMES",
    "PLANT_WORDS_PER_STEP",
    "T_DONE",
    "T_WAKE",
    "monotonic_ns",
    "new_times",
    "spin_tick",
    "warm_up_spin_tick",
]
