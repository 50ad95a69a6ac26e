"""Start-up compiles every specialization the tick calls: the first real ticks compile nothing."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numba
import numpy as np

from hw_drivers.fused import fused_arguments, sim_tick
from hw_drivers.sim_daq import SimulatedDaq
from hw_drivers.spin_tick import spin_tick
from rt_loop.law import kernel
from tests.unit.rt_loop.daemon.daemon_fakes import ALWAYS_ON, RIG, evaluate, hello_and_baseline, make_daemon

KERNELS: dict[str, Any] = {"spin_tick": spin_tick, "sim_tick": sim_tick, "tick": kernel.tick}


def _signatures() -> dict[str, int]:
    return {name: len(function.signatures) for name, function in KERNELS.items()}


def test___scratch_copy___keeps_the_numba_type_and_shares_no_array() -> None:
    daq = SimulatedDaq(RIG, seed=1)
    daq.start()
    plant = fused_arguments(daq, np.zeros(16))
    assert plant is not None
    assert any(not a.flags.writeable for a in plant.arrays), "the plant's normal table is read-only"
    copy = plant.scratch_copy()
    typeof: Any = numba.typeof
    assert typeof(copy) == typeof(plant)
    assert [typeof(a) for a in copy.arrays] == [typeof(a) for a in plant.arrays]
    assert all(c is not a and np.array_equal(c, a) for c, a in zip(copy.arrays, plant.arrays, strict=True))


def test___paced_loop_on_the_simulated_plant___compiles_nothing_after_start(tmp_path: Path) -> None:
    daemon = make_daemon(
        tmp_path,
        daq=SimulatedDaq(RIG, seed=2),
        paced=True,
        realtime=False,
        max_missed_per_window=1_000_000,  # a shared test machine misses deadlines; not the point here
        fault_missed_per_window=1_000_000,
    )
    try:
        after_start = _signatures()
        hello_and_baseline(daemon)
        evaluate(daemon, ALWAYS_ON, "e", window_s=0.05)
        assert _signatures() == after_start, "a kernel compiled a new specialization after start-up"
        assert daemon.clock == "software" and daemon.fused is not None
    finally:
        daemon.shutdown()
