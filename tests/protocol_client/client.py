"""A client of the loop protocol written from docs/protocol.md alone: pyzmq, msgpack and the stdlib.

It imports nothing of lgpc on purpose (a test checks it): if a client needs to know something
the document does not say, this module cannot know it either. Messages are plain dicts.
"""

from __future__ import annotations

import itertools
import math
import time
import zlib
from collections.abc import Callable
from typing import Any

import msgpack
import zmq

Message = dict[str, Any]

VERSION = 1
REPLY_TYPES: dict[str, frozenset[str]] = {
    "hello": frozenset({"welcome", "rejected", "error"}),
    "evaluate": frozenset({"accepted", "rejected", "error"}),
    "baseline": frozenset({"accepted", "rejected", "error"}),
    "status": frozenset({"status", "error"}),
    "abort": frozenset({"ok", "rejected", "error"}),
    "ack": frozenset({"ok", "rejected", "error"}),
    "forget": frozenset({"ok", "rejected", "error"}),
    "heartbeat": frozenset({"heartbeat", "rejected", "error"}),
    "reset": frozenset({"ok", "rejected", "error"}),
    "bye": frozenset({"ok", "rejected", "error"}),
    "trace": frozenset({"trace_chunk", "rejected", "error"}),
}
"""The reply types each request can get ("Requests": exactly one of them, with its id)."""


class NoReplyError(AssertionError):
    """Nothing matching arrived in time."""


def pack(message: Message) -> bytes:
    """One msgpack map, new spec: str as str, bytes as bin."""
    data: bytes = msgpack.packb(message, use_bin_type=True)
    return data


def unpack(frame: bytes) -> Message:
    """A message from the loop: a map with string keys."""
    message = msgpack.unpackb(frame, raw=False)
    assert isinstance(message, dict), f"the loop sent a {type(message).__name__}, not a map"
    return message


def is_reply_to(message: Message, request_type: str, request_id: Any) -> bool:
    """True for the one reply to a request: its id, a reply type of that request, never a result or notice."""
    if message.get("id") != request_id or type(message.get("id")) is not type(request_id):
        return False
    kind = message.get("type")
    if kind not in REPLY_TYPES[request_type]:
        return False
    if kind == "heartbeat":
        return message.get("solicited") is True
    return True


class ProtocolClient:
    """One DEALER socket to the loop; every request waits for its own reply, the rest goes to ``inbox``."""

    def __init__(self, endpoint: str, *, timeout_s: float = 30.0) -> None:
        self.timeout_s = timeout_s
        self.context = zmq.Context()
        self.socket = self.context.socket(zmq.DEALER)
        self.socket.setsockopt(zmq.LINGER, 0)
        self.socket.connect(endpoint)
        self.inbox: list[Message] = []
        self._ids = itertools.count(1)

    def close(self) -> None:
        self.socket.close(linger=0)
        self.context.term()

    def __enter__(self) -> ProtocolClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ the wire

    def send_bytes(self, frame: bytes) -> None:
        """One frame, exactly as given (for malformed messages)."""
        self.socket.send(frame)

    def send(self, request_type: str, request_id: Any = None, **fields: Any) -> Any:
        """Send a request with the envelope; return its id (a fresh integer unless given)."""
        if request_id is None:
            request_id = next(self._ids)
        self.send_bytes(pack({"v": VERSION, "type": request_type, "id": request_id, **fields}))
        return request_id

    def receive(self, timeout_s: float | None = None) -> Message | None:
        """The next message from the loop, or None after ``timeout_s``."""
        wait_ms = int(1000 * (self.timeout_s if timeout_s is None else timeout_s))
        if not self.socket.poll(wait_ms, zmq.POLLIN):
            return None
        frames = self.socket.recv_multipart()
        return unpack(frames[-1])

    def wait_for(self, wanted: Callable[[Message], bool], timeout_s: float | None = None) -> Message:
        """The first message (already in ``inbox`` or arriving) for which ``wanted`` holds; others stay."""
        for position, queued in enumerate(self.inbox):
            if wanted(queued):
                return self.inbox.pop(position)
        deadline = time.monotonic() + (self.timeout_s if timeout_s is None else timeout_s)
        while (left := deadline - time.monotonic()) > 0:
            message = self.receive(left)
            if message is None:
                break
            if wanted(message):
                return message
            self.inbox.append(message)
        raise NoReplyError(f"no matching message within {timeout_s or self.timeout_s} s; inbox {self.inbox}")

    def request(self, request_type: str, request_id: Any = None, **fields: Any) -> Message:
        """Send a request and return its reply (matched by id and type, as the document says)."""
        sent = self.send(request_type, request_id, **fields)
        return self.wait_for(lambda m: is_reply_to(m, request_type, sent))

    def raw_request(self, frame: bytes, request_id: Any = None) -> Message:
        """Send raw bytes and return the ``error`` reply carrying ``request_id`` (nil if unreadable)."""
        self.send_bytes(frame)
        return self.wait_for(
            lambda m: (
                m.get("type") == "error"
                and m.get("id") == request_id
                and type(m.get("id")) is type(request_id)
            )
        )

    # ------------------------------------------------------------------ the protocol

    def hello(self, client_id: str) -> Message:
        return self.request("hello", client_id=client_id, client_version="protocol-client")

    def baseline(self, eval_id: str, **fields: Any) -> Message:
        return self.request("baseline", eval_id=eval_id, **fields)

    def evaluate(self, eval_id: str, **fields: Any) -> Message:
        return self.request("evaluate", eval_id=eval_id, **fields)

    def result(self, eval_id: str, timeout_s: float | None = None) -> Message:
        """The ``result`` of ``eval_id`` (raises if the loop drops the job: an unsolicited ``rejected``)."""
        message = self.wait_for(
            lambda m: m.get("eval_id") == eval_id and m.get("type") in ("result", "rejected"),
            timeout_s,
        )
        assert message["type"] == "result", f"the loop dropped {eval_id}: {message}"
        return message

    def ack(self, result_id: str) -> Message:
        return self.request("ack", result_id=result_id)

    def fetch_trace(self, result_id: str, max_bytes: int = 1 << 16) -> bytes:
        """A result's HDF5 trace, chunk by chunk from offset 0, checked against the announced CRC-32."""
        data: bytes = b""
        first: Message | None = None
        while True:
            chunk = self.request("trace", result_id=result_id, offset=len(data), max_bytes=max_bytes)
            assert chunk["type"] == "trace_chunk", chunk
            first = first or chunk
            assert (chunk["total_bytes"], chunk["crc32"]) == (first["total_bytes"], first["crc32"])
            data += bytes(chunk["data"])
            if len(data) >= chunk["total_bytes"] or not chunk["data"]:
                break
        assert len(data) == first["total_bytes"] and zlib.crc32(data) == first["crc32"]
        return data


def law(
    instructions: list[list[Any]],
    inputs: list[str],
    constants: list[float] | None = None,
    n_outputs: int = 1,
    operators: list[str] | None = None,
) -> Message:
    """A LawSpec map: rows [op1, op2, operator, dest] over registers [inputs | outputs | constants]."""
    spec: Message = {"instructions": instructions, "inputs": inputs, "n_outputs": n_outputs}
    if constants is not None:
        spec["constants"] = constants
    if operators is not None:
        spec["operators"] = operators
    return spec


DEFAULT_OPERATORS = ["+", "-", "*", "/", "sin", "cos", "tanh", "log10"]


def harmonic(j: int, k: int) -> float:
    """h_j at sample k of a law: sin(2 pi (k mod P_j) / P_j), exact at half and quarter periods."""
    period = {1: 200, 2: 100, 3: 40, 4: 20, 5: 10, 6: 8, 7: 6, 8: 5, 9: 4}[j]
    phase = k % period
    if 4 * phase % period == 0:
        return (0.0, 1.0, 0.0, -1.0)[4 * phase // period]
    return math.sin(2 * math.pi * phase / period)


def run_law_on_harmonics(spec: Message, k: int) -> list[float]:
    """The output registers after one tick of a harmonics-only law (the document's semantics)."""
    operators = spec.get("operators") or DEFAULT_OPERATORS
    inputs = [harmonic(int(name[1:]), k) for name in spec["inputs"]]
    n_outputs = spec.get("n_outputs", 1)
    registers = inputs + [0.0] * n_outputs + list(spec.get("constants", []))
    unary = {"sin": math.sin, "cos": math.cos, "tanh": math.tanh}
    for op1, op2, operator, dest in spec["instructions"]:
        name = operators[operator]
        a, b = registers[op1], registers[op2]
        if name in unary:
            registers[dest] = unary[name](a)
        elif name == "log10":
            registers[dest] = math.log10(abs(a)) if a != 0 else -math.inf
        elif name == "/":
            if b != 0:
                registers[dest] = a / b
            elif a == 0 or math.isnan(a):
                registers[dest] = math.nan
            else:
                registers[dest] = math.copysign(math.inf, a) * math.copysign(1.0, b)
        else:
            registers[dest] = {"+": a + b, "-": a - b, "*": a * b}[name]
    return registers[len(inputs) : len(inputs) + n_outputs]


def duty_of(spec: Message, period: int, output: int = 0) -> float:
    """The fraction of ``period`` samples whose ``output`` is > 0 (its ON fraction without the guard)."""
    return sum(1 for k in range(period) if run_law_on_harmonics(spec, k)[output] > 0) / period
