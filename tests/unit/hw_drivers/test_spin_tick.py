"""spin_tick: the nopython CLOCK_MONOTONIC, the same tick as sim_tick, wake/done times, no allocations."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from bench._laws import law_a, law_b
from bench._spin_entry import spin_tick_entry
from hw_drivers.fused import fused_arguments, sim_tick, warm_up_fused
from hw_drivers.sim_daq import SimulatedDaq
from hw_drivers.spin_tick import (
    T_DONE,
    T_WAKE,
    monotonic_ns,
    new_times,
    spin_tick,
    warm_up_spin_tick,
)
from protocol.law import LawSpec
from protocol.rig import RigConfig
from rt_loop.law import kernel
from rt_loop.law.compile import CompiledLaw, compile_law

ROOT = Path(__file__).resolve().parents[3]
RIG = RigConfig.model_validate({})
TICKS = 3000

# four outputs, each a sum of two harmonics (h1..h9 are sin(2 pi k / P_j), P_j = 200 ... 4 samples)
PERIODIC = LawSpec(
    instructions=[(0, 1, 0, 9), (2, 3, 1, 10), (4, 5, 0, 11), (6, 7, 1, 12), (8, 13, 2, 12)],
    constants=[0.3],
    inputs=[f"h{j}" for j in range(1, 10)],
    n_outputs=4,
)

spin: Any = spin_tick
fused: Any = sim_tick


class Rig:
    """A started simulated plant, its fused arguments and a kernel state."""

    def __init__(self, seed: int) -> None:
        self.volts = np.zeros(RIG.n_analog)
        self.daq = SimulatedDaq(RIG, seed=seed)
        self.daq.start()
        arguments = fused_arguments(self.daq, self.volts)
        assert arguments is not None
        self.arguments = arguments
        self.state = kernel.new_state()
        self.u = np.zeros(4, dtype=np.uint8)

    def snapshot(self) -> list[bytes]:
        """Every array the tick mutates, as raw bytes (bit-exact, NaN included)."""
        return [a.tobytes() for a in (*self.arguments.arrays, self.state.f, self.state.i, self.u)]


@pytest.fixture(scope="module", autouse=True)
def _warm() -> None:
    warm_up_fused(Rig(0).arguments)
    warm_up_spin_tick(Rig(0).arguments)


def test___numba_clock___lies_between_two_perf_counter_readings() -> None:
    for _ in range(2000):
        before = time.perf_counter_ns()
        now = monotonic_ns()
        after = time.perf_counter_ns()
        assert before <= now <= after


@pytest.mark.parametrize("spec", [law_a(), law_b(), PERIODIC], ids=["feedback_a", "morlet_b", "periodic"])
def test___spin_tick___is_bit_identical_to_sim_tick(spec: LawSpec) -> None:
    law: CompiledLaw = compile_law(spec)
    reference, spun = Rig(11), Rig(11)
    times = new_times()
    commands_ref = np.empty((TICKS, 4), dtype=np.uint8)
    commands_spin = np.empty((TICKS, 4), dtype=np.uint8)
    cp_ref = np.empty((TICKS, 16))
    cp_spin = np.empty((TICKS, 16))
    for k in range(TICKS):
        in_window = k >= TICKS // 3
        fused(
            reference.arguments,
            law.law_i,
            law.law_f,
            reference.state.f,
            reference.state.i,
            k,
            in_window,
            reference.u,
        )
        # alternate the prefetch-and-spin path (deadline 2 us ahead) and the late path
        deadline = time.perf_counter_ns() + (2000 if k % 2 else -1)
        spin(
            spun.arguments,
            law.law_i,
            law.law_f,
            spun.state.f,
            spun.state.i,
            k,
            in_window,
            spun.u,
            deadline,
            times,
        )
        commands_ref[k] = reference.u
        commands_spin[k] = spun.u
        cp_ref[k] = reference.daq.cp
        cp_spin[k] = spun.daq.cp
    assert commands_ref.tobytes() == commands_spin.tobytes()
    assert cp_ref.tobytes() == cp_spin.tobytes()
    assert reference.snapshot() == spun.snapshot()
    assert commands_ref.any() and not commands_ref.all()  # the law switches: the comparison means something
    assert kernel.window_stats(reference.state) == kernel.window_stats(spun.state)


def test___entered_early___wakes_at_or_after_the_deadline() -> None:
    rig = Rig(2)
    law = compile_law(law_a())
    times = new_times()
    for k in range(20):
        deadline = time.perf_counter_ns() + 300_000
        spin(rig.arguments, law.law_i, law.law_f, rig.state.f, rig.state.i, k, True, rig.u, deadline, times)
        after = time.perf_counter_ns()
        assert deadline <= times[T_WAKE] <= times[T_DONE] <= after


def test___entered_late___ticks_at_once_with_wake_at_entry() -> None:
    rig = Rig(3)
    law = compile_law(law_a())
    times = new_times()
    for k in range(20):
        before = time.perf_counter_ns()
        deadline = before - 1_000_000
        spin(rig.arguments, law.law_i, law.law_f, rig.state.f, rig.state.i, k, True, rig.u, deadline, times)
        after = time.perf_counter_ns()
        assert before <= times[T_WAKE] <= times[T_DONE] <= after


def test___short_times_array___is_rejected_before_anything_changes() -> None:
    rig = Rig(4)
    law = compile_law(law_a())
    before = rig.snapshot()
    with pytest.raises(ValueError, match="times must be int64"):
        spin(
            rig.arguments,
            law.law_i,
            law.law_f,
            rig.state.f,
            rig.state.i,
            0,
            True,
            rig.u,
            0,
            np.zeros(1, dtype=np.int64),
        )
    assert rig.snapshot() == before


NRT_SCRIPT = textwrap.dedent(
    """
    import numba, numpy as np
    from numba.core.runtime import rtsys
    from bench._laws import law_a
    from hw_drivers.sim_daq import SimulatedDaq
    from protocol.rig import RigConfig
    from rt_loop.law import kernel
    from rt_loop.law.compile import compile_law
    from hw_drivers.fused import fused_arguments
    from hw_drivers.spin_tick import monotonic_ns, spin_tick, warm_up_spin_tick

    @numba.njit
    def driver(a, law_i, law_f, f, i, u, times, n, ahead_ns):
        for k in range(n):
            deadline = monotonic_ns() + ahead_ns
            spin_tick(a, law_i, law_f, f, i, k, True, u, deadline, times)

    daq = SimulatedDaq(RigConfig.model_validate({}), seed=5)
    daq.start()
    a = fused_arguments(daq, np.zeros(16))
    warm_up_spin_tick(a)
    law = compile_law(law_a())
    state = kernel.new_state()
    u = np.zeros(4, dtype=np.uint8)
    times = np.zeros(2, dtype=np.int64)
    for ahead_ns in (-1, 1000):
        driver(a, law.law_i, law.law_f, state.f, state.i, u, times, 10, ahead_ns)
        counts = []
        for n in (10, 20_000):
            before = rtsys.get_allocation_stats()
            driver(a, law.law_i, law.law_f, state.f, state.i, u, times, n, ahead_ns)
            after = rtsys.get_allocation_stats()
            counts.append((after.alloc - before.alloc, after.free - before.free))
        print(counts[0][0], counts[1][0], counts[0][1], counts[1][1])
    """
)


def test___jitted_driver___nrt_allocations_do_not_grow_with_calls() -> None:
    env = {**os.environ, "NUMBA_NRT_STATS": "1", "PYTHONPATH": str(ROOT)}
    done = subprocess.run(
        [sys.executable, "-c", NRT_SCRIPT], env=env, cwd=ROOT, capture_output=True, text=True, timeout=240
    )
    assert done.returncode == 0, done.stderr
    rows = [list(map(int, line.split())) for line in done.stdout.split("\n") if line.strip()]
    assert len(rows) == 2
    for alloc_10, alloc_many, free_10, free_many in rows:
        assert alloc_10 == alloc_many, rows
        assert free_10 == free_many, rows


def test___per_call_from_python___allocated_blocks_stay_flat() -> None:
    rig = Rig(6)
    law = compile_law(law_a())
    times = new_times()
    a, law_i, law_f, f, i, u = rig.arguments, law.law_i, law.law_f, rig.state.f, rig.state.i, rig.u
    for k in range(2000):
        spin(a, law_i, law_f, f, i, k, True, u, -1, times)
    before = sys.getallocatedblocks()
    for k in range(50_000):
        spin(a, law_i, law_f, f, i, k, True, u, -1, times)
    after = sys.getallocatedblocks()
    assert after - before < 50, (before, after)


CACHE_SCRIPT = textwrap.dedent(
    """
    import time, numpy as np
    from hw_drivers.sim_daq import SimulatedDaq
    from protocol.rig import RigConfig
    from hw_drivers.fused import fused_arguments
    from hw_drivers.spin_tick import monotonic_ns, spin_tick, warm_up_spin_tick

    daq = SimulatedDaq(RigConfig.model_validate({}), seed=5)
    a = fused_arguments(daq, np.zeros(16))
    warm_up_spin_tick(a)
    before = time.perf_counter_ns()
    now = monotonic_ns()
    after = time.perf_counter_ns()
    stats = spin_tick.stats
    print(sum(stats.cache_hits.values()), sum(stats.cache_misses.values()), int(before <= now <= after))
    """
)


def test___spin_tick___loads_from_the_disk_cache_in_a_new_process() -> None:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    rows = []
    for _ in range(2):  # the first run fills the cache if this checkout has not yet compiled it
        done = subprocess.run(
            [sys.executable, "-c", CACHE_SCRIPT],
            env=env,
            cwd=ROOT,
            capture_output=True,
            text=True,
            timeout=240,
        )
        assert done.returncode == 0, done.stderr
        rows.append(list(map(int, done.stdout.split())))
    hits, misses, clock_ok = rows[1]
    assert (hits, misses, clock_ok) == (1, 0, 1), rows


def test___spin_tick_entry___is_the_compiled_tick_and_bit_identical_to_the_dispatcher() -> None:
    law = compile_law(law_a())
    dispatched, entered = Rig(12), Rig(12)
    entry: Any = spin_tick_entry(entered.arguments)
    assert entry is not spin_tick and callable(entry), "warm-up compiled the loop's specialization"
    times = new_times()
    for k in range(500):
        deadline = time.perf_counter_ns() + (2000 if k % 2 else -1)
        for rig, call in ((dispatched, spin), (entered, entry)):
            state = rig.state
            call(rig.arguments, law.law_i, law.law_f, state.f, state.i, k, k > 100, rig.u, deadline, times)
    assert dispatched.snapshot() == entered.snapshot()
    assert kernel.window_stats(dispatched.state) == kernel.window_stats(entered.state)


def test___spin_tick_entry___without_a_fused_plant___is_the_dispatcher() -> None:
    assert spin_tick_entry(None) is spin_tick
