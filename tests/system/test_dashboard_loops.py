"""The dashboard against a real loop process: status without the lease, bounded polling, control actions."""

from __future__ import annotations

import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from learner.client import LoopClient
from learner.dashboard import control
from learner.dashboard.loops import MIN_POLL_S, LoopUnreachableError, LoopWatcher, probe
from tests.system.loop_process import LoopProcess, loop_process

pytestmark = pytest.mark.system


@pytest.fixture(scope="module")
def loop(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LoopProcess]:
    with loop_process(tmp_path_factory.mktemp("dashboard-loop"), "--unpaced") as running:
        yield running


def _wait_for(predicate, timeout_s: float = 30.0) -> None:  # type: ignore[no-untyped-def]
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError("condition not met within the timeout")
        time.sleep(0.02)


def test___watcher___reports_the_loop_state_without_taking_the_lease(loop: LoopProcess) -> None:
    probe(loop.endpoint, 10.0)
    watcher = LoopWatcher(loop.endpoint, poll_s=0.25, timeout_s=5.0)
    watcher.start()
    try:
        _wait_for(lambda: watcher.view()["answering"] is True)
        view = watcher.view()
        assert view["status"]["state"] == "IDLE" and view["status"]["lease_holder"] is None
        assert view["status"]["clock"] == "unpaced"
    finally:
        watcher.stop()
        watcher.join(10)


def test___watcher___sends_at_most_four_requests_per_second(loop: LoopProcess) -> None:
    watcher = LoopWatcher(loop.endpoint, poll_s=0.01, timeout_s=5.0)
    assert watcher.poll_s == MIN_POLL_S
    started = time.monotonic()
    watcher.start()
    try:
        _wait_for(lambda: watcher.requests >= 3)
    finally:
        watcher.stop()
        watcher.join(10)
    elapsed = time.monotonic() - started
    assert watcher.requests <= 1 + elapsed / MIN_POLL_S


def test___loop_that_stops_answering___shows_as_not_answering(tmp_path: Path) -> None:
    with loop_process(tmp_path, "--unpaced") as short_lived:
        watcher = LoopWatcher(short_lived.endpoint, poll_s=0.25, timeout_s=0.5)
        watcher.start()
        try:
            _wait_for(lambda: watcher.view()["answering"] is True)
            assert short_lived.stop() == 0
            _wait_for(lambda: watcher.view()["answering"] is False)
            assert "no reply to status" in watcher.view()["error"]
        finally:
            watcher.stop()
            watcher.join(10)
        with pytest.raises(LoopUnreachableError, match="did not answer a status request"):
            probe(short_lived.endpoint, 0.5)


def test___control___abort_and_reset_take_and_return_the_lease(loop: LoopProcess) -> None:
    aborted = control.act(loop.endpoint, "abort")
    assert aborted.ok and aborted.message == "nothing to abort"
    refused = control.act(loop.endpoint, "reset")
    assert not refused.ok and "bad_state" in refused.message
    with LoopClient("someone-else", heartbeat=False) as client:
        client.connect(loop.endpoint)
        assert client.status().lease_holder is None
    assert not control.act(loop.endpoint, "shutdown").ok


def test___control___is_refused_while_a_learner_holds_the_lease(loop: LoopProcess) -> None:
    with LoopClient("the-learner") as learner:
        learner.connect(loop.endpoint)
        learner.hello()
        outcome = control.act(loop.endpoint, "abort")
        assert not outcome.ok and "lease_held" in outcome.message
        assert learner.status().lease_holder == "the-learner"
        learner.bye()
