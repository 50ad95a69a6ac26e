"""The daemon with its companion on a thread serving the ROUTER socket; DEALER sockets as clients."""

from __future__ import annotations

import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import zmq

from protocol import codec
from protocol.errors import ErrorCode
from protocol.law import LawSpec
from protocol.messages import (
    Baseline,
    Bye,
    Error,
    Evaluate,
    HeartbeatReply,
    HeartbeatRequest,
    Hello,
    Rejected,
    Reply,
    ResultMessage,
    StatusRequest,
    Welcome,
)
from rt_loop.daemon.companion import Companion
from rt_loop.daemon.loop import LoopDaemon
from rt_loop.daemon.spawn import CompanionThread
from rt_loop.daemon.states import LoopState
from tests.unit.rt_loop.daemon.daemon_fakes import ALWAYS_ON, RIG, RecordingDaq, loop_config


class Sockets:
    """DEALER sockets of one test, all closed (linger 0) at teardown."""

    def __init__(self) -> None:
        self.context: zmq.Context[Any] = zmq.Context()
        self.open: list[zmq.Socket[Any]] = []

    def close(self) -> None:
        for socket in self.open:
            _BACKLOG.pop(id(socket), None)
            socket.close(linger=0)
        self.context.term()


@pytest.fixture
def context() -> Iterator[Sockets]:
    sockets = Sockets()
    yield sockets
    sockets.close()


def _daemon(tmp_path: Path, **overrides: Any) -> LoopDaemon:
    config = loop_config(tmp_path, endpoint="tcp://127.0.0.1:*", **overrides)
    daemon = LoopDaemon(config, RIG, RecordingDaq(), front="thread")
    daemon.start()
    return daemon


def _companion(daemon: LoopDaemon) -> Companion:
    handle = daemon.companion
    assert isinstance(handle, CompanionThread)
    return handle.companion


@pytest.fixture
def daemon(tmp_path: Path) -> Iterator[LoopDaemon]:
    loop = _daemon(tmp_path, lease_timeout_s=0.3, max_message_bytes=8192)
    yield loop
    loop.shutdown()


def _dealer(context: Sockets, daemon: LoopDaemon) -> zmq.Socket[Any]:
    socket: zmq.Socket[Any] = context.context.socket(zmq.DEALER)
    socket.setsockopt(zmq.LINGER, 0)
    socket.connect(daemon.endpoint)
    context.open.append(socket)
    return socket


_BACKLOG: dict[int, list[Reply]] = {}


def _replies(
    daemon: LoopDaemon, socket: zmq.Socket[Any], want: int = 1, max_ticks: int = 20_000
) -> list[Reply]:
    """Tick until ``want`` non-heartbeat messages arrived on ``socket`` (bounded); extras stay queued."""
    got = _BACKLOG.setdefault(id(socket), [])
    deadline = time.monotonic() + 30.0
    while len(got) < want:
        assert time.monotonic() < deadline, f"only {len(got)} of {want} replies within 30 s"
        daemon.run(max_ticks=20)
        while socket.poll(2):
            reply = codec.decode_reply(socket.recv_multipart()[-1])
            if not (isinstance(reply, HeartbeatReply) and reply.id is None):
                got.append(reply)
    taken, got[:] = got[:want], got[want:]
    return taken


def _ask(daemon: LoopDaemon, socket: zmq.Socket[Any], payload: bytes) -> Reply:
    socket.send(payload)
    return _replies(daemon, socket)[0]


def test___second_client___is_refused_while_the_lease_is_held(daemon: LoopDaemon, context: Any) -> None:
    first, second = _dealer(context, daemon), _dealer(context, daemon)
    assert isinstance(_ask(daemon, first, codec.encode(Hello(id=1, client_id="a"))), Welcome)
    refused = _ask(daemon, second, codec.encode(Hello(id=2, client_id="b")))
    assert isinstance(refused, Rejected) and refused.code is ErrorCode.LEASE_HELD and "'a'" in refused.message
    not_yours = _ask(daemon, second, codec.encode(Baseline(id=3, eval_id="x")))
    assert isinstance(not_yours, Rejected) and not_yours.code is ErrorCode.LEASE_HELD
    assert _ask(daemon, first, codec.encode(Bye(id=4))).type == "ok"
    assert isinstance(_ask(daemon, second, codec.encode(Hello(id=5, client_id="b"))), Welcome)


def test___request_without_a_lease___is_refused_no_lease(daemon: LoopDaemon, context: Any) -> None:
    socket = _dealer(context, daemon)
    reply = _ask(daemon, socket, codec.encode(Baseline(id=1, eval_id="x")))
    assert isinstance(reply, Rejected) and reply.code is ErrorCode.NO_LEASE
    assert _ask(daemon, socket, codec.encode(StatusRequest(id=2))).type == "status"


@pytest.mark.parametrize(
    ("frames", "code"),
    [
        ([b"\x00garbage\xff"], ErrorCode.BAD_ENCODING),
        (
            [b"", codec.encode_map({"v": 7, "type": "hello", "id": 1, "client_id": "a"})],
            ErrorCode.UNSUPPORTED_VERSION,
        ),
        ([codec.encode_map({"v": 1, "type": "fly", "id": 1})], ErrorCode.UNKNOWN_TYPE),
        ([codec.encode(Evaluate(id=1, eval_id="e", replay=b"\x00" * 9000))], ErrorCode.MESSAGE_TOO_LARGE),
        (
            [
                codec.encode_map(
                    {
                        "v": 1,
                        "type": "evaluate",
                        "id": 1,
                        "eval_id": "e",
                        "law": {"instructions": [[0, 0, 0, 0]], "inputs": ["h1"], "constants": [1.0]},
                    }
                )
            ],
            None,
        ),
        (
            [
                codec.encode_map(
                    {
                        "v": 1,
                        "type": "evaluate",
                        "id": 1,
                        "eval_id": "e",
                        "law": {"instructions": [[0, 0, 0, 5]], "inputs": ["h1"]},
                    }
                )
            ],
            ErrorCode.INVALID_LAW,
        ),
    ],
    ids=["garbage", "version", "type", "oversized", "no-lease", "law"],
)
def test___bad_input___gets_a_reply_and_the_loop_carries_on(
    daemon: LoopDaemon, context: Any, frames: list[bytes], code: ErrorCode | None
) -> None:
    socket = _dealer(context, daemon)
    socket.send_multipart(frames)
    reply = _replies(daemon, socket)[0]
    if code is None:
        assert isinstance(reply, Rejected) and reply.code is ErrorCode.NO_LEASE
    else:
        assert isinstance(reply, Error) and reply.code is code and reply.message
    assert isinstance(_ask(daemon, socket, codec.encode(Hello(id=9, client_id="ok"))), Welcome)
    assert daemon.state is LoopState.IDLE and daemon.companion.thread.is_alive()  # type: ignore[union-attr]


def test___lease_lapse___finishes_the_running_job_keeps_its_result_drops_the_queue(
    tmp_path: Path, context: Any
) -> None:
    daemon = _daemon(tmp_path, lease_timeout_s=1.0, window_s=40.0)
    try:
        first = _dealer(context, daemon)
        _ask(daemon, first, codec.encode(Hello(id=1, client_id="a")))
        first.send(codec.encode(Baseline(id=2, eval_id="b", window_s=0.05)))
        first.send(codec.encode(Evaluate(id=3, eval_id="e1", law=ALWAYS_ON)))
        first.send(codec.encode(Evaluate(id=4, eval_id="e2", law=ALWAYS_ON)))
        _replies(daemon, first, want=3)
        window_by = time.monotonic() + 30.0
        while not (daemon.state is LoopState.EVALUATING and daemon.phase == "window"):
            assert time.monotonic() < window_by, f"e1 not measuring within 30 s ({daemon.state})"
            daemon.run(max_ticks=50)
        lapse_by = time.monotonic() + 5.0
        while _companion(daemon).server.lease is not None:  # type: ignore[union-attr]
            assert time.monotonic() < lapse_by
            daemon.run(max_ticks=50)
        while daemon.queue:  # the companion's lapse frame reaches the tick thread a little later
            assert time.monotonic() < lapse_by, "the loop kept its queue after the lease lapsed"
            daemon.run(max_ticks=1)
        assert daemon.current is not None and daemon.current.eval_id == "e1" and not daemon.queue
        idle_by = time.monotonic() + 60.0
        while daemon.state.value != "IDLE":
            assert time.monotonic() < idle_by, "e1 did not finish within 60 s"
            daemon.run(max_ticks=500)
        spooled_by = time.monotonic() + 10.0
        while len(_companion(daemon).spool) < 2:  # the companion thread builds and spools the result
            assert time.monotonic() < spooled_by
            daemon.run(max_ticks=200)
            time.sleep(0.01)
        assert daemon.state.value == "IDLE" and len(_companion(daemon).spool) == 2
        assert not daemon.daq.latch.any()  # type: ignore[attr-defined]
        second = _dealer(context, daemon)
        welcome = _ask(daemon, second, codec.encode(Hello(id=5, client_id="b")))
        assert isinstance(welcome, Welcome) and len(welcome.unacked) == 2 and welcome.queued == []
        second.send(codec.encode(HeartbeatRequest(id="keep")))
        resent = _replies(daemon, second, want=3)
        for _ in range(10):  # a periodic re-send of a result may come before the heartbeat's reply
            if any(isinstance(r, HeartbeatReply) and r.id == "keep" for r in resent):
                break
            resent += _replies(daemon, second)
        assert {r.eval_id for r in resent if isinstance(r, ResultMessage)} == {"b", "e1"}
        assert any(isinstance(r, HeartbeatReply) and r.id == "keep" for r in resent)
    finally:
        daemon.shutdown()


def test___heartbeats_with_the_session___keep_the_lease(daemon: LoopDaemon, context: Any) -> None:
    main, side = _dealer(context, daemon), _dealer(context, daemon)
    welcome = _ask(daemon, main, codec.encode(Hello(id=1, client_id="a")))
    assert isinstance(welcome, Welcome)
    until = time.monotonic() + 0.8
    while time.monotonic() < until:
        reply = _ask(daemon, side, codec.encode(HeartbeatRequest(id="hb", session=welcome.session)))
        assert isinstance(reply, HeartbeatReply)
        time.sleep(0.05)
    assert _companion(daemon).server.lease is not None and _companion(daemon).server.lease.client_id == "a"  # type: ignore[union-attr]
    wrong = _ask(daemon, side, codec.encode(HeartbeatRequest(id="x", session="forged")))
    assert isinstance(wrong, Rejected) and wrong.code is ErrorCode.LEASE_HELD


def test___same_client_id___takes_the_lease_back_at_once(daemon: LoopDaemon, context: Any) -> None:
    old, new = _dealer(context, daemon), _dealer(context, daemon)
    _ask(daemon, old, codec.encode(Hello(id=1, client_id="a")))
    old.send(codec.encode(Baseline(id=2, eval_id="b")))
    _replies(daemon, old)
    welcome = _ask(daemon, new, codec.encode(Hello(id=3, client_id="a")))
    assert isinstance(welcome, Welcome)
    assert welcome.running == "b" or welcome.queued == ["b"] or welcome.unacked
    result = next(r for r in _replies(daemon, new) if isinstance(r, ResultMessage))
    assert result.eval_id == "b"
    law = _ask(
        daemon, new, codec.encode(Evaluate(id=4, eval_id="e", law=LawSpec(instructions=[], inputs=["h1"])))
    )
    assert law.type == "accepted"


def test___a_zmq_req_client___gets_each_reply_in_its_envelope(daemon: LoopDaemon, context: Any) -> None:
    socket: zmq.Socket[Any] = context.context.socket(zmq.REQ)
    socket.setsockopt(zmq.LINGER, 0)
    socket.connect(daemon.endpoint)
    context.open.append(socket)
    for request, kind in ((Hello(id=1, client_id="req"), "welcome"), (StatusRequest(id=2), "status")):
        socket.send(codec.encode(request))
        deadline = time.monotonic() + 30.0
        while not socket.poll(10):
            assert time.monotonic() < deadline, f"no reply to {request.type} on a REQ socket"
            daemon.run(max_ticks=20)
        reply = codec.decode_reply(socket.recv())
        assert reply.type == kind and reply.id == request.id


def test___a_200000_row_law___is_refused_by_its_length_before_validation(
    tmp_path: Path, context: Any
) -> None:
    loop = _daemon(tmp_path, max_message_bytes=1 << 23)
    try:
        socket = _dealer(context, loop)
        rows = [[0, 0, 0, 1]] * 200_000
        payload = codec.encode_map(
            {
                "v": 1,
                "type": "evaluate",
                "id": 7,
                "eval_id": "huge",
                "law": {"instructions": rows, "inputs": ["h1"]},
            }
        )
        reply = _ask(loop, socket, payload)
        assert isinstance(reply, Error) and reply.code is ErrorCode.MESSAGE_TOO_LARGE
        assert "array of 200000 elements" in reply.message
        assert isinstance(_ask(loop, socket, codec.encode(Hello(id=8, client_id="ok"))), Welcome)
    finally:
        loop.shutdown()
