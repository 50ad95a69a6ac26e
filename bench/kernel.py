"""Kernel benchmark: ns per tick (block inside numba, and one call per tick from Python),
law compile time, decode + validate + compile of an evaluate message, allocations per tick,
and the cost of the window-exact moving sums against the old running sums (same run).
Run: python bench/kernel.py"""

from __future__ import annotations

import gc
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("NUMBA_NRT_STATS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import importlib
from typing import Any

import numba
import numpy as np

from bench._kernel_before import run_block_before
from bench._laws import law_a, law_b, law_c
from protocol import codec
from protocol.law import LawSpec
from protocol.messages import Evaluate
from rt_loop.law.compile import compile_law
from rt_loop.law.kernel import new_state, run_block, tick, warm_up

rtsys: Any = importlib.import_module("numba.core.runtime").rtsys

N_BLOCK = 200_000
N_CALLS = 50_000


def _signals(n: int) -> np.ndarray:
    rng = np.random.default_rng(0)
    return -0.2 + 0.04 * rng.standard_normal((n, 16))


def block_ns_per_tick(spec: LawSpec, volts: np.ndarray) -> float:
    """Best of 5 runs of run_block over ``volts``."""
    law = compile_law(spec)
    u = np.zeros((volts.shape[0], 4), dtype=np.uint8)
    best = np.inf
    for _ in range(5):
        state = new_state()
        t0 = time.perf_counter_ns()
        run_block(law.law_i, law.law_f, state.f, state.i, volts, 0, True, u)
        best = min(best, (time.perf_counter_ns() - t0) / volts.shape[0])
    return float(best)


def cost_vs_before(spec: LawSpec, volts: np.ndarray, rounds: int = 60) -> tuple[float, float]:
    """Best ns per tick of run_block and of the old-moving-sum block, interleaved round by round.

    Short blocks (20 000 ticks) many times: on a shared machine the best of many short runs is
    the least disturbed figure for both.
    """
    volts = volts[:20_000]
    law = compile_law(spec)
    u = np.zeros((volts.shape[0], 4), dtype=np.uint8)
    best = {run_block: np.inf, run_block_before: np.inf}
    for _ in range(rounds):
        for runner in best:
            state = new_state()
            t0 = time.perf_counter_ns()
            runner(law.law_i, law.law_f, state.f, state.i, volts, 0, True, u)
            best[runner] = min(best[runner], (time.perf_counter_ns() - t0) / volts.shape[0])
    return float(best[run_block]), float(best[run_block_before])


def call_ns_per_tick(spec: LawSpec, volts: np.ndarray) -> float:
    """Median of 5 runs of one ``tick`` call per sample from a Python loop."""
    law = compile_law(spec)
    law_i, law_f = law.law_i, law.law_f
    u = np.zeros(4, dtype=np.uint8)
    rows = [volts[n] for n in range(N_CALLS)]
    runs = []
    for _ in range(5):
        state = new_state()
        f, i = state.f, state.i
        t0 = time.perf_counter_ns()
        for k, row in enumerate(rows):
            tick(law_i, law_f, f, i, row, k, True, u)
        runs.append((time.perf_counter_ns() - t0) / N_CALLS)
    return float(np.median(runs))


def compile_us(spec: LawSpec) -> float:
    """Median time of validating and compiling the law from its wire form."""
    wire = spec.model_dump()
    samples = []
    for _ in range(200):
        t0 = time.perf_counter_ns()
        compile_law(LawSpec.model_validate(wire))
        samples.append((time.perf_counter_ns() - t0) / 1000.0)
    return float(np.median(samples))


def _decode_and_compile(data: bytes) -> None:
    """What the loop does with an ``evaluate`` payload before queueing it (the loop's default limit)."""
    request = codec.decode_request(data, max_instructions=256)
    assert isinstance(request, Evaluate) and request.law is not None
    compile_law(request.law)


def decode_compile_us(spec: LawSpec, n: int = 5000) -> tuple[float, float]:
    """p50 and p99 of ``decode_request`` of an encoded evaluate of ``spec`` plus ``compile_law``.

    Measured as the loop handles messages: garbage collector frozen and disabled.
    """
    data = codec.encode(Evaluate(id=1, eval_id="bench", law=spec, settle_s=0.5, window_s=10.0))
    samples = np.empty(n)
    gc.collect()
    gc.freeze()
    gc.disable()
    try:
        for _ in range(500):
            _decode_and_compile(data)
        for k in range(n):
            t0 = time.perf_counter_ns()
            _decode_and_compile(data)
            samples[k] = (time.perf_counter_ns() - t0) / 1000.0
    finally:
        gc.enable()
        gc.unfreeze()
    return float(np.percentile(samples, 50)), float(np.percentile(samples, 99))


@numba.njit(cache=False)
def _driver(law_i, law_f, f, i, volts, n, u):  # type: ignore[no-untyped-def,unused-ignore]
    for k in range(n):
        tick(law_i, law_f, f, i, volts[k % volts.shape[0]], k, True, u)


def allocations_per_tick(spec: LawSpec) -> float:
    """NRT allocations of a jitted N-step driver: (count at N = 10^5 - count at N = 10) / (10^5 - 10)."""
    law = compile_law(spec)
    volts = _signals(1000)
    u = np.zeros(4, dtype=np.uint8)
    state = new_state()
    _driver(law.law_i, law.law_f, state.f, state.i, volts, 10, u)
    counts = []
    for n in (10, 100_000):
        before = rtsys.get_allocation_stats().alloc
        _driver(law.law_i, law.law_f, state.f, state.i, volts, n, u)
        counts.append(rtsys.get_allocation_stats().alloc - before)
    return float(counts[1] - counts[0]) / (100_000 - 10)


def main() -> None:
    warm_up()
    volts = _signals(N_BLOCK)
    laws = {"a": law_a(), "b": law_b(), "c": law_c()}
    for spec in laws.values():
        block_ns_per_tick(spec, volts[:1000])
        call_ns_per_tick(spec, volts)
    figures = {}
    for name, spec in laws.items():
        figures[name] = (block_ns_per_tick(spec, volts), call_ns_per_tick(spec, volts), compile_us(spec))
    empty = LawSpec(instructions=[], inputs=["s'1"])
    bare = block_ns_per_tick(empty, volts)
    cost_vs_before(empty, volts[:1000], rounds=1)
    now_a, before_a = cost_vs_before(laws["a"], volts)
    now_empty, before_empty = cost_vs_before(empty, volts)
    print(f"law_a_effective_instructions: {len(laws['a'].effective_rows())}")
    print(f"kernel_block_ns_per_tick: {figures['a'][0]:.0f}")
    print(f"kernel_call_ns_per_tick: {figures['a'][1]:.0f}")
    print(f"law_compile_us: {figures['a'][2]:.1f}")
    p50, p99 = decode_compile_us(laws["a"])
    print(f"decode_validate_compile_p50_us: {p50:.1f}")
    print(f"decode_validate_compile_p99_us: {p99:.1f}")
    print(f"allocations_per_tick: {allocations_per_tick(laws['a']):.6f}")
    print(f"kernel_block_ns_per_tick_empty_law: {bare:.0f}")
    print(f"kernel_block_ns_per_tick_siso_morlet: {figures['b'][0]:.0f}")
    print(f"kernel_call_ns_per_tick_siso_morlet: {figures['b'][1]:.0f}")
    print(f"kernel_block_ns_per_tick_4_outputs: {figures['c'][0]:.0f}")
    print(f"kernel_call_ns_per_tick_4_outputs: {figures['c'][1]:.0f}")
    print(f"law_compile_us_4_outputs: {figures['c'][2]:.1f}")
    print(f"kernel_block_ns_per_tick_window_exact_sums: {now_a:.0f}")
    print(f"kernel_block_ns_per_tick_running_sums_before: {before_a:.0f}")
    print(f"tick_cost_ratio_vs_before: {now_a / before_a:.3f}")
    print(f"tick_cost_ratio_vs_before_empty_law: {now_empty / before_empty:.3f}")


if __name__ == "__main__":
    main()
