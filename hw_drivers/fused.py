"""One numba call per tick on the simulated plant: plant step, kernel tick and output latch together.

Measured on the 2-core VM (docs/performance.md): sleep-then-spin ticks cost about 14 us p50
as three calls (read_into, tick, write) and about 6.5 us fused, because each call after a
sleep starts with cold caches. Used for law jobs on a multiple-input ``SimulatedDaq``; a replay
or any other DAQ takes the three-call path.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from hw_drivers.sim_daq import SimulatedDaq, simulated_read
from rt_loop.law import kernel
from rt_loop.law._jit import kernel_jit
from rt_loop.law.compile import OFF_LAW


@kernel_jit
def sim_tick(
    pf: NDArray[np.float64],
    shapes: NDArray[np.float64],
    table: NDArray[np.float64],
    xf: NDArray[np.float64],
    xi: NDArray[np.int64],
    rng: NDArray[np.uint64],
    latch: NDArray[np.uint8],
    cp: NDArray[np.float64],
    diag: NDArray[np.float64],
    conversion: NDArray[np.float64],
    volts: NDArray[np.float64],
    law_i: NDArray[np.int32],
    law_f: NDArray[np.float64],
    sf: NDArray[np.float64],
    si: NDArray[np.int64],
    k: int,
    in_window: bool,
    u: NDArray[np.uint8],
) -> None:
    """``SimulatedDaq.read_into``, ``kernel.tick`` and ``SimulatedDaq.write`` as one call."""
    simulated_read(pf, shapes, table, xf, xi, rng, latch, cp, diag, conversion, volts)
    kernel.tick(law_i, law_f, sf, si, volts, k, in_window, u)
    for e in range(latch.shape[0]):
        latch[e] = 1 if u[e] else 0


def fused_arguments(daq: object, volts: NDArray[np.float64]) -> tuple[Any, ...] | None:
    """The plant's live arrays for ``sim_tick`` (then law arrays, k, in_window, u), or None if not fusable."""
    if not isinstance(daq, SimulatedDaq) or not daq.multi_input:
        return None
    shared = daq.fused_arguments()
    a = shared.arrays
    return (
        a.pf,
        a.shapes,
        a.table,
        a.xf,
        a.xi,
        a.rng,
        shared.latch,
        shared.cp,
        shared.diag,
        shared.conversion,
        volts,
    )


def scratch_copies(arguments: tuple[Any, ...]) -> tuple[Any, ...]:
    """Copies of the fused arguments with the same numba types (read-only stays read-only).

    numba compiles one specialization per argument type, and a read-only array is another type:
    a writable copy of the plant's read-only normal table would warm up a specialization the
    loop never calls, and the first real tick would then compile for seconds.
    """
    copies = []
    for a in arguments:
        copy = np.copy(a)
        copy.setflags(write=a.flags.writeable)
        copies.append(copy)
    return tuple(copies)


def warm_up_fused(arguments: tuple[Any, ...]) -> None:
    """Compile (or load) ``sim_tick`` before deadlines matter, on scratch copies of the plant arrays."""
    scratch = scratch_copies(arguments)
    state = kernel.new_state()
    u = np.zeros(4, dtype=np.uint8)
    tick: Any = sim_tick
    tick(*scratch, OFF_LAW.law_i, OFF_LAW.law_f, state.f, state.i, 0, False, u)


__all__ = ["fused_arguments", "scratch_copies", "sim_tick", "warm_up_fused"]
