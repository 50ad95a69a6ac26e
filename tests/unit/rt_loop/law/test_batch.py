"""Unpaced evaluation: the kernel and the plant in one numba loop, the timeline, the result fields."""

from __future__ import annotations

import math
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from protocol.law import OPCODE, LawSpec
from rt_loop.law.batch import Timeline, evaluate_law, measure_baseline, unforced_trace
from rt_loop.law.compile import OFF_LAW, compile_law
from sim_plant.config import PlantConfig
from sim_plant.openloop import evaluate_pattern
from sim_plant.plant import Plant

ROOT = Path(__file__).resolve().parents[4]
SHORT = Timeline(rest_s=0.2, settle_s=0.1, window_s=0.5, baseline_window_s=0.6)
B3H = LawSpec(
    instructions=[(2, 0, OPCODE["*"], 1), (1, 3, OPCODE["-"], 1)], constants=[-0.479, 0.2], inputs=["h7"]
)
B1H = LawSpec(
    instructions=[(0, 1, OPCODE["/"], 2), (2, 3, OPCODE["-"], 2)], constants=[0.622], inputs=["h5", "h8"]
)


def test___harmonic_law___equals_its_exact_command_sequence() -> None:
    """H(-0.479 h7 - 0.2) is ON at k mod 6 in {4, 5}: the fused loop and the open-loop run agree."""
    pattern = np.zeros((6, 4), dtype=np.uint8)
    pattern[4:] = 1
    batch = evaluate_law(B3H, 3, SHORT, baseline_mean_cp=-0.2).result
    open_loop = evaluate_pattern(pattern, 3, SHORT.rest_s, SHORT.settle_s, SHORT.window_s)
    assert batch.mean_cp == pytest.approx(open_loop.mean_cp, abs=1e-13)
    np.testing.assert_allclose(batch.mean_cp_per_tap, open_loop.mean_cp_per_tap, atol=1e-13)
    assert tuple(batch.duty_cycle) == pytest.approx(open_loop.duty_cycle)
    assert tuple(batch.switch_count) == open_loop.switch_count
    assert batch.diagnostics["c_mu"] == pytest.approx(open_loop.c_mu, rel=1e-12)
    assert batch.guard_deferrals == 0 and batch.nan_holds == 0


def test___result___fills_every_field_honestly() -> None:
    baseline = measure_baseline(1, SHORT).result
    result = evaluate_law(B1H, 1, SHORT, baseline_mean_cp=baseline.mean_cp, baseline_id="b-1").result
    assert result.kind == "law" and result.law_hash == B1H.content_hash()
    assert result.j == pytest.approx(result.mean_cp / baseline.mean_cp)
    assert result.baseline_mean_cp == baseline.mean_cp and result.baseline_id == "b-1"
    assert (result.rest_s, result.settle_s, result.window_s, result.window_samples) == (0.2, 0.1, 0.5, 1000)
    assert result.first_sample_index == 600
    assert result.timing.clock == "unpaced" and result.timing.ticks == 1000
    assert result.daq == "batch" and result.seed == 1 and result.valid
    assert result.duty_cycle == pytest.approx([0.4] * 4)
    assert result.nan_holds > 0  # h5/h8 = 0/0 every 5th sample: held
    for key in (
        "c_mu",
        "drag_coefficient",
        "delta_drag_coefficient",
        "jet_power_coefficient",
        "actuation_efficiency",
        "power_saving",
        "mean_p0_bar",
        "wall_time_ms",
    ):
        assert math.isfinite(result.diagnostics[key]), key
    assert result.j is not None
    assert result.diagnostics["drag_coefficient"] == pytest.approx(0.30 * (0.33 + 0.67 * result.j))
    assert baseline.kind == "baseline" and baseline.j is None and baseline.law_hash == OFF_LAW.law_hash
    assert baseline.window_s == pytest.approx(0.6) and baseline.duty_cycle == [0.0] * 4
    assert "actuation_efficiency" not in baseline.diagnostics


def test___same_seed___same_result() -> None:
    a = evaluate_law(B1H, 7, SHORT, baseline_mean_cp=-0.2).result
    b = evaluate_law(compile_law(B1H), 7, SHORT, baseline_mean_cp=-0.2).result
    assert a.mean_cp == b.mean_cp and a.mean_cp_per_tap == b.mean_cp_per_tap
    assert evaluate_law(B1H, 8, SHORT, baseline_mean_cp=-0.2).result.mean_cp != a.mean_cp


def test___trace___has_the_timeline_phases_and_stops_off() -> None:
    run = evaluate_law(B3H, 2, SHORT, baseline_mean_cp=-0.2, record_trace=True)
    trace = run.trace
    assert trace is not None
    assert (trace.law_start, trace.window_start, trace.window_end) == (400, 600, 1600)
    assert not trace.lines[: trace.law_start].any()
    assert (not trace.lines[-1].any() and trace.lines[trace.window_end - 1].any()) or trace.cp.shape[
        0
    ] == 1600
    window = trace.cp[trace.window_start : trace.window_end]
    assert run.result.mean_cp == pytest.approx(window.mean(), abs=1e-12)
    assert trace.column("c_mu")[trace.window_start : trace.window_end].mean() == pytest.approx(
        run.result.diagnostics["c_mu"]
    )
    expected = Plant(seed=2).run(np.concatenate([[0], trace.lines[:-1, 0]])).cp
    np.testing.assert_array_equal(trace.cp, expected)


def test___four_output_law___drives_the_edges_independently() -> None:
    law = LawSpec(
        instructions=[(5, 0, OPCODE["*"], 1), (1, 6, OPCODE["-"], 1)],
        constants=[-0.479, 0.2],
        inputs=["h7"],
        n_outputs=4,
    )
    result = evaluate_law(law, 0, SHORT, baseline_mean_cp=-0.2).result
    assert result.duty_cycle == pytest.approx([1 / 3, 0.0, 0.0, 0.0], abs=0.002)
    assert result.switch_count[1:] == [0, 0, 0]


def test___bad_arguments___are_rejected() -> None:
    with pytest.raises(ValueError, match="non-zero baseline"):
        evaluate_law(B3H, 0, SHORT, baseline_mean_cp=0.0)
    with pytest.raises(ValueError, match="rest_s"):
        Timeline(rest_s=-1.0)
    with pytest.raises(ValueError, match="window_s"):
        Timeline(window_s=0.0)
    with pytest.raises(ValueError, match="non-negative"):
        unforced_trace(0, -5)


def test___unforced_trace___is_the_plant_after_its_warm_up() -> None:
    cp = unforced_trace(5, 300, warmup_s=0.1)
    assert cp.shape == (300, 16)
    plant = Plant(PlantConfig(), seed=5)
    plant.run_unforced(200)
    np.testing.assert_array_equal(cp, plant.run_unforced(300).cp)
    np.testing.assert_array_equal(cp, unforced_trace(5, 300, warmup_s=0.1))


NRT_SCRIPT = textwrap.dedent(
    """
    import numba
    import numpy as np
    from numba.core.runtime import rtsys
    from protocol.law import LawSpec
    from rt_loop.law.batch import _evaluate
    from rt_loop.law.compile import OFF_LAW, compile_law
    from rt_loop.law.kernel import new_state
    from sim_plant import layout as PL
    from sim_plant.plant import new_plant_state
    from sim_plant.config import PlantConfig

    numba.njit(lambda: np.zeros(1))()  # initialise the NRT (stats on) before the first reading
    law = compile_law(LawSpec(instructions=[(0, 0, 6, 1), (1, 2, 1, 1)], constants=[0.1], inputs=["s'4"]))
    empty = (np.zeros((0, 16)), np.zeros((0, 4), np.uint8), np.zeros((0, PL.N_DIAG)))

    def run(n):
        a = new_plant_state(PlantConfig(), 0, False)
        s = new_state()
        acc = np.zeros(4)
        before = rtsys.get_allocation_stats()
        _evaluate(a, law.law_i, law.law_f, OFF_LAW.law_i, OFF_LAW.law_f, s.f, s.i, n, n, n, acc, *empty, 0)
        after = rtsys.get_allocation_stats()
        return after.alloc - before.alloc

    run(1)
    print(run(10), run(20_000))
    """
)


def test___fused_loop___allocations_do_not_grow_with_samples() -> None:
    env = {**os.environ, "NUMBA_NRT_STATS": "1", "PYTHONPATH": str(ROOT)}
    done = subprocess.run(
        [sys.executable, "-c", NRT_SCRIPT], env=env, cwd=ROOT, capture_output=True, text=True, timeout=240
    )
    assert done.returncode == 0, done.stderr
    few, many = map(int, done.stdout.split())
    assert few == many


def test___partial_trace___is_the_start_of_the_window_of_the_full_trace() -> None:
    timeline = Timeline(rest_s=0.05, settle_s=0.05, window_s=0.2)
    law = LawSpec(instructions=[(6, 6, OPCODE["+"], 9)], inputs=[f"h{j}" for j in range(1, 10)])
    full = evaluate_law(law, 4, timeline, baseline_mean_cp=-0.2, record_trace=True)
    part = evaluate_law(law, 4, timeline, baseline_mean_cp=-0.2, record_trace=True, trace_window_samples=150)
    assert full.trace is not None and part.trace is not None
    start = full.trace.window_start
    np.testing.assert_array_equal(part.trace.cp, full.trace.cp[start : start + 150])
    np.testing.assert_array_equal(part.trace.lines, full.trace.lines[start : start + 150])
    assert (part.trace.window_start, part.trace.window_end) == (0, 150)
    assert part.result.j == full.result.j
    with pytest.raises(ValueError, match="trace_window_samples = 0"):
        evaluate_law(law, 4, timeline, record_trace=True, trace_window_samples=0)
