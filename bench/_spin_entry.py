"""``spin_tick`` through numba's compiled entry, a benchmarked alternative the paced loop does not use.

The entry (the C wrapper of the one specialization ``warm_up_spin_tick`` compiles) skips the
per-call type dispatch, which for a ``PlantState`` is a Python attribute lookup behind a caught
exception: about 2 us with the cold caches of a paced tick. It does not check types, and with it
the paced loop missed more deadlines in ``bench/loop.py`` (docs/performance.md, "The plant's
state as one structure"), so the loop calls ``spin_tick`` through the dispatcher.
"""

from __future__ import annotations

from typing import Any

import numba
import numpy as np

from hw_drivers.spin_tick import new_times, spin_tick
from rt_loop.law import kernel
from rt_loop.law.compile import OFF_LAW
from sim_plant.state import PlantState


def spin_tick_entry(plant: PlantState | None) -> Any:
    """numba's compiled entry of ``spin_tick`` for the loop's argument types (the dispatcher without one)."""
    if plant is None:
        return spin_tick
    state = kernel.new_state()
    lines = np.zeros(4, dtype=np.uint8)
    example = (plant, OFF_LAW.law_i, OFF_LAW.law_f, state.f, state.i, 0, False, lines, 0, new_times())
    typeof: Any = numba.typeof
    compiled = spin_tick.overloads.get(tuple(typeof(a) for a in example))  # type: ignore[attr-defined]
    return spin_tick if compiled is None else compiled.entry_point


__all__ = ["spin_tick_entry"]
