"""``lgpc loop --check-realtime``: the empty-loop measurement and what it concludes about the host."""

from __future__ import annotations

import pytest

from rt_loop.daemon.config import LoopConfig
from rt_loop.daemon.main import main
from rt_loop.daemon.realtime_check import FloorRun, HostFacts, run_empty_loop, verdict
from rt_loop.daemon.timing import Histogram

QUIET = HostFacts(
    preempt_rt=True,
    cmdline="BOOT_IMAGE=/vmlinuz isolcpus=1 nohz_full=1 rcu_nocbs=1 irqaffinity=0",
    governors=["performance"],
    idle_states=["POLL", "C1"],
    cpu=1,
    default_irq_affinity="1",
)


def _run(missed_per_window: list[int], sched_fifo: bool = True) -> FloorRun:
    lateness = Histogram()
    for ns in (1000, 2000, 50_000):
        lateness.record(ns)
    ticks = 20_000 * len(missed_per_window)
    return FloorRun(ticks, lateness, sum(missed_per_window), missed_per_window, 2, sched_fifo, [])


def test___quiet_real_time_host___holds_the_defaults_and_needs_nothing() -> None:
    result = verdict(_run([0, 0, 0]), QUIET, LoopConfig())
    assert result.holds and result.advice == []
    assert "this host holds max_missed_per_window = 0" in result.lines


def test___ordinary_host___says_what_it_holds_and_what_to_change() -> None:
    stock = HostFacts(False, "BOOT_IMAGE=/vmlinuz quiet", ["powersave"], ["POLL", "C1", "C6"], 1, "3")
    result = verdict(_run([0, 4, 9, 2], sched_fifo=False), stock, LoopConfig())
    assert not result.holds
    assert any("holds max_missed_per_window = 9" in line for line in result.lines)
    advice = " ".join(result.advice)
    for needed in (
        "SCHED_FIFO",
        "PREEMPT_RT",
        "isolcpus=1",
        "nohz_full=1",
        "rcu_nocbs=1",
        "irqaffinity=0",
        "performance",
        "C6",
    ):
        assert needed in advice


def test___fault_threshold___is_checked_too() -> None:
    result = verdict(_run([0, 300]), QUIET, LoopConfig(max_missed_per_window=1000))
    assert not result.holds and any("would FAULT the loop on 1 windows" in line for line in result.lines)


def test___empty_loop___counts_ticks_and_windows() -> None:
    run = run_empty_loop(0.2, LoopConfig(realtime=False, window_s=0.1))
    assert run.ticks == 400 and len(run.missed_per_window) == 2
    assert run.lateness.count == 400 and sum(run.missed_per_window) == run.missed
    assert run.longest_late_run <= run.missed


def test___check_realtime_flag___prints_the_verdict(capsys: pytest.CaptureFixture[str]) -> None:
    status = main(
        ["loop", "--no-realtime", "--check-realtime", "--check-seconds", "0.2", "--set", "window_s=0.1"]
    )
    out = capsys.readouterr().out
    assert status in (0, 1)
    assert "empty loop: 400 ticks at 2 kHz, not real-time" in out and "per 0.1 s window" in out
    assert ("this host holds" in out) == (status == 0)
