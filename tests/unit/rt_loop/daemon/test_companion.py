"""The companion in-process: admission from the published state, frames to the loop, status, keep-warm."""

from __future__ import annotations

import os
import signal
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import zmq

from protocol import codec
from protocol.errors import ErrorCode
from protocol.law import LawSpec
from protocol.messages import (
    Accepted,
    Baseline,
    Evaluate,
    HeartbeatReply,
    HeartbeatRequest,
    Hello,
    Rejected,
    Reply,
    Status,
    StatusRequest,
    Welcome,
)
from rt_loop.daemon.companion import Companion, _io_thread_priority
from rt_loop.daemon.link import Link, link_pair
from rt_loop.daemon.outcome import BaselineRef
from rt_loop.daemon.queued import unpack_enqueue
from rt_loop.daemon.ring import SampleRing
from rt_loop.daemon.server import LoopServer
from rt_loop.daemon.spawn import _child_setup
from rt_loop.law.compile import compile_law
from tests.unit.rt_loop.daemon.daemon_fakes import ALWAYS_ON, RIG, loop_config


class Harness:
    """A companion serving on a thread; the test plays the loop on the other end of the link."""

    def __init__(self, tmp_path: Path, clock: str = "unpaced", **overrides: Any) -> None:
        (loop_read, loop_write), (child_read, child_write) = link_pair()
        self.loop = Link(loop_read, loop_write)
        config = loop_config(tmp_path, endpoint="tcp://127.0.0.1:*", **overrides)
        ring = SampleRing(0, capacity=16)
        self.companion = Companion(config, RIG, Link(child_read, child_write), ring, ("loop-id", 2000, clock))
        self.endpoint = self.companion.bind()
        self.thread = threading.Thread(target=self.companion.serve, daemon=True)
        self.thread.start()
        self.context = zmq.Context()
        self.client = self.context.socket(zmq.DEALER)
        self.client.setsockopt(zmq.LINGER, 0)
        self.client.connect(self.endpoint)

    def ask(self, message: Any) -> Reply:
        """Send, then the first reply that is not an unsolicited heartbeat."""
        self.client.send(codec.encode(message))
        while True:
            assert self.client.poll(5000), f"no reply to {message}"
            reply = codec.decode_reply(self.client.recv())
            if not (isinstance(reply, HeartbeatReply) and reply.id is None):
                return reply

    def frames(self, want: int, timeout_s: float = 5.0) -> list[Any]:
        got: list[Any] = []
        deadline = time.monotonic() + timeout_s
        while len(got) < want:
            assert time.monotonic() < deadline, f"frames so far: {got}"
            frame = self.loop.receive()
            if frame is None:
                time.sleep(0.001)
            else:
                got.append(frame)
        return got

    def publish(self, **changes: Any) -> None:
        state: dict[str, Any] = {
            "state": "IDLE",
            "phase": None,
            "fault_reason": None,
            "shutting_down": False,
            "clock": "unpaced",
            "q_pa": 137.8,
            "realtime_granted": False,
            "realtime_missing": [],
            "enqueued_seq": 0,
            "current": None,
            "queued": [],
            "op_max_us": {},
        }
        state.update(changes)
        self.loop.send("state", **state)
        time.sleep(0.1)

    def close(self) -> None:
        self.loop.close()
        self.thread.join(5)
        assert not self.thread.is_alive(), "the companion did not stop when the loop closed the link"
        self.client.close(linger=0)
        self.context.term()


@pytest.fixture
def harness(tmp_path: Path) -> Iterator[Harness]:
    h = Harness(tmp_path, queue_depth=2)
    yield h
    h.close()


def test___evaluate___is_accepted_here_and_sent_packed_to_the_loop(harness: Harness) -> None:
    welcome = harness.ask(Hello(id=1, client_id="c"))
    assert isinstance(welcome, Welcome) and welcome.loop_id == "loop-id" and welcome.clock == "unpaced"
    assert harness.frames(1)[0] == {"kind": "lease", "client_id": "c", "reason": "hello"}
    no_baseline = harness.ask(Evaluate(id=2, eval_id="e", law=ALWAYS_ON))
    assert isinstance(no_baseline, Rejected) and no_baseline.code is ErrorCode.NO_BASELINE
    assert isinstance(harness.ask(Baseline(id=3, eval_id="b", window_s=0.05)), Accepted)
    accepted = harness.ask(Evaluate(id=4, eval_id="e", law=ALWAYS_ON))
    assert isinstance(accepted, Accepted) and accepted.queue_position == 1
    baseline, evaluate = (unpack_enqueue(frame) for frame in harness.frames(2))
    assert (baseline.seq, baseline.kind) == (1, "baseline")
    assert (evaluate.seq, evaluate.kind, evaluate.eval_id) == (2, "law", "e")
    assert np.array_equal(evaluate.law_i, compile_law(ALWAYS_ON).law_i)


def test___admission___reads_the_published_state_plus_jobs_sent_since(harness: Harness) -> None:
    harness.ask(Hello(id=1, client_id="c"))
    harness.ask(Baseline(id=2, eval_id="b", window_s=0.05))
    harness.ask(Evaluate(id=3, eval_id="e1", law=ALWAYS_ON))
    full = harness.ask(Evaluate(id=4, eval_id="e2", law=ALWAYS_ON))
    assert isinstance(full, Rejected) and full.code is ErrorCode.QUEUE_FULL
    harness.companion.baseline = BaselineRef(result_id="r1", mean_cp=-0.2)  # b's result was built meanwhile
    harness.publish(state="EVALUATING", enqueued_seq=2, current=[2, "e1", "law"])
    assert isinstance(harness.ask(Evaluate(id=5, eval_id="e2", law=ALWAYS_ON)), Accepted)
    duplicate = harness.ask(Evaluate(id=6, eval_id="e1", law=ALWAYS_ON))
    assert isinstance(duplicate, Rejected)
    assert duplicate.code in (ErrorCode.DUPLICATE_EVAL_ID, ErrorCode.QUEUE_FULL)
    harness.publish(state="FAULT", fault_reason="injected", enqueued_seq=3)
    fault = harness.ask(Evaluate(id=7, eval_id="e3", law=ALWAYS_ON))
    assert isinstance(fault, Rejected) and fault.code is ErrorCode.FAULT and "injected" in fault.message


def test___status___is_answered_here_with_the_handling_figures(harness: Harness) -> None:
    harness.ask(Hello(id=1, client_id="c"))
    status = harness.ask(StatusRequest(id=2))
    assert isinstance(status, Status) and status.state == "IDLE" and status.lease_holder == "c"
    assert status.handle_count_by_type["hello"] == 1 and status.messages_handled >= 1
    assert [frame["kind"] for frame in harness.frames(1)] == ["lease"]
    time.sleep(0.1)
    assert harness.loop.receive() is None, "status needs nothing from the tick thread"


def test___keep_warm___sends_nothing_to_anyone(tmp_path: Path) -> None:
    h = Harness(tmp_path, clock="software", companion_keep_warm_ms=1.0)  # no keep-warm unpaced
    try:
        h.ask(Hello(id=1, client_id="c"))
        h.frames(1)
        time.sleep(0.3)
        assert h.loop.receive() is None, "keep-warm must not reach the loop"
        assert not h.client.poll(0) or codec.decode_reply(h.client.recv()).type == "heartbeat"
    finally:
        h.close()


def test___a_rejected_law___does_not_break_keep_warm(tmp_path: Path) -> None:
    h = Harness(tmp_path, clock="software", companion_keep_warm_ms=1.0)  # no keep-warm unpaced
    try:
        h.ask(Hello(id=1, client_id="c"))
        reads_tap_14 = LawSpec(instructions=[(0, 0, 6, 1)], inputs=["s'14"])
        rejected = h.ask(Evaluate(id=2, eval_id="x", law=reads_tap_14))
        assert isinstance(rejected, Rejected) and rejected.code is ErrorCode.INPUT_UNAVAILABLE
        time.sleep(0.2)
        assert h.thread.is_alive(), "keep-warm on the rejected law must not stop the companion"
        assert h.companion._warm_payload == h.companion._builtin_warm_payload
        assert isinstance(h.ask(HeartbeatRequest(id=3)), HeartbeatReply)
    finally:
        h.close()


def _policy_after_child_setup(tmp_path: Path, realtime: bool) -> tuple[int, bool]:
    """Run the companion's process setup in a forked child; its (scheduling policy, SIGTERM ignored)."""
    read_fd, write_fd = os.pipe()
    pid = os.fork()
    if pid == 0:
        code = 1
        try:
            _child_setup(loop_config(tmp_path, realtime=True), None, realtime=realtime)
            sigterm_ignored = signal.getsignal(signal.SIGTERM) is signal.SIG_IGN
            os.write(write_fd, f"{os.sched_getscheduler(0)} {int(sigterm_ignored)}".encode())
            code = 0
        finally:
            os._exit(code)
    os.close(write_fd)
    _, status = os.waitpid(pid, 0)
    text = os.read(read_fd, 100).decode()
    os.close(read_fd)
    assert os.waitstatus_to_exitcode(status) == 0, text
    policy, flag = text.split()
    return int(policy), flag == "1"


def test___child_setup___real_time_only_when_the_loop_asks_for_it(tmp_path: Path) -> None:
    policy, ignores_sigterm = _policy_after_child_setup(tmp_path, realtime=False)
    assert policy == os.SCHED_OTHER and ignores_sigterm
    policy, _ = _policy_after_child_setup(tmp_path, realtime=True)
    assert policy in (os.SCHED_FIFO, os.SCHED_OTHER)  # FIFO where permitted (root here), else as it was
    if os.geteuid() == 0:
        assert policy == os.SCHED_FIFO


def test___io_thread_priority___one_above_this_thread_below_the_tick_thread(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setattr(os, "sched_getscheduler", lambda pid: os.SCHED_FIFO)
    monkeypatch.setattr(os, "sched_getparam", lambda pid: os.sched_param(60))
    assert _io_thread_priority(80) == 61
    assert _io_thread_priority(61) == 60, "below the tick thread's priority"
    monkeypatch.setattr(os, "sched_getparam", lambda pid: os.sched_param(80))
    assert _io_thread_priority(80) == 79, "a companion thread at the loop's priority: still below the tick"
    monkeypatch.setattr(os, "sched_getscheduler", lambda pid: os.SCHED_OTHER)
    assert _io_thread_priority(80) is None, "no SCHED_FIFO here: leave the I/O thread as it is"


def _thread_priorities_of_a_fifo_server(priority: int) -> list[int]:
    """A forked child at SCHED_FIFO ``priority`` binds a LoopServer as the companion does; its priorities."""
    read_fd, write_fd = os.pipe()
    pid = os.fork()
    if pid == 0:
        code = 1
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
            server = LoopServer(
                "tcp://127.0.0.1:*", max_message_bytes=1 << 16, io_thread_priority=_io_thread_priority(80)
            )
            deadline = time.monotonic() + 5
            while time.monotonic() < deadline and len(os.listdir("/proc/self/task")) < 3:
                time.sleep(0.01)
            found = [os.sched_getparam(int(tid)).sched_priority for tid in os.listdir("/proc/self/task")]
            os.write(write_fd, " ".join(map(str, found)).encode())
            server.close()
            code = 0
        finally:
            os._exit(code)
    os.close(write_fd)
    _, status = os.waitpid(pid, 0)
    text = os.read(read_fd, 200).decode()
    os.close(read_fd)
    assert os.waitstatus_to_exitcode(status) == 0, text
    return [int(p) for p in text.split()]


@pytest.mark.skipif(os.geteuid() != 0, reason="SCHED_FIFO needs root (or CAP_SYS_NICE)")
def test___companion_under_fifo___runs_its_zeromq_io_thread_one_step_above_it() -> None:
    priorities = _thread_priorities_of_a_fifo_server(60)
    assert 61 in priorities and 60 in priorities, priorities
