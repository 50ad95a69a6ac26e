"""Real-time setup reports what it could not set instead of failing."""

from __future__ import annotations

import os

import pytest

from rt_loop.daemon import realtime


def test___not_requested___reports_so_and_touches_nothing(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(os, "sched_setscheduler", lambda *a: pytest.fail("must not be called"))
    report = realtime.apply_realtime(enabled=False, priority=80, cpu=0, mlock=True, timer_slack_ns=1)
    assert not report.granted and "not requested" in report.missing[0]


def test___refusals___are_reported_one_sentence_each(monkeypatch: pytest.MonkeyPatch) -> None:
    def refuse(*_: object) -> None:
        raise PermissionError(1, "Operation not permitted")

    class NoLibc:
        def prctl(self, *_: object) -> int:
            return -1

        def mlockall(self, *_: object) -> int:
            return -1

    monkeypatch.setattr(os, "sched_setscheduler", refuse)
    monkeypatch.setattr(os, "sched_setaffinity", refuse)
    monkeypatch.setattr(realtime, "_libc", lambda: NoLibc())
    report = realtime.apply_realtime(enabled=True, priority=80, cpu=1, mlock=True, timer_slack_ns=1)
    assert not report.granted and not report.mlocked and report.cpus == []
    text = " | ".join(report.missing)
    for fragment in ("SCHED_FIFO", "CPU affinity 1", "mlockall", "timer slack"):
        assert fragment in text


def test___granted_fifo___is_what_results_report(monkeypatch: pytest.MonkeyPatch) -> None:
    calls: list[tuple[object, ...]] = []
    monkeypatch.setattr(os, "sched_setscheduler", lambda *a: calls.append(a))
    monkeypatch.setattr(os, "sched_setaffinity", lambda *a: calls.append(a))
    monkeypatch.setattr(realtime, "_libc", lambda: None)
    report = realtime.apply_realtime(enabled=True, priority=70, cpu=0, mlock=False, timer_slack_ns=1)
    assert report.granted and report.priority == 70 and report.cpus == [0]
    assert any("libc" in m for m in report.missing)


def test___default_cpu___is_the_last_one_or_none(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(os, "sched_getaffinity", lambda _: {0, 1, 3})
    assert realtime.default_cpu() == 3
    monkeypatch.setattr(os, "sched_getaffinity", lambda _: {0})
    assert realtime.default_cpu() is None
