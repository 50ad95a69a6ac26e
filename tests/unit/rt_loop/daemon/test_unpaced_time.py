"""Unpaced, simulated time stands still while idle: the same jobs on the same seed give the same results."""

from __future__ import annotations

import time
from pathlib import Path

import pytest

from hw_drivers.sim_daq import SimulatedDaq
from protocol.law import LawSpec
from protocol.messages import Baseline, Evaluate, Hello, ResultMessage
from tests.unit.rt_loop.daemon.daemon_fakes import RIG, InProcessLoop, make_daemon, results, run_until, send

PERIODIC = LawSpec(instructions=[(0, 0, 0, 1)], inputs=["h7"])
FEEDBACK = LawSpec(
    instructions=[(3, 3, 6, 12), (12, 12, 6, 12), (12, 13, 1, 12)],
    constants=[0.1],
    inputs=[f"s'{i}" for i in range(1, 13)],
)
JOBS = [
    Baseline(id=2, eval_id="b", window_s=0.2),
    Evaluate(id=3, eval_id="e1", law=PERIODIC, window_s=0.2),
    Evaluate(id=4, eval_id="e2", law=FEEDBACK, window_s=0.2),
]


def _loop(tmp_path: Path, rest_s: float) -> InProcessLoop:
    loop = make_daemon(
        tmp_path,
        SimulatedDaq(RIG, seed=5),
        rest_s=rest_s,
        window_s=0.2,
        min_baseline_window_s=0.2,
        queue_depth=4,
    )
    send(loop, Hello(id=1, client_id="t"))
    return loop


def _outcome(message: ResultMessage) -> tuple[object, ...]:
    r = message.result
    return (r.mean_cp, r.mean_cp_per_tap, r.j, r.duty_cycle, r.switch_count, r.first_sample_index, r.rest_s)


@pytest.mark.parametrize("rest_s", [0.0, 0.02])
def test___same_jobs_same_seed___identical_results_whatever_the_idle_gaps(
    tmp_path: Path, rest_s: float
) -> None:
    together = _loop(tmp_path / "together", rest_s)
    for job in JOBS:
        send(together, job)
    run_until(together, lambda: len(results(together)) == 3, max_ticks=200_000)

    apart = _loop(tmp_path / "apart", rest_s)
    for n, job in enumerate(JOBS, start=1):
        send(apart, job)
        run_until(apart, lambda n=n: len(results(apart)) == n, max_ticks=200_000)  # type: ignore[misc]
        idle_from = apart.ticks_run
        time.sleep(0.05)
        apart.run(max_ticks=5_000)
        assert apart.ticks_run == idle_from, "an idle unpaced loop must not tick"

    assert [_outcome(m) for m in results(apart)] == [_outcome(m) for m in results(together)]
    assert apart.ticks_run == together.ticks_run
    together.shutdown()
    apart.shutdown()
