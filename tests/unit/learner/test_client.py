"""LoopClient against a scripted fake loop (a ROUTER in a thread): replies, results, drops, heartbeats."""

from __future__ import annotations

import re
import threading
import time
from collections.abc import Callable, Iterator
from datetime import UTC, datetime
from typing import Any

import pytest
import zmq
from pydantic import BaseModel

from learner.client import LoopClient, LoopRejectedError, LoopTimeoutError
from protocol import codec
from protocol.errors import ErrorCode
from protocol.law import LawSpec
from protocol.messages import (
    Accepted,
    HeartbeatReply,
    Limits,
    Ok,
    Rejected,
    Request,
    ResultMessage,
    RigDescription,
    Welcome,
)
from protocol.results import EvaluationResult, TimingStats

LAW = LawSpec(instructions=[(0, 0, 0, 1)], inputs=["h7"])
Script = Callable[[Request], list[BaseModel]]


def welcome(request: Request) -> Welcome:
    return Welcome(
        id=request.id,
        session="tok",
        loop_id="fake",
        software_version="0",
        state="IDLE",
        rig=RigDescription(
            name="r",
            daq="sim",
            sample_rate_hz=2000,
            n_sensors=16,
            feedback_sensors=[1],
            actuators=["top"],
            valve_lines=["l"],
            calibration_hash="c",
            q_kind="constant",
        ),
        limits=Limits(
            max_instructions=8,
            max_message_bytes=4096,
            queue_depth=2,
            max_window_s=1.0,
            min_baseline_window_s=0.1,
            max_replay_ticks=10,
            operators=["+"],
        ),
        clock="unpaced",
        realtime_granted=False,
        rest_s=0.0,
        default_settle_s=0.1,
        default_window_s=0.1,
        heartbeat_interval_s=0.05,
        lease_timeout_s=1.0,
    )


def result(eval_id: str, result_id: str, request_id: Any = None) -> ResultMessage:
    body = EvaluationResult(
        law_hash="h",
        j=0.9,
        mean_cp=-0.1,
        window_s=0.1,
        window_samples=200,
        settle_s=0.0,
        rest_s=0.0,
        duty_cycle=[0.0] * 4,
        switch_count=[0] * 4,
        nan_holds=0,
        guard_deferrals=0,
        timing=TimingStats(clock="unpaced", ticks=200, missed_deadlines=0, late_samples=0),
        q_pa=1.0,
        calibration_hash="c",
        started_utc=datetime.now(UTC),
        first_sample_index=0,
        software_version="0",
        daq="sim",
    )
    return ResultMessage(id=request_id, result_id=result_id, eval_id=eval_id, result=body)


class FakeLoop(threading.Thread):
    """Answers each request with what ``script`` returns; records every request and its sender."""

    def __init__(self, script: Script) -> None:
        super().__init__(daemon=True)
        self.context: zmq.Context[Any] = zmq.Context()
        self.socket: zmq.Socket[Any] = self.context.socket(zmq.ROUTER)
        self.socket.setsockopt(zmq.LINGER, 0)
        self.socket.bind("tcp://127.0.0.1:*")
        self.endpoint = self.socket.getsockopt_string(zmq.LAST_ENDPOINT)
        self.script = script
        self.requests: list[tuple[bytes, Request]] = []
        self.done = threading.Event()

    def run(self) -> None:
        while not self.done.is_set():
            if not self.socket.poll(20):
                continue
            identity, payload = self.socket.recv_multipart()
            request = codec.decode_request(payload)
            self.requests.append((identity, request))
            for reply in self.script(request):
                self.socket.send_multipart([identity, codec.encode(reply)])
        self.socket.close(linger=0)
        self.context.term()


@pytest.fixture
def fake() -> Iterator[Callable[[Script], FakeLoop]]:
    loops: list[FakeLoop] = []

    def start(script: Script) -> FakeLoop:
        loop = FakeLoop(script)
        loop.start()
        loops.append(loop)
        return loop

    yield start
    for loop in loops:
        loop.done.set()
        loop.join(5)


def standard(request: Request) -> list[BaseModel]:
    if request.type == "hello":
        return [welcome(request)]
    if request.type == "evaluate":
        assert request.eval_id
        eid = request.eval_id
        return [
            Accepted(id=request.id, eval_id=eid, queue_position=0),
            HeartbeatReply(state="EVALUATING"),
            result(eid, f"r-{eid}", request.id),
            result(eid, f"r-{eid}", request.id),
        ]
    if request.type == "heartbeat":
        return [HeartbeatReply(id=request.id, state="IDLE")]
    return [Ok(id=request.id)]


def test___no_loop_listening___times_out_naming_the_endpoint() -> None:
    with LoopClient("c", timeout_s=0.2) as client:
        client.connect("tcp://127.0.0.1:1")
        with pytest.raises(LoopTimeoutError, match=re.escape("tcp://127.0.0.1:1")):
            client.hello()


def test___results_resent___are_delivered_once_and_others_wait(fake: Callable[[Script], FakeLoop]) -> None:
    loop = fake(standard)
    with LoopClient("c", timeout_s=5, heartbeat=False) as client:
        client.connect(loop.endpoint)
        assert client.hello().session == "tok"
        first = client.submit(LAW, eval_id="e1")
        second = client.submit(LAW, eval_id="e2")
        assert (first, second) == ("e1", "e2")
        assert client.wait_result("e2", 5).result_id == "r-e2"
        assert client.poll_result(0.3).result_id == "r-e1"  # type: ignore[union-attr]
        assert client.poll_result(0.2) is None
        client.ack("r-e1")
    assert [r.type for _, r in loop.requests] == ["hello", "evaluate", "evaluate", "ack"]


def test___ack_without_waiting___its_ok_is_taken_in_with_the_next_reply(
    fake: Callable[[Script], FakeLoop],
) -> None:
    loop = fake(standard)
    with LoopClient("c", timeout_s=5, heartbeat=False) as client:
        client.connect(loop.endpoint)
        client.hello()
        client.submit(LAW, eval_id="e1")
        assert client.wait_result("e1", 5).result_id == "r-e1"
        client.ack("r-e1", wait=False)
        client.submit(LAW, eval_id="e2")
        assert client.heartbeat().state == "IDLE"
        assert client.wait_result("e2", 5).result_id == "r-e2"
        assert client.poll(0.2) is None, "the ack's ok is neither a result nor a dropped-job notice"
    assert [r.type for _, r in loop.requests] == ["hello", "evaluate", "ack", "evaluate", "heartbeat"]


def test___rejected_request___raises_with_its_code(fake: Callable[[Script], FakeLoop]) -> None:
    def refuse(request: Request) -> list[BaseModel]:
        return [Rejected(id=request.id, code=ErrorCode.LEASE_HELD, message="client 'x' holds the lease")]

    with LoopClient("c", timeout_s=5, heartbeat=False) as client:
        client.connect(fake(refuse).endpoint)
        with pytest.raises(LoopRejectedError) as info:
            client.hello()
    assert info.value.code is ErrorCode.LEASE_HELD and "holds the lease" in str(info.value)


def test___dropped_job___surfaces_in_wait_result_and_poll(fake: Callable[[Script], FakeLoop]) -> None:
    def drop(request: Request) -> list[BaseModel]:
        if request.type == "evaluate":
            eid = request.eval_id
            return [
                Accepted(id=request.id, eval_id=eid, queue_position=1),
                Rejected(id=request.id, code=ErrorCode.FAULT, message="FAULT", eval_id=eid),
            ]
        return standard(request)

    with LoopClient("c", timeout_s=5, heartbeat=False) as client:
        client.connect(fake(drop).endpoint)
        client.hello()
        eid = client.submit(LAW)
        with pytest.raises(LoopRejectedError) as info:
            client.wait_result(eid, 5)
        assert info.value.code is ErrorCode.FAULT and info.value.eval_id == eid
        client.submit(LAW, eval_id="e9")
        notice = client.poll(5)
        assert isinstance(notice, Rejected) and notice.eval_id == "e9"


def test___heartbeat_thread___sends_the_session_from_its_own_socket(
    fake: Callable[[Script], FakeLoop],
) -> None:
    loop = fake(standard)
    with LoopClient("c", timeout_s=5) as client:
        client.connect(loop.endpoint)
        client.hello()
        pause = threading.Event()
        deadline = time.monotonic() + 30.0
        while sum(r.type == "heartbeat" for _, r in loop.requests) < 3 and time.monotonic() < deadline:
            pause.wait(0.02)
    beats = [(identity, r) for identity, r in loop.requests if r.type == "heartbeat"]
    assert len(beats) >= 3 and all(r.session == "tok" for _, r in beats)
    hello_identity = loop.requests[0][0]
    assert all(identity != hello_identity for identity, _ in beats)


def test___bad_replay___is_refused_before_sending(fake: Callable[[Script], FakeLoop]) -> None:
    loop = fake(standard)
    with LoopClient("c", timeout_s=5, heartbeat=False) as client:
        client.connect(loop.endpoint)
        client.hello()
        with pytest.raises(ValueError, match="N x 4"):
            client.submit(replay=b"\x01\x00\x01")
    assert [r.type for _, r in loop.requests] == ["hello"]


def test___request_before_connect___explains() -> None:
    with pytest.raises(Exception, match="connect"):
        LoopClient("c").status()


def test___generated_eval_ids___are_distinct_twelve_hex_digits(fake: Callable[[Script], FakeLoop]) -> None:
    with LoopClient("c", timeout_s=5, heartbeat=False) as client:
        client.connect(fake(standard).endpoint)
        client.hello()
        ids = [client.submit(LAW) for _ in range(4)]
    assert all(re.fullmatch(r"eval-[0-9a-f]{12}", eval_id) for eval_id in ids), ids
    assert len(set(ids)) == 4


def test___nothing_waiting___poll_with_no_time_returns_none(fake: Callable[[Script], FakeLoop]) -> None:
    with LoopClient("c", timeout_s=5, heartbeat=False) as client:
        client.connect(fake(standard).endpoint)
        client.hello()
        assert client.poll_result(0) is None
        assert client.poll(0) is None
        assert client.heartbeat().state == "IDLE", "the socket still answers after a zero-time receive"
