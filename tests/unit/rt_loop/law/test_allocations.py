"""Zero allocations per tick once warm: numba NRT statistics and Python's allocated blocks."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np

from protocol.law import LawSpec
from rt_loop.law.compile import compile_law
from rt_loop.law.kernel import new_state, tick, warm_up

ROOT = Path(__file__).resolve().parents[4]

NRT_SCRIPT = textwrap.dedent(
    """
    import numba, numpy as np
    from numba.core.runtime import rtsys
    from bench._laws import law_a, law_b, law_c
    from rt_loop.law.compile import compile_law
    from rt_loop.law.kernel import new_state, tick

    @numba.njit
    def driver(law_i, law_f, f, i, volts, n, u):
        for k in range(n):
            tick(law_i, law_f, f, i, volts[k % volts.shape[0]], k, True, u)

    volts = -0.2 + 0.04 * np.random.default_rng(0).standard_normal((500, 16))
    for spec in (law_a(), law_b(), law_c()):
        law = compile_law(spec)
        state = new_state()
        u = np.zeros(4, dtype=np.uint8)
        driver(law.law_i, law.law_f, state.f, state.i, volts, 10, u)
        counts = []
        for n in (10, 100_000):
            before = rtsys.get_allocation_stats()
            driver(law.law_i, law.law_f, state.f, state.i, volts, n, u)
            after = rtsys.get_allocation_stats()
            counts.append((after.alloc - before.alloc, after.free - before.free))
        print(counts[0][0], counts[1][0], counts[0][1], counts[1][1])
    """
)


def test___jitted_driver___nrt_allocations_do_not_grow_with_ticks() -> None:
    env = {**os.environ, "NUMBA_NRT_STATS": "1", "PYTHONPATH": str(ROOT)}
    done = subprocess.run(
        [sys.executable, "-c", NRT_SCRIPT], env=env, cwd=ROOT, capture_output=True, text=True, timeout=240
    )
    assert done.returncode == 0, done.stderr
    rows = [list(map(int, line.split())) for line in done.stdout.split("\n") if line.strip()]
    assert len(rows) == 3
    for alloc_10, alloc_1e5, free_10, free_1e5 in rows:
        assert alloc_10 == alloc_1e5, rows
        assert free_10 == free_1e5, rows


def test___per_tick_calls_from_python___allocated_blocks_stay_flat() -> None:
    warm_up()
    spec = LawSpec(
        instructions=[(3, 3, 6, 12), (12, 12, 6, 12), (12, 13, 1, 12)],
        constants=[0.1],
        inputs=[f"s'{i}" for i in range(1, 13)],
    )
    law = compile_law(spec)
    state = new_state()
    law_i, law_f, f, i = law.law_i, law.law_f, state.f, state.i
    rows = list(-0.2 + 0.04 * np.random.default_rng(1).standard_normal((1000, 16)))
    u = np.zeros(4, dtype=np.uint8)
    for k in range(2000):
        tick(law_i, law_f, f, i, rows[k % 1000], k, True, u)
    before = sys.getallocatedblocks()
    for k in range(100_000):
        tick(law_i, law_f, f, i, rows[k % 1000], k, True, u)
    after = sys.getallocatedblocks()
    assert after - before < 50, (before, after)
