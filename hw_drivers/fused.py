"""One numba call per tick on the simulated plant: plant step, kernel tick and output latch together.

Measured on the 2-core VM (docs/performance.md): sleep-then-spin ticks cost about 14 us p50
as three calls (read_into, tick, write) and about 6.5 us fused, because each call after a
sleep starts with cold caches. Used for law jobs on a multiple-input ``SimulatedDaq``; a replay
or any other DAQ takes the three-call path. The plant travels as one ``sim_plant.PlantState``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from hw_drivers.sim_daq import SimulatedDaq, simulated_read
from rt_loop.law import kernel
from rt_loop.law._jit import keep_alive, kernel_jit
from rt_loop.law.compile import OFF_LAW
from sim_plant.state import PlantState


@kernel_jit
def sim_tick(
    plant: PlantState,
    law_i: NDArray[np.int32],
    law_f: NDArray[np.float64],
    sf: NDArray[np.float64],
    si: NDArray[np.int64],
    k: int,
    in_window: bool,
    u: NDArray[np.uint8],
) -> None:
    """``SimulatedDaq.read_into``, ``kernel.tick`` and ``SimulatedDaq.write`` as one call."""
    simulated_read(plant)
    volts = plant.volts
    latch = plant.latch
    kernel.tick(law_i, law_f, sf, si, volts, k, in_window, u)
    for e in range(latch.shape[0]):
        latch[e] = 1 if u[e] else 0
    keep_alive(plant, volts, latch, law_i, law_f, sf, si, u)


def fused_arguments(daq: object, volts: NDArray[np.float64]) -> PlantState | None:
    """The plant ``sim_tick`` steps (the DAQ's arrays, read into ``volts``), or None if not fusable."""
    if not isinstance(daq, SimulatedDaq) or not daq.multi_input:
        return None
    return daq.fused_state(volts)


def warm_up_fused(plant: PlantState) -> None:
    """Compile (or load) ``sim_tick`` before deadlines matter, on a scratch copy of the plant."""
    state = kernel.new_state()
    u = np.zeros(4, dtype=np.uint8)
    tick: Any = sim_tick
    tick(plant.scratch_copy(), OFF_LAW.law_i, OFF_LAW.law_f, state.f, state.i, 0, False, u)


__all__ = ["fused_arguments", "sim_tick", "warm_up_fused"]
