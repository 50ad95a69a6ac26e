"""The unpaced loop's block of ticks: plant step, kernel tick, latch and ring record, n times in one call.

Unpaced there is no clock to wait for, so a phase (or the part of it the ring has room
for) runs inside numba, at the speed of ``rt_loop.law.batch.evaluate_law``; Python only
turns phases and applies the companion's frames between blocks. Each tick's record carries
its compute time (CLOCK_MONOTONIC around the fused tick) and zero lateness.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from hw_drivers.fused import sim_tick
from hw_drivers.spin_tick import monotonic_ns
from rt_loop.daemon.ring import SampleRing, put_sample
from rt_loop.law import kernel
from rt_loop.law._jit import keep_alive, kernel_jit
from rt_loop.law.compile import OFF_LAW
from sim_plant.state import PlantState


@kernel_jit
def run_ticks(
    plant: PlantState,
    law_i: NDArray[np.int32],
    law_f: NDArray[np.float64],
    sf: NDArray[np.float64],
    si: NDArray[np.int64],
    job_k: int,
    in_window: bool,
    u: NDArray[np.uint8],
    header: NDArray[np.int64],
    ints: NDArray[np.int64],
    floats: NDArray[np.float32],
    diag_out: NDArray[np.float64],
    lines_out: NDArray[np.uint8],
    k: int,
    job: int,
    phase: int,
    m_index: int,
    v3_index: int,
    n: int,
) -> None:
    """``n`` fused ticks (h_j index ``job_k``.., loop tick ``k``..), each recorded in the ring."""
    volts = plant.volts
    diag = plant.diag
    for step in range(n):
        start = monotonic_ns()
        sim_tick(plant, law_i, law_f, sf, si, job_k + step, in_window, u)
        done = monotonic_ns()
        put_sample(
            header,
            ints,
            floats,
            diag_out,
            lines_out,
            k + step,
            job,
            phase,
            0,
            done - start,
            False,
            sf,
            volts,
            u,
            diag,
            m_index,
            v3_index,
        )
    keep_alive(plant, volts, diag, law_i, law_f, sf, si, u, header, ints, floats, diag_out, lines_out)


def warm_up_run_ticks(plant: PlantState, n_extra: int, m_index: int, v3_index: int) -> None:
    """Compile (or load) ``run_ticks`` on a scratch copy of the plant and a scratch ring."""
    scratch = plant.scratch_copy()
    state = kernel.new_state()
    u = np.zeros(4, dtype=np.uint8)
    ring = SampleRing(n_extra, capacity=4).arrays
    tick: Any = run_ticks
    tick(
        scratch,
        OFF_LAW.law_i,
        OFF_LAW.law_f,
        state.f,
        state.i,
        0,
        False,
        u,
        ring.header,
        ring.ints,
        ring.floats,
        ring.diag,
        ring.lines,
        0,
        0,
        0,
        m_index,
        v3_index,
        2,
    )


__all__ = ["run_ticks", "warm_up_run_ticks"]
