"""``lgpc loop --check-realtime``: the empty-loop measurement and what it concludes about the host."""

from __future__ import annotations

import pytest

from rt_loop.daemon import realtime_check
from rt_loop.daemon.config import LoopConfig
from rt_loop.daemon.main import main
from rt_loop.daemon.realtime import RealtimeReport
from rt_loop.daemon.realtime_check import FloorRun, HostFacts, check_realtime, run_empty_loop, verdict
from rt_loop.daemon.timing import Histogram

QUIET = HostFacts(
    preempt_rt=True,
    cmdline="BOOT_IMAGE=/vmlinuz isolcpus=1 nohz_full=1 rcu_nocbs=1 irqaffinity=0",
    governors=["performance"],
    idle_states=["POLL", "C1"],
    cpu=1,
    default_irq_affinity="1",
)


def _run(
    missed_per_window: list[int], sched_fifo: bool = True, late_runs: list[int] | None = None
) -> FloorRun:
    lateness = Histogram()
    for ns in (1000, 2000, 50_000):
        lateness.record(ns)
    n = len(missed_per_window)
    runs = late_runs if late_runs is not None else [min(m, 2) for m in missed_per_window]
    return FloorRun(
        20_000 * n,
        lateness,
        sum(missed_per_window),
        [20_000] * n,
        missed_per_window,
        runs,
        max(runs),
        sched_fifo,
        [],
    )


RATE = LoopConfig(max_missed_per_1e4_ticks=10, max_late_run_ticks=20)
STOCK = HostFacts(False, "BOOT_IMAGE=/vmlinuz quiet", ["powersave"], ["POLL", "C1", "C6"], 1, "3")


def test___quiet_real_time_host___holds_the_defaults_and_needs_nothing() -> None:
    config = LoopConfig()
    result = verdict(_run([0, 0, 0]), QUIET, config)
    assert result.holds and result.advice == []
    assert result.lines[-1] == (
        f"this host holds max_missed_per_1e4_ticks = {config.max_missed_per_1e4_ticks:g} and "
        f"max_late_run_ticks = {config.max_late_run_ticks} (the empty loop needs "
        "max_missed_per_1e4_ticks = 0 and max_late_run_ticks = 0; the rest is margin for the loop's work)"
    )


def test___rate_and_run_at_their_limits___hold() -> None:
    result = verdict(_run([0, 20, 7], late_runs=[0, 20, 3]), QUIET, RATE)
    assert result.holds
    assert result.lines[3].startswith(
        "per 10 s window (3): missed 0..20 (median 7), 0.00..10.00 per 10^4 ticks, longest late run 0..20"
    )
    assert "needs max_missed_per_1e4_ticks = 10 and max_late_run_ticks = 20" in result.lines[-1]


def test___rate_over_its_limit___does_not_hold_and_says_what_does() -> None:
    result = verdict(_run([0, 21, 7], late_runs=[0, 3, 3]), QUIET, RATE)
    assert not result.holds
    assert any(
        "does not hold max_missed_per_1e4_ticks = 10 and max_late_run_ticks = 20: an empty loop already "
        "breaks them in 1 of 3 windows; it holds max_missed_per_1e4_ticks = 10.5 and max_late_run_ticks = 3"
        in line
        for line in result.lines
    )


def test___late_run_over_its_limit___does_not_hold() -> None:
    result = verdict(
        _run([0, 21, 7], late_runs=[0, 21, 3]),
        QUIET,
        LoopConfig(max_missed_per_1e4_ticks=100, max_late_run_ticks=20),
    )
    assert not result.holds
    (judged,) = [line for line in result.lines if "breaks them in 1 of 3 windows" in line]
    assert "max_late_run_ticks = 21 (99 %" in judged


def test___ordinary_host___says_what_it_holds_and_what_to_change() -> None:
    result = verdict(_run([0, 40, 90, 20], sched_fifo=False, late_runs=[0, 30, 12, 4]), STOCK, RATE)
    assert not result.holds
    holds = "it holds max_missed_per_1e4_ticks = 45 and max_late_run_ticks = 30"
    assert any(holds in line for line in result.lines)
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


def test___count_override___is_judged_as_a_count() -> None:
    result = verdict(_run([0, 4, 9, 2], sched_fifo=False), STOCK, LoopConfig(max_missed_per_window=0))
    assert not result.holds
    assert any("does not hold max_missed_per_window = 0" in line for line in result.lines)
    assert any("holds max_missed_per_window = 9" in line for line in result.lines)


def test___count_override_met___holds_even_where_the_rate_would_not() -> None:
    config = LoopConfig(max_missed_per_window=9, max_missed_per_1e4_ticks=0, max_late_run_ticks=0)
    result = verdict(_run([0, 4, 9, 2]), QUIET, config)
    assert result.holds and "this host holds max_missed_per_window = 9" in result.lines


def test___fault_threshold___is_checked_too() -> None:
    result = verdict(_run([0, 300]), QUIET, LoopConfig(max_missed_per_window=1000))
    assert not result.holds and any("would FAULT the loop on 1 windows" in line for line in result.lines)


def test___empty_loop___counts_ticks_and_windows() -> None:
    run = run_empty_loop(0.2, LoopConfig(realtime=False, window_s=0.1))
    assert run.ticks == 400 and len(run.missed_per_window) == 2 and run.ticks_per_window == [200, 200]
    assert run.lateness.count == 400 and sum(run.missed_per_window) == run.missed
    assert run.longest_late_run <= run.missed
    assert all(r <= m for r, m in zip(run.late_run_per_window, run.missed_per_window, strict=True))
    assert max(run.late_run_per_window) <= run.longest_late_run


def test___check_realtime_flag___prints_the_verdict(capsys: pytest.CaptureFixture[str]) -> None:
    status = main(
        ["loop", "--no-realtime", "--check-realtime", "--check-seconds", "0.2", "--set", "window_s=0.1"]
    )
    out = capsys.readouterr().out
    assert status in (0, 1)
    assert "empty loop: 400 ticks at 2 kHz, not real-time" in out and "per 0.1 s window" in out
    assert ("this host holds" in out) == (status == 0)


def test___granted_sched_fifo___is_reported_as_granted(monkeypatch: pytest.MonkeyPatch) -> None:
    granted = RealtimeReport(requested=True, sched_fifo=True, priority=80)
    monkeypatch.setattr(realtime_check, "apply_realtime", lambda **_: granted)
    monkeypatch.setattr(realtime_check, "drop_realtime", lambda report: setattr(report, "sched_fifo", False))
    run = run_empty_loop(0.01, LoopConfig(window_s=0.01))
    assert run.sched_fifo and not granted.sched_fifo  # dropped after the run, reported as it ran


def test___advice___names_the_loop_cpu_chosen_before_pinning(monkeypatch: pytest.MonkeyPatch) -> None:
    seen: list[int | None] = []
    answers = iter([1, None])  # once pinned, the process has one CPU left and default_cpu() says None
    monkeypatch.setattr(realtime_check, "default_cpu", lambda: next(answers))
    monkeypatch.setattr(realtime_check, "apply_realtime", lambda **_: RealtimeReport(requested=True))

    def facts(cpu: int | None) -> HostFacts:
        seen.append(cpu)
        return QUIET

    monkeypatch.setattr(realtime_check, "host_facts", facts)
    check_realtime(LoopConfig(window_s=0.01), 0.01)
    assert seen == [1]
