"""Bad input over the wire gets a reply and leaves the loop running; signals stop it cleanly."""

from __future__ import annotations

import json
import signal
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import zmq

from learner.client import LoopClient
from protocol import codec
from protocol.errors import ErrorCode
from protocol.law import LawSpec
from protocol.messages import Baseline, Error, Evaluate, Hello, Rejected, Reply, ResultMessage, StatusRequest
from tests.system.loop_process import PERIODIC, LoopProcess, loop_process

pytestmark = pytest.mark.system


class Peer:
    """A raw DEALER peer: sends arbitrary frames, reads replies with a timeout."""

    def __init__(self, context: zmq.Context[Any], endpoint: str) -> None:
        self.socket: zmq.Socket[Any] = context.socket(zmq.DEALER)
        self.socket.setsockopt(zmq.LINGER, 0)
        self.socket.connect(endpoint)

    def ask(self, *frames: bytes, timeout_s: float = 10.0) -> Reply:
        self.socket.send_multipart(frames)
        while self.socket.poll(int(timeout_s * 1000)):
            reply = codec.decode_reply(self.socket.recv_multipart()[-1])
            if reply.type == "heartbeat" and reply.id is None:
                continue
            if isinstance(reply, ResultMessage):
                continue
            return reply
        raise AssertionError(f"no reply within {timeout_s} s")


@pytest.fixture
def context() -> Iterator[zmq.Context[Any]]:
    ctx: zmq.Context[Any] = zmq.Context()
    yield ctx
    ctx.destroy(linger=0)


def _error(reply: Reply, code: ErrorCode) -> None:
    assert isinstance(reply, Error | Rejected), reply
    assert reply.code is code, reply
    assert reply.message


def test___bad_input___gets_its_error_and_the_loop_goes_on(tmp_path: Path, context: zmq.Context[Any]) -> None:
    # a paced loop (timing matters here); missed deadlines on a shared VM must not void the check of J
    with loop_process(
        tmp_path, "--set", "max_message_bytes=8192", "--set", "max_missed_per_window=100000"
    ) as loop:
        peer = Peer(context, loop.endpoint)
        _error(peer.ask(b"\x00\xffnot msgpack"), ErrorCode.BAD_ENCODING)
        _error(peer.ask(b"", b"\x93\x01\x02\x03"), ErrorCode.BAD_ENCODING)
        wrong_version = peer.ask(codec.encode_map({"v": 99, "type": "status", "id": "q1"}))
        _error(wrong_version, ErrorCode.UNSUPPORTED_VERSION)
        assert wrong_version.id == "q1"
        _error(peer.ask(codec.encode_map({"v": 1, "type": "self_destruct", "id": 2})), ErrorCode.UNKNOWN_TYPE)
        _error(
            peer.ask(codec.encode(Evaluate(id=3, eval_id="big", replay=b"\x00" * 9000))),
            ErrorCode.MESSAGE_TOO_LARGE,
        )
        assert peer.ask(codec.encode(Hello(id=4, client_id="peer"))).type == "welcome"
        assert peer.ask(codec.encode(Baseline(id=5, eval_id="b", window_s=0.5))).type == "accepted"
        bad_law = {"instructions": [[0, 0, 0, 3]], "inputs": ["h1"], "constants": [1.0]}
        _error(
            peer.ask(codec.encode_map({"v": 1, "type": "evaluate", "id": 6, "eval_id": "x", "law": bad_law})),
            ErrorCode.INVALID_LAW,
        )
        too_long = {"instructions": [[0, 0, 0, 1]] * 300, "inputs": ["h1"]}
        _error(
            peer.ask(
                codec.encode_map({"v": 1, "type": "evaluate", "id": 7, "eval_id": "x", "law": too_long})
            ),
            ErrorCode.INVALID_LAW,
        )
        reads_tap_14 = LawSpec(instructions=[(0, 0, 6, 1)], inputs=["s'14"])
        _error(
            peer.ask(codec.encode(Evaluate(id=8, eval_id="x", law=reads_tap_14))), ErrorCode.INPUT_UNAVAILABLE
        )
        _error(
            peer.ask(codec.encode(Evaluate(id=9, eval_id="x", replay=b"\x00\x01\x02\x00"))),
            ErrorCode.INVALID_REPLAY,
        )
        intruder = Peer(context, loop.endpoint)
        _error(intruder.ask(codec.encode(Hello(id=1, client_id="intruder"))), ErrorCode.LEASE_HELD)
        _error(intruder.ask(codec.encode(Evaluate(id=2, eval_id="y", law=PERIODIC))), ErrorCode.LEASE_HELD)
        assert (
            peer.ask(codec.encode(Evaluate(id=10, eval_id="good", law=PERIODIC, window_s=0.5))).type
            == "accepted"
        )
        status = peer.ask(codec.encode(StatusRequest(id=11)))
        assert status.type == "status" and status.fault_reason is None
        assert status.messages_handled >= 14
        with LoopClient("peer", timeout_s=30) as client:
            client.connect(loop.endpoint)
            client.hello()
            result = client.wait_result("good", 60)
            assert result.result.j is not None and result.result.j < 1.0
        for socket in (peer.socket, intruder.socket):
            socket.close(linger=0)
        assert loop.process.poll() is None


def _events(loop: LoopProcess) -> list[dict[str, Any]]:
    return [json.loads(line) for line in loop.log().splitlines() if line.startswith("{")]


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test___signal_mid_evaluation___stops_cleanly_with_valves_off(tmp_path: Path, sig: signal.Signals) -> None:
    # this test is about signals: a loaded machine's missed deadlines must not void the baseline
    with (
        loop_process(tmp_path, "--set", "max_missed_per_window=1000000") as loop,
        LoopClient("sig", timeout_s=30) as client,
    ):
        client.connect(loop.endpoint)
        client.hello()
        client.baseline(window_s=0.5, settle_s=0.0)
        client.submit(PERIODIC, window_s=20.0, settle_s=0.0)
        deadline = time.monotonic() + 60.0
        while (state := client.status().state) != "EVALUATING":
            assert time.monotonic() < deadline, f"the law never started (state {state})"
            time.sleep(0.02)
        assert loop.stop(sig) == 0
    events = _events(loop)
    stopping = next(e for e in events if e["event"] == "loop_stopping")
    assert stopping["signal"] == int(sig) and stopping["state"] == "EVALUATING"
    assert events[-1]["event"] == "loop_stopped"
    assert stopping["daq_lines"] == [0, 0, 0, 0]
