"""``lgpc loop --check-realtime``: measure this host's empty-loop floor and say what it can hold.

For ``seconds`` the loop's own clock (sleep then spin to each 2 kHz deadline, with the
loop's real-time setup: SCHED_FIFO, CPU, mlockall, timer slack) runs with no work at all.
From the wake-up lateness and missed deadlines it reports, per window of ``window_s``, how
many deadlines a window misses (per 10^4 ticks), its longest run of late ticks, and so which
``max_missed_per_1e4_ticks`` / ``max_late_run_ticks`` (or, when set, ``max_missed_per_window``)
and ``fault_missed_per_window`` settings the host holds, and
what to change (PREEMPT_RT, isolcpus, nohz_full, IRQ affinity, frequency governor, idle
states) when it does not.
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TypeVar

from rt_loop.daemon.config import LoopConfig
from rt_loop.daemon.realtime import apply_realtime, default_cpu, drop_realtime
from rt_loop.daemon.timing import Histogram, wait_until

PERIOD_NS = 500_000
Number = TypeVar("Number", int, float)


@dataclass(frozen=True)
class FloorRun:
    """The empty loop: lateness, and per window its ticks, misses and longest run of late ticks."""

    ticks: int
    lateness: Histogram
    missed: int
    ticks_per_window: list[int]
    missed_per_window: list[int]
    late_run_per_window: list[int]
    longest_late_run: int
    sched_fifo: bool
    realtime_missing: list[str]


@dataclass(frozen=True)
class HostFacts:
    """What the kernel and the CPU settings say about real-time use."""

    preempt_rt: bool
    cmdline: str
    governors: list[str]
    idle_states: list[str]
    cpu: int | None
    default_irq_affinity: str | None

    def has_boot_parameter(self, name: str) -> bool:
        """True when ``name=`` (or ``name``) is on the kernel command line."""
        return any(part == name or part.startswith(f"{name}=") for part in self.cmdline.split())


@dataclass
class Verdict:
    """What the host holds and what to change."""

    lines: list[str] = field(default_factory=list)
    advice: list[str] = field(default_factory=list)
    holds: bool = True


def loop_cpu(config: LoopConfig) -> int | None:
    """The CPU the loop would be pinned to (read before pinning: afterwards only that one is left)."""
    return config.cpu if config.cpu is not None else default_cpu()


def run_empty_loop(seconds: float, config: LoopConfig, cpu: int | None = None) -> FloorRun:
    """The loop's clock with its real-time setup and no work, for ``seconds``, on ``cpu`` or the loop's."""
    cpu = cpu if cpu is not None else loop_cpu(config)
    report = apply_realtime(
        enabled=config.realtime,
        priority=config.rt_priority,
        cpu=cpu,
        mlock=config.mlock,
        timer_slack_ns=config.timer_slack_ns,
    )
    margin_ns = int(config.sleep_margin_us * 1000)
    per_window = max(1, round(config.window_s * 1e9 / PERIOD_NS))
    n_ticks = max(1, int(seconds * 1e9 / PERIOD_NS))
    lateness = Histogram()
    n_windows = math.ceil(n_ticks / per_window)
    windows = [0] * n_windows
    runs = [0] * n_windows
    sizes = [min(per_window, n_ticks - w * per_window) for w in range(n_windows)]
    missed = longest = run = window_run = 0
    try:
        t0 = time.perf_counter_ns() + PERIOD_NS
        for k in range(n_ticks):
            deadline = t0 + k * PERIOD_NS
            wake = wait_until(deadline, margin_ns)
            lateness.record(wake - deadline)
            w = k // per_window
            if w * per_window == k:
                window_run = 0
            if time.perf_counter_ns() > deadline + PERIOD_NS:
                missed += 1
                windows[w] += 1
                run += 1
                window_run += 1
                runs[w] = max(runs[w], window_run)
                longest = max(longest, run)
            else:
                run = window_run = 0
    finally:
        granted = report.sched_fifo
        drop_realtime(report)
    return FloorRun(n_ticks, lateness, missed, sizes, windows, runs, longest, granted, list(report.missing))


def _read(path: str) -> str:
    try:
        return Path(path).read_text().strip()
    except OSError:
        return ""


def host_facts(cpu: int | None) -> HostFacts:
    """Read /proc and /sys: PREEMPT_RT, boot parameters, governors, idle states, IRQ affinity."""
    version = _read("/proc/version")
    preempt_rt = _read("/sys/kernel/realtime") == "1" or "PREEMPT_RT" in version or "PREEMPT RT" in version
    cpus = Path("/sys/devices/system/cpu")
    governors = sorted({_read(str(p)) for p in cpus.glob("cpu[0-9]*/cpufreq/scaling_governor")} - {""})
    states = []
    which = cpu if cpu is not None else 0
    for state in sorted((cpus / f"cpu{which}" / "cpuidle").glob("state*")):
        if _read(str(state / "disable")) != "1":
            states.append(_read(str(state / "name")) or state.name)
    affinity = _read("/proc/irq/default_smp_affinity") or None
    return HostFacts(preempt_rt, _read("/proc/cmdline"), governors, states, cpu, affinity)


def _percentile(values: list[Number], q: float) -> Number:
    """The q-quantile of ``values`` (nearest rank; the values are never empty here)."""
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, max(0, math.ceil(q * len(ordered)) - 1))]


def _rate_ceiling(value: float) -> float:
    """``value`` rounded up to one decimal (a setting that holds it)."""
    return math.ceil(value * 10 - 1e-9) / 10


def _judge_rate(
    out: Verdict, over: int, n_windows: int, rates: list[float], late_runs: list[int], config: LoopConfig
) -> None:
    """The verdict under ``max_missed_per_1e4_ticks`` and ``max_late_run_ticks`` (the default rule)."""
    keys = (
        f"max_missed_per_1e4_ticks = {config.max_missed_per_1e4_ticks:g} and "
        f"max_late_run_ticks = {config.max_late_run_ticks}"
    )
    rate_needed = _rate_ceiling(_percentile(rates, 0.99))
    run_needed = _percentile(late_runs, 0.99)
    holds = f"max_missed_per_1e4_ticks = {rate_needed:g} and max_late_run_ticks = {run_needed}"
    if over:
        out.holds = False
        out.lines.append(
            f"this host does not hold {keys}: an empty loop already breaks them in {over} of {n_windows} "
            f"windows; it holds {holds} (99 % of windows; the loop's own work comes on top, so leave "
            "margin), or make the host real-time (below)"
        )
    else:
        out.lines.append(
            f"this host holds {keys} (the empty loop needs {holds}; the rest is margin for the loop's work)"
        )


def _judge_count(out: Verdict, over: int, windows: list[int], limit: int) -> None:
    """The verdict under ``max_missed_per_window`` (set, it overrides the rate rule)."""
    needed = _percentile(windows, 0.99)
    if over:
        out.holds = False
        out.lines.append(
            f"this host does not hold max_missed_per_window = {limit}: an empty loop already misses more "
            f"in {over} windows; it holds max_missed_per_window = {needed} (99 % of windows), or unset "
            "max_missed_per_window to use max_missed_per_1e4_ticks and max_late_run_ticks, or make the "
            "host real-time (below)"
        )
    else:
        out.lines.append(f"this host holds max_missed_per_window = {limit}")


def verdict(run: FloorRun, facts: HostFacts, config: LoopConfig) -> Verdict:
    """What the measured floor means for the configured window rules, and what to change."""
    out = Verdict()
    lat = run.lateness
    per_1e4 = run.missed * 1e4 / max(run.ticks, 1)
    windows = run.missed_per_window
    rates = [m * 1e4 / max(n, 1) for m, n in zip(windows, run.ticks_per_window, strict=True)]
    late_runs = run.late_run_per_window
    policy = config.miss_policy
    rate_hz = round(1e9 / PERIOD_NS)
    over = sum(
        1
        for m, n, r in zip(windows, run.ticks_per_window, late_runs, strict=True)
        if policy.violations(m, n, r, rate_hz)
    )
    faults = sum(1 for n in windows if n > config.fault_missed_per_window)
    out.lines += [
        f"empty loop: {run.ticks} ticks at 2 kHz, {'SCHED_FIFO' if run.sched_fifo else 'not real-time'}"
        + (f" ({'; '.join(run.realtime_missing)})" if run.realtime_missing else ""),
        f"wake-up lateness: p50 {lat.quantile_us(0.5):.0f} us, p99 {lat.quantile_us(0.99):.0f} us, "
        f"p99.9 {lat.quantile_us(0.999):.0f} us, max {lat.max_us:.0f} us",
        f"missed deadlines: {run.missed} ({per_1e4:.2f} per 10^4 ticks), longest run of late ticks "
        f"{run.longest_late_run}",
        f"per {config.window_s:g} s window ({len(windows)}): missed {min(windows)}..{max(windows)} (median "
        f"{_percentile(windows, 0.5)}), {min(rates):.2f}..{max(rates):.2f} per 10^4 ticks, longest late run "
        f"{min(late_runs)}..{max(late_runs)} ticks; {faults} over fault_missed_per_window = "
        f"{config.fault_missed_per_window}",
    ]
    if policy.max_missed_per_window is not None:
        _judge_count(out, over, windows, policy.max_missed_per_window)
    else:
        _judge_rate(out, over, len(windows), rates, late_runs, config)
    if faults:
        out.holds = False
        out.lines.append(
            f"fault_missed_per_window = {config.fault_missed_per_window} would FAULT the loop "
            f"on {faults} windows"
        )
    if not run.sched_fifo:
        out.advice.append(
            "SCHED_FIFO was refused: run as the lgpc service (LimitRTPRIO=95) or give the user rtprio "
            "(/etc/security/limits.d: @lgpc - rtprio 95)"
        )
    if not facts.preempt_rt:
        out.advice.append(
            "the kernel is not PREEMPT_RT: install a real-time kernel (e.g. linux-image-rt-amd64)"
        )
    cpu = facts.cpu
    for name in ("isolcpus", "nohz_full", "rcu_nocbs"):
        if not facts.has_boot_parameter(name):
            target = f"{name}={cpu}" if cpu is not None else f"{name}=<loop cpu>"
            out.advice.append(f"boot parameter {target} keeps the kernel off the loop's CPU")
    if not facts.has_boot_parameter("irqaffinity"):
        out.advice.append(
            "boot parameter irqaffinity=0 (or /proc/irq/*/smp_affinity) keeps interrupts off the loop's CPU"
            + (
                f" (default_smp_affinity is {facts.default_irq_affinity})"
                if facts.default_irq_affinity
                else ""
            )
        )
    if facts.governors and facts.governors != ["performance"]:
        out.advice.append(
            f"CPU frequency governor {'/'.join(facts.governors)}: set 'performance' (cpupower frequency-set "
            "-g performance)"
        )
    deep = [s for s in facts.idle_states if s.upper() not in ("POLL", "C1", "C1E")]
    if deep:
        out.advice.append(
            f"deep idle states enabled on the loop's CPU ({', '.join(deep)}): disable them in the BIOS "
            "(C-states) or with processor.max_cstate=1 intel_idle.max_cstate=0"
        )
    return out


def check_realtime(config: LoopConfig, seconds: float) -> tuple[Verdict, FloorRun]:
    """Measure, then judge; the caller prints ``verdict.lines`` and ``verdict.advice``."""
    cpu = loop_cpu(config)
    run = run_empty_loop(seconds, config, cpu)
    return verdict(run, host_facts(cpu), config), run


def print_check(config: LoopConfig, seconds: float) -> int:
    """``lgpc loop --check-realtime``: 0 when the host holds the configured window rules, else 1."""
    print(f"measuring the empty loop for {seconds:g} s (pid {os.getpid()}) ...", flush=True)
    result, _ = check_realtime(config, seconds)
    for line in result.lines:
        print(line)
    if result.advice:
        print("to do better:")
        for item in result.advice:
            print(f"  - {item}")
    return 0 if result.holds else 1
