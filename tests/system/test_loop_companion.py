"""The companion process: lease lapse through it, its loss, a refused bind, and no orphan left behind."""

from __future__ import annotations

import json
import os
import re
import signal
import time
from pathlib import Path
from typing import Any

import pytest
import zmq

from learner.client import LoopClient
from protocol import codec
from protocol.messages import Baseline, Evaluate, Hello, ResultMessage
from tests.system.loop_process import PERIODIC, LoopProcess, loop_process

pytestmark = pytest.mark.system


def _events(loop: LoopProcess) -> list[dict[str, Any]]:
    return [json.loads(line) for line in loop.log().splitlines() if line.startswith("{")]


def _companion_pid(loop: LoopProcess) -> int:
    ready = next(e for e in _events(loop) if e["event"] == "loop_ready")
    assert isinstance(ready["companion_pid"], int), "the loop did not start a companion"
    assert ready["daq_lines"] == [0, 0, 0, 0], "loop_ready reports the lines OFF"
    return int(ready["companion_pid"])


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # a zombie (exited, not yet reaped) is not alive either; reaped meanwhile: gone
    try:
        with open(f"/proc/{pid}/stat") as stat:
            return stat.read().split(") ")[-1][0] != "Z"
    except FileNotFoundError:
        return False


def _wait(predicate: Any, timeout_s: float, what: str, loop: LoopProcess | None = None) -> None:
    deadline = time.monotonic() + timeout_s
    while not predicate():
        assert time.monotonic() < deadline, f"{what} within {timeout_s} s" + (
            f"; the loop's log:\n{loop.log()}" if loop is not None else ""
        )
        time.sleep(0.02)


def test___lease_lapse_at_the_companion___running_result_kept_queue_dropped(tmp_path: Path) -> None:
    settings = ["--set", "lease_timeout_s=1.5", "--set", "max_missed_per_window=1000000"]
    settings += ["--set", "fault_missed_per_window=1000000"]
    with loop_process(tmp_path, *settings) as loop:
        context = zmq.Context()
        silent = context.socket(zmq.DEALER)
        silent.setsockopt(zmq.LINGER, 0)
        silent.connect(loop.endpoint)
        try:
            silent.send(codec.encode(Hello(id=1, client_id="silent")))
            silent.send(codec.encode(Baseline(id=2, eval_id="b", window_s=0.5, settle_s=0.0)))
            silent.send(codec.encode(Evaluate(id=3, eval_id="e1", law=PERIODIC, window_s=4.0, settle_s=0.0)))
            silent.send(codec.encode(Evaluate(id=4, eval_id="e2", law=PERIODIC, window_s=2.0, settle_s=0.0)))
            replies: list[str] = []
            while len(replies) < 4:
                assert silent.poll(10_000), f"replies so far: {replies}"
                reply = codec.decode_reply(silent.recv())
                if not (reply.type == "heartbeat" and reply.id is None):  # heartbeats come when they come
                    replies.append(reply.type)
            assert replies == ["welcome", "accepted", "accepted", "accepted"]
        finally:
            silent.close(linger=0)
            context.term()
        with LoopClient("next", timeout_s=30) as client:
            client.connect(loop.endpoint)
            _wait(lambda: client.status().state == "EVALUATING", 10, "e1 running", loop)
            _wait(lambda: client.status().lease_holder is None, 5, "the silent client's lease lapsed", loop)
            welcome = client.hello()
            assert welcome.queued == [], "the lapsed client's queued e2 must be dropped"
            got: dict[str, ResultMessage] = {}
            while set(got) != {"b", "e1"}:
                message = client.poll_result(20)
                assert message is not None, f"results so far: {sorted(got)}"
                got[message.eval_id] = message
                client.ack(message.result_id)
            e1 = got["e1"].result
            assert e1.valid and e1.j is not None, e1.invalid_reasons
            status = client.status()
            assert status.state == "IDLE" and status.unacked == [] and status.lease_holder == "next"
            counts = status.handle_count_by_type
            assert counts["evaluate"] == 2 and counts["baseline"] == 1
            assert "frame" in status.tick_thread_op_max_us, "the tick thread applied the enqueue frames"
            client.bye()


def test___companion_killed___loop_stops_with_valves_off_and_exit_1(tmp_path: Path) -> None:
    with loop_process(tmp_path) as loop, LoopClient("k", timeout_s=30) as client:
        client.connect(loop.endpoint)
        client.hello()
        client.baseline(window_s=0.5, settle_s=0.0)
        client.submit(PERIODIC, window_s=20.0, settle_s=0.0)
        _wait(lambda: client.status().state == "EVALUATING", 10, "evaluating")
        os.kill(_companion_pid(loop), signal.SIGKILL)
        loop.process.wait(15)
        assert loop.process.returncode == 1
    events = _events(loop)
    lost = next(e for e in events if e["event"] == "companion_lost")
    assert "was killed by SIGKILL" in lost["detail"] and "valves OFF" in lost["detail"]
    stopping = next(e for e in events if e["event"] == "loop_stopping")
    assert stopping["daq_lines"] == [0, 0, 0, 0]
    assert stopping["signal"] is None and "companion lost: was killed by SIGKILL" in stopping["reason"]
    assert events[-1]["event"] == "loop_stopped"
    assert "companion lost: was killed by SIGKILL" in loop.log()  # the one-line reason on stderr


def test___loop_killed___companion_follows_and_frees_the_port(tmp_path: Path) -> None:
    with loop_process(tmp_path) as loop:
        pid = _companion_pid(loop)
        port = int(loop.endpoint.rsplit(":", 1)[1])
        loop.process.kill()
        loop.process.wait(5)
        _wait(lambda: not _alive(pid), 5, "the companion exited after its loop")
    context = zmq.Context()
    socket = context.socket(zmq.ROUTER)
    try:
        deadline = time.monotonic() + 5.0
        while True:  # the main thread shows as a zombie before the last thread has closed the files
            try:
                socket.bind(f"tcp://127.0.0.1:{port}")
                break
            except zmq.ZMQError:
                assert time.monotonic() < deadline, f"port {port} still taken 5 s after the loop died"
                time.sleep(0.05)
    finally:
        socket.close(linger=0)
        context.term()


def test___endpoint_in_use___clear_error_and_exit_1(tmp_path: Path) -> None:
    context = zmq.Context()
    squatter = context.socket(zmq.ROUTER)
    port = squatter.bind_to_random_port("tcp://127.0.0.1")
    try:
        with (
            pytest.raises(AssertionError) as failed,
            loop_process(tmp_path, "--endpoint", f"tcp://127.0.0.1:{port}"),
        ):
            pass
    finally:
        squatter.close(linger=0)
        context.term()
    text = str(failed.value)
    assert "exited with 1" in text
    assert re.search(rf"cannot serve clients: cannot bind tcp://127\.0\.0\.1:{port}: .*in use", text), text
