"""Plant and unpaced-evaluation speed: ns per plant step, ms per 10 s evaluation.

Prints ``name: value`` lines (best of ``--repeats`` runs, after a warm-up):
plant_step_ns_single / _multi (one sample under the St_H 6.6, 33 % forcing, inside a
jitted loop), evaluation_10s_ms (1 s rest, 0.5 s settle, 10 s window of the paper's best
SIMFF law H(h5/h8 - 0.622)), evaluation_10s_law_a_ms (the same with the foundation's
30-instruction law (a) on s'1..s'12, bench/_laws.py), plus the plant-only share of an
evaluation and the real-time factors (simulated seconds per wall second).

    python bench/plant.py [--repeats 5] [--steps 200000]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numba
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench._laws import law_a
from protocol.law import OPCODE, LawSpec
from rt_loop.law.batch import Timeline, evaluate_law
from rt_loop.law.compile import compile_law
from sim_plant import layout as L
from sim_plant.model import plant_step
from sim_plant.openloop import PeriodicCase, evaluate_pattern
from sim_plant.plant import Plant

SIMFF = LawSpec(
    instructions=[(0, 1, OPCODE["/"], 2), (2, 3, OPCODE["-"], 2)], constants=[0.622], inputs=["h5", "h8"]
)
TIMELINE = Timeline(rest_s=1.0, settle_s=0.5, window_s=10.0)
SIMULATED_S = TIMELINE.rest_s + TIMELINE.settle_s + TIMELINE.window_s


@numba.njit(cache=False)
def _drive(pf, shapes, table, xf, xi, rng, n):
    u = np.zeros(4, dtype=np.uint8)
    y = np.zeros(16)
    diag = np.zeros(L.N_DIAG)
    for k in range(n):
        on = 1 if k % 6 < 2 else 0
        for e in range(4):
            u[e] = on
        plant_step(pf, shapes, table, xf, xi, rng, u, y, diag)
    return y[0]


def plant_step_ns(multi: bool, steps: int, repeats: int) -> float:
    """Best ns per plant step over ``repeats`` runs of ``steps`` forced samples."""
    a = Plant(seed=0, multi_input=multi).arrays
    _drive(a.pf, a.shapes, a.table, a.xf, a.xi, a.rng, 1000)
    best = np.inf
    for _ in range(repeats):
        start = time.perf_counter()
        _drive(a.pf, a.shapes, a.table, a.xf, a.xi, a.rng, steps)
        best = min(best, time.perf_counter() - start)
    return float(best / steps * 1e9)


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
    args = parser.parse_args()
    simff = compile_law(SIMFF)
    law = compile_law(law_a())
    pattern = PeriodicCase(6, 2).pattern()
    single = plant_step_ns(False, args.steps, args.repeats)
    multi = plant_step_ns(True, args.steps, args.repeats)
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


if __name__ == "__main__":
    main()
