"""Real-time process setup: SCHED_FIFO, CPU affinity, mlockall, timer slack, a frozen gc.

Each step is tried on its own; what could not be set is reported (and logged by the
caller), never fatal: the loop runs without permission and every result says so.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import gc
import os
from dataclasses import dataclass, field

_MCL_CURRENT = 1
_MCL_FUTURE = 2
_PR_SET_TIMERSLACK = 29


@dataclass
class RealtimeReport:
    """What the process asked for and got; ``missing`` holds one sentence per refusal."""

    requested: bool
    sched_fifo: bool = False
    priority: int = 0
    cpus: list[int] = field(default_factory=list)
    mlocked: bool = False
    timer_slack_ns: int | None = None
    gc_frozen: bool = False
    missing: list[str] = field(default_factory=list)

    @property
    def granted(self) -> bool:
        """True when the loop runs under SCHED_FIFO (what every result reports)."""
        return self.sched_fifo


def _libc() -> ctypes.CDLL | None:
    name = ctypes.util.find_library("c")
    try:
        return ctypes.CDLL(name or "libc.so.6", use_errno=True)
    except OSError:
        return None


def default_cpu() -> int | None:
    """The last CPU this process may run on (the first is left to the OS and the learner)."""
    try:
        cpus = sorted(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return None
    return cpus[-1] if len(cpus) > 1 else None


def apply_realtime(
    *,
    enabled: bool,
    priority: int,
    cpu: int | None,
    mlock: bool,
    timer_slack_ns: int,
) -> RealtimeReport:
    """Try each setting; return what was granted and why the rest was not."""
    report = RealtimeReport(requested=enabled)
    if not enabled:
        report.missing.append("real-time setup not requested (--no-realtime or an unpaced clock)")
        return report
    libc = _libc()
    if cpu is not None:
        try:
            os.sched_setaffinity(0, {cpu})
            report.cpus = [cpu]
        except (OSError, ValueError) as exc:
            report.missing.append(f"CPU affinity {cpu}: {exc}")
    if libc is not None:
        if libc.prctl(_PR_SET_TIMERSLACK, ctypes.c_ulong(timer_slack_ns), 0, 0, 0) == 0:
            report.timer_slack_ns = timer_slack_ns
        else:
            report.missing.append(f"timer slack {timer_slack_ns} ns: {os.strerror(ctypes.get_errno())}")
        if mlock:
            if libc.mlockall(_MCL_CURRENT | _MCL_FUTURE) == 0:
                report.mlocked = True
            else:
                report.missing.append(
                    f"mlockall: {os.strerror(ctypes.get_errno())} (raise LimitMEMLOCK / ulimit -l)"
                )
    else:
        report.missing.append("libc not found: no timer slack, no mlockall")
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        report.sched_fifo = True
        report.priority = priority
    except (OSError, AttributeError) as exc:
        report.missing.append(f"SCHED_FIFO priority {priority}: {exc} (needs CAP_SYS_NICE or LimitRTPRIO)")
    return report


def drop_realtime(report: RealtimeReport) -> None:
    """Back to SCHED_OTHER (before shutdown work that may block)."""
    if report.sched_fifo:
        try:
            os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
        except OSError:
            return
        report.sched_fifo = False


def freeze_gc(report: RealtimeReport) -> None:
    """Collect once, move every survivor to the permanent generation and stop automatic collection."""
    gc.collect()
    gc.freeze()
    gc.disable()
    report.gc_frozen = True


def collect_between_evaluations() -> None:
    """The youngest generation, between evaluations, in a tick's slack (the only time the loop collects)."""
    gc.collect(0)


__all__ = [
    "RealtimeReport",
    "apply_realtime",
    "collect_between_evaluations",
    "default_cpu",
    "drop_realtime",
    "freeze_gc",
]
