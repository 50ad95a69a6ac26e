"""Plant and unpaced-evaluation speed: ns per plant step, ms per 10 s evaluation.

Prints ``name: value`` lines (best of ``--repeats`` runs, after a warm-up):
plant_step_ns_single / _multi (one sample under the St_H 6.6, 33 % forcing, inside a
jitted loop), evaluation_10s_ms (1 s rest, 0.5 s settle, 10 s window of the paper's best
SIMFF law H(h5/h8 - 0.622)), evaluation_10s_law_a_ms (the same with the foundation's
30-instruction law (a) on s'1..s'12, bench/_laws.py), plus the plant-only share of an
evaluation and the real-time factors (simulated seconds per wall second).

The plant's arrays travel as one ``sim_plant.PlantState``; ``*_before`` figures time the old
form (eleven arrays per call, bench/_plant_before.py) in the same run, interleaved, and
``*_ratio_vs_before`` is after / before (below 1: the structure is cheaper):
sim_tick_call_ns and spin_tick_call_ns (one call from Python, back to back, deadline past),
spin_tick_paced_call_* (wall time of a call entered late after a sleep: cold caches),
spin_tick_paced_compute_* (done - wake of a call entered 100 us early, as the loop does),
``*_entry`` the same through ``spin_tick_entry`` (``bench/_spin_entry.py``: the compiled entry,
which the paced loop does not use),
run_ticks_ns_per_tick (the unpaced loop's numba block, 4096 ticks a call) and
evaluate_ns_per_tick (``rt_loop.law.batch._evaluate``, 11.5 s timeline).

    python bench/plant.py [--repeats 5] [--steps 200000] [--paced-ticks 8000]
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numba
import numpy as np
from numpy.typing import NDArray

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench import _plant_before as before
from bench._laws import law_a
from bench._spin_entry import spin_tick_entry
from hw_drivers.fused import sim_tick
from hw_drivers.sim_daq import SimulatedDaq
from hw_drivers.spin_tick import T_DONE, T_WAKE, new_times, spin_tick, warm_up_spin_tick
from protocol.law import OPCODE, LawSpec
from protocol.timeline import PhaseTicks
from rt_loop.daemon.ring import SampleRing
from rt_loop.daemon.unpaced import run_ticks
from rt_loop.law.batch import N_BACC, Timeline, _evaluate, evaluate_law
from rt_loop.law.compile import OFF_LAW, compile_law
from rt_loop.law.kernel import new_state as new_kernel_state
from sim_plant import layout as L
from sim_plant.config import PlantConfig
from sim_plant.model import plant_step
from sim_plant.openloop import PeriodicCase, evaluate_pattern
from sim_plant.plant import Plant, new_plant_state
from sim_plant.state import PlantState

SIMFF = LawSpec(
    instructions=[(0, 1, OPCODE["/"], 2), (2, 3, OPCODE["-"], 2)], constants=[0.622], inputs=["h5", "h8"]
)
TIMELINE = Timeline(rest_s=1.0, settle_s=0.5, window_s=10.0)
SIMULATED_S = TIMELINE.rest_s + TIMELINE.settle_s + TIMELINE.window_s


_step_before: Any = before.plant_step_before
_evaluate_before: Any = before.evaluate_before


@numba.njit(cache=False)
def _drive(state, n):
    u = state.latch
    for k in range(n):
        on = 1 if k % 6 < 2 else 0
        for e in range(4):
            u[e] = on
        plant_step(state)
    return state.cp[0]


@numba.njit(cache=False)
def _drive_before(pf, shapes, table, xf, xi, rng, u, y, diag, n):
    for k in range(n):
        on = 1 if k % 6 < 2 else 0
        for e in range(4):
            u[e] = on
        _step_before(pf, shapes, table, xf, xi, rng, u, y, diag)
    return y[0]


def interleaved_best(calls: dict[str, Callable[[], object]], rounds: int) -> dict[str, float]:
    """Best time (ns, the thread's CPU time: robust to a loaded machine) of each call over ``rounds``
    rounds, the calls taking turns."""
    for call in calls.values():
        call()
    best = dict.fromkeys(calls, np.inf)
    for _ in range(rounds):
        for name, call in calls.items():
            start = time.thread_time_ns()
            call()
            best[name] = min(best[name], time.thread_time_ns() - start)
    return best


def plant_step_ns(multi: bool, steps: int, repeats: int) -> tuple[float, float]:
    """Best ns per plant step (structure, then the old nine arrays) over ``steps`` forced samples."""
    new = Plant(seed=0, multi_input=multi).state
    old = Plant(seed=0, multi_input=multi).state.arrays[:9]
    drive: Any = _drive
    drive_before: Any = _drive_before
    calls = {"new": lambda: drive(new, steps), "old": lambda: drive_before(*old, steps)}
    best = interleaved_best(calls, repeats)
    return best["new"] / steps, best["old"] / steps


def _fused() -> tuple[PlantState, PlantState, Any, Any, NDArray[np.uint8], NDArray[np.int64]]:
    """Two simulated plants on the same seed (one per form), law (a), a kernel state, lines, times."""
    states = []
    for _ in range(2):
        daq = SimulatedDaq(seed=1)
        daq.start()
        states.append(daq.fused_state(np.zeros(daq.n_analog)))
    return states[0], states[1], compile_law(law_a()), new_kernel_state(), np.zeros(4, np.uint8), new_times()


def call_ns(calls_per_round: int, rounds: int) -> dict[str, float]:
    """ns per call from Python of sim_tick and spin_tick (deadline past), structure vs eleven arrays."""
    new, old_state, law, ks, u, times = _fused()
    old = before.arguments(old_state)
    li, lf, sf, si = law.law_i, law.law_f, ks.f, ks.i
    tick: Any = sim_tick
    spin: Any = spin_tick
    tick_before: Any = before.sim_tick_before
    spin_before: Any = before.spin_tick_before
    warm_up_spin_tick(new)
    entry: Any = spin_tick_entry(new)

    def repeat(call: Callable[[], object]) -> Callable[[], None]:
        def run() -> None:
            for _ in range(calls_per_round):
                call()

        return run

    best = interleaved_best(
        {
            "sim_tick": repeat(lambda: tick(new, li, lf, sf, si, 0, True, u)),
            "sim_tick_before": repeat(lambda: tick_before(*old, li, lf, sf, si, 0, True, u)),
            "spin_tick": repeat(lambda: spin(new, li, lf, sf, si, 0, True, u, 0, times)),
            "spin_tick_before": repeat(lambda: spin_before(*old, li, lf, sf, si, 0, True, u, 0, times)),
            "spin_tick_entry": repeat(lambda: entry(new, li, lf, sf, si, 0, True, u, 0, times)),
        },
        rounds,
    )
    return {name: value / calls_per_round for name, value in best.items()}


def paced_us(ticks: int) -> dict[str, dict[str, tuple[float, float]]]:
    """p50/p99 (us) of a paced ``spin_tick`` per form, the forms alternating tick by tick (same load).

    Each tick sleeps to 100 us before a deadline 500 us after the last (the loop's margin, cold
    caches): ``call`` is the wall time of a call entered late (no spin: the dispatch plus the
    tick, what a late tick costs); ``compute`` is done - wake of a call entered before its
    deadline (prefetch and spin, then the tick: what the loop's lateness depends on).
    """
    new, old_state, law, ks, u, times = _fused()
    old = before.arguments(old_state)
    li, lf, sf, si = law.law_i, law.law_f, ks.f, ks.i
    spin: Any = spin_tick
    spin_before: Any = before.spin_tick_before
    warm_up_spin_tick(new)
    entry: Any = spin_tick_entry(new)
    forms: dict[str, Callable[[int], None]] = {
        "after": lambda deadline: spin(new, li, lf, sf, si, 0, True, u, deadline, times),
        "entry": lambda deadline: entry(new, li, lf, sf, si, 0, True, u, deadline, times),
        "before": lambda deadline: spin_before(*old, li, lf, sf, si, 0, True, u, deadline, times),
    }
    samples: dict[str, dict[str, list[float]]] = {name: {"call": [], "compute": []} for name in forms}
    deadline = time.perf_counter_ns()
    for k in range(ticks):
        for name, call in forms.items():
            deadline += 500_000
            time.sleep(max(0.0, (deadline - 100_000 - time.perf_counter_ns()) / 1e9))
            if k % 2:
                start = time.perf_counter_ns()
                call(0)
                samples[name]["call"].append((time.perf_counter_ns() - start) / 1e3)
            else:
                call(deadline)
                samples[name]["compute"].append((times[T_DONE] - times[T_WAKE]) / 1e3)
    return {
        name: {kind: (float(np.percentile(v, 50)), float(np.percentile(v, 99))) for kind, v in kinds.items()}
        for name, kinds in samples.items()
    }


def block_ns_per_tick(repeats: int) -> tuple[float, float]:
    """ns per tick of the unpaced loop's ``run_ticks`` (4096 ticks a call), structure vs eleven arrays."""
    new, old_state, law, ks, u, _ = _fused()
    old = before.arguments(old_state)
    n = 4096
    ring = SampleRing(0, capacity=n).arrays
    ring_args = (ring.header, ring.ints, ring.floats, ring.diag, ring.lines, 0, 0, 0, L.D_M, L.D_V3, n)
    li, lf, sf, si = law.law_i, law.law_f, ks.f, ks.i
    block: Any = run_ticks
    block_before: Any = before.run_ticks_before
    best = interleaved_best(
        {
            "new": lambda: block(new, li, lf, sf, si, 0, True, u, *ring_args),
            "old": lambda: block_before(*old, li, lf, sf, si, 0, True, u, *ring_args),
        },
        repeats,
    )
    return best["new"] / n, best["old"] / n


def evaluate_ns_per_tick(repeats: int) -> tuple[float, float]:
    """ns per sample of ``rt_loop.law.batch._evaluate`` on law (a), structure vs the old six arrays."""
    law = compile_law(law_a())
    phases = PhaseTicks.from_seconds(TIMELINE.rest_s, TIMELINE.settle_s, TIMELINE.window_s, 2000.0)
    n = phases.rest + phases.settle + phases.window

    def run(old: bool) -> None:
        plant = new_plant_state(PlantConfig(), 0, False)
        ks = new_kernel_state()
        bacc = np.zeros(N_BACC)
        trace = (np.zeros((0, 16)), np.zeros((0, 4), np.uint8), np.zeros((0, L.N_DIAG)), 0)
        timeline = (law.law_i, law.law_f, OFF_LAW.law_i, OFF_LAW.law_f, ks.f, ks.i)
        windows = (phases.rest, phases.settle, phases.window, bacc)
        if old:
            _evaluate_before(*plant.arrays[:6], *timeline, *windows, *trace)
        else:
            _evaluate(plant, *timeline, *windows, *trace)

    best = interleaved_best({"new": lambda: run(False), "old": lambda: run(True)}, repeats)
    return best["new"] / n, best["old"] / n


def best_ms(function, repeats: int) -> float:  # type: ignore[no-untyped-def]
    """Best wall time of ``function()`` in ms, after one warm-up call."""
    function()
    best = np.inf
    for _ in range(repeats):
        start = time.perf_counter()
        function()
        best = min(best, time.perf_counter() - start)
    return float(best * 1e3)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--steps", type=int, default=200_000)
    parser.add_argument("--paced-ticks", type=int, default=8000)
    args = parser.parse_args()
    simff = compile_law(SIMFF)
    law = compile_law(law_a())
    pattern = PeriodicCase(6, 2).pattern()
    single, single_before = plant_step_ns(False, args.steps, args.repeats)
    multi, multi_before = plant_step_ns(True, args.steps, args.repeats)
    simff_ms = best_ms(lambda: evaluate_law(simff, 0, TIMELINE, baseline_mean_cp=-0.2), args.repeats)
    law_a_ms = best_ms(lambda: evaluate_law(law, 0, TIMELINE, baseline_mean_cp=-0.2), args.repeats)
    plant_only_ms = best_ms(
        lambda: evaluate_pattern(pattern, 0, TIMELINE.rest_s, TIMELINE.settle_s, TIMELINE.window_s),
        args.repeats,
    )
    print(f"plant_step_ns_single: {single:.0f}")
    print(f"plant_step_ns_multi: {multi:.0f}")
    print(f"evaluation_10s_ms: {simff_ms:.2f}")
    print(f"evaluation_10s_law_a_ms: {law_a_ms:.2f}")
    print(f"evaluation_10s_plant_only_ms: {plant_only_ms:.2f}")
    print(f"evaluation_10s_kernel_share: {1.0 - plant_only_ms / simff_ms:.2f}")
    print(f"evaluation_realtime_factor_simff: {SIMULATED_S / (simff_ms * 1e-3):.0f}")
    print(f"evaluation_realtime_factor_law_a: {SIMULATED_S / (law_a_ms * 1e-3):.0f}")
    print(f"law_a_effective_instructions: {law.n_effective}")
    print(f"plant_step_ns_single_before: {single_before:.0f}")
    print(f"plant_step_ns_multi_before: {multi_before:.0f}")
    print(f"plant_step_ratio_vs_before_single: {single / single_before:.3f}")
    print(f"plant_step_ratio_vs_before_multi: {multi / multi_before:.3f}")
    calls = call_ns(2000, 10 * args.repeats)
    for name in ("sim_tick", "spin_tick"):
        print(f"{name}_call_ns: {calls[name]:.0f}")
        print(f"{name}_call_ns_before: {calls[name + '_before']:.0f}")
        print(f"{name}_call_ratio_vs_before: {calls[name] / calls[name + '_before']:.3f}")
    print(f"spin_tick_entry_call_ns: {calls['spin_tick_entry']:.0f}")
    print(f"spin_tick_entry_call_ratio_vs_before: {calls['spin_tick_entry'] / calls['spin_tick_before']:.3f}")
    paced = paced_us(args.paced_ticks)
    for kind in ("call", "compute"):
        for i, quantile in enumerate(("p50", "p99")):
            after_us, before_us = paced["after"][kind][i], paced["before"][kind][i]
            entry_us = paced["entry"][kind][i]
            print(f"spin_tick_paced_{kind}_{quantile}_us: {after_us:.2f}")
            print(f"spin_tick_paced_{kind}_{quantile}_us_entry: {entry_us:.2f}")
            print(f"spin_tick_paced_{kind}_{quantile}_us_before: {before_us:.2f}")
            print(f"spin_tick_paced_{kind}_{quantile}_ratio_vs_before: {after_us / before_us:.3f}")
            print(f"spin_tick_paced_{kind}_{quantile}_entry_ratio_vs_before: {entry_us / before_us:.3f}")
    block, block_before = block_ns_per_tick(4 * args.repeats)
    print(f"run_ticks_ns_per_tick: {block:.0f}")
    print(f"run_ticks_ns_per_tick_before: {block_before:.0f}")
    print(f"run_ticks_ratio_vs_before: {block / block_before:.3f}")
    evaluate, evaluate_before = evaluate_ns_per_tick(args.repeats)
    print(f"evaluate_ns_per_tick: {evaluate:.0f}")
    print(f"evaluate_ns_per_tick_before: {evaluate_before:.0f}")
    print(f"evaluate_ratio_vs_before: {evaluate / evaluate_before:.3f}")


if __name__ == "__main__":
    main()
