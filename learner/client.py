"""``LoopClient``: the learner's side of the loop protocol (a DEALER socket; docs/protocol.md).

Each request waits (with a timeout) for its one reply; results, heartbeats and dropped-job
notices that arrive meanwhile are queued. A background thread with its own socket sends
``heartbeat`` (carrying the session token) every ``heartbeat_interval_s``, so the lease
holds while the learner computes; ``heartbeat=False`` leaves that to the caller. Results
are delivered once per client object even though the loop re-sends them until ``ack``.
"""

from __future__ import annotations

import itertools
import math
import os
import threading
import time
import zlib
from collections import deque
from collections.abc import Iterator
from pathlib import Path
from types import TracebackType
from typing import Any, TypeVar
from uuid import uuid4

import numpy as np
import zmq
from pydantic import BaseModel

from protocol.codec import decode_reply, encode_fields
from protocol.errors import ErrorCode, ProtocolError
from protocol.law import LawSpec
from protocol.messages import (
    Abort,
    Accepted,
    Ack,
    Baseline,
    Bye,
    Error,
    Evaluate,
    Forget,
    HeartbeatReply,
    HeartbeatRequest,
    Hello,
    Ok,
    Rejected,
    Reply,
    Reset,
    ResultMessage,
    Status,
    StatusRequest,
    TraceChunk,
    TraceRequest,
    Welcome,
    replay_ticks,
)
from protocol.version import SOFTWARE_VERSION

_R = TypeVar("_R", bound=BaseModel)
_MAX_TIMEOUT_MS = 2**31 - 1
"""The longest receive timeout ZeroMQ takes (an int option, in ms)."""


class LoopClientError(Exception):
    """Base of the client's errors."""


class LoopTimeoutError(LoopClientError):
    """No reply from the loop within the timeout (is ``lgpc loop`` running at that endpoint?)."""


class LoopRejectedError(LoopClientError):
    """The loop turned the request down (``rejected``) or could not read it (``error``)."""

    def __init__(self, code: ErrorCode, message: str, eval_id: str | None = None) -> None:
        super().__init__(f"{code.value}: {message}")
        self.code = code
        self.message = message
        self.eval_id = eval_id


def _new_socket(
    context: zmq.Context[Any],
    endpoint: str,
    server_key: bytes | None,
    client_keys: tuple[bytes, bytes] | None = None,
) -> zmq.Socket[Any]:
    socket: zmq.Socket[Any] = context.socket(zmq.DEALER)
    socket.setsockopt(zmq.LINGER, 0)
    if server_key is not None:
        public, secret = client_keys if client_keys is not None else zmq.curve_keypair()
        socket.curve_serverkey = server_key
        socket.curve_publickey = public
        socket.curve_secretkey = secret
    socket.connect(endpoint)
    return socket


class _Heartbeat(threading.Thread):
    """Sends ``heartbeat`` with the session token from its own socket until stopped."""

    def __init__(
        self,
        context: zmq.Context[Any],
        endpoint: str,
        server_key: bytes | None,
        session: str,
        interval_s: float,
        client_keys: tuple[bytes, bytes] | None = None,
    ) -> None:
        super().__init__(name="lgpc-loop-heartbeat", daemon=True)
        self._socket = _new_socket(context, endpoint, server_key, client_keys)
        self._session = session
        self._interval_s = interval_s
        self._stop_event = threading.Event()
        self.lease_lost = False
        self.last_reply_s = time.monotonic()

    def run(self) -> None:
        counter = itertools.count(1)
        try:
            while not self._stop_event.is_set():
                self._socket.send(
                    encode_fields(HeartbeatRequest(id=f"hb{next(counter)}", session=self._session))
                )
                deadline = time.monotonic() + self._interval_s
                while (remaining := deadline - time.monotonic()) > 0 and not self._stop_event.is_set():
                    if self._socket.poll(int(remaining * 1000) + 1):
                        self._read()
        finally:
            self._socket.close(linger=0)

    def _read(self) -> None:
        try:
            reply = decode_reply(self._socket.recv(zmq.NOBLOCK))
        except (zmq.Again, ProtocolError):
            return
        if isinstance(reply, HeartbeatReply):
            self.last_reply_s = time.monotonic()
        elif isinstance(reply, Rejected) and reply.code in (ErrorCode.NO_LEASE, ErrorCode.LEASE_HELD):
            self.lease_lost = True

    def stop(self) -> None:
        self._stop_event.set()


class LoopClient:
    """Talks to one ``lgpc loop``: ``connect``, ``hello``, ``baseline``/``submit``, ``poll_result``, ``ack``.

    See docs/protocol.md ("The Python client") for the whole API and its heartbeat design.
    """

    def __init__(
        self,
        client_id: str | None = None,
        *,
        timeout_s: float = 10.0,
        heartbeat: bool = True,
        curve_server_key: bytes | None = None,
        curve_client_keys: tuple[bytes, bytes] | None = None,
    ) -> None:
        self.client_id = client_id or f"learner-{uuid4().hex[:8]}"
        self.timeout_s = timeout_s
        self.welcome: Welcome | None = None
        self.last_accepted: Accepted | None = None
        """The reply to the last ``baseline``/``submit`` (``spooled``: the result is re-sent, not re-run)."""
        self.dropped: list[Rejected] = []
        self._heartbeat_wanted = heartbeat
        self._server_key = curve_server_key
        self._client_keys = curve_client_keys
        self._context: zmq.Context[Any] | None = None
        self._socket: zmq.Socket[Any] | None = None
        self._endpoint = ""
        self._ids = itertools.count(1)
        self._results: deque[ResultMessage] = deque()
        self._delivered: set[str] = set()
        self._heartbeat: _Heartbeat | None = None
        self.last_heard_s = 0.0

    # ------------------------------------------------------------------ connection

    def connect(self, endpoint: str) -> None:
        """Open the DEALER socket to ``endpoint`` (ZeroMQ connects in the background)."""
        self.close()
        self._context = zmq.Context()
        self._socket = _new_socket(self._context, endpoint, self._server_key, self._client_keys)
        self._endpoint = endpoint

    def hello(self) -> Welcome:
        """Take the lease; the loop then re-sends every unacknowledged result."""
        reply = self._request(
            Hello(id=self._next_id(), client_id=self.client_id, client_version=SOFTWARE_VERSION)
        )
        welcome = self._expect(reply, Welcome)
        self.welcome = welcome
        self._start_heartbeat(welcome)
        return welcome

    def close(self) -> None:
        """Stop the heartbeat thread and close the sockets (linger 0). Idempotent."""
        if self._heartbeat is not None:
            self._heartbeat.stop()
            self._heartbeat.join(timeout=2.0)
            self._heartbeat = None
        if self._socket is not None:
            self._socket.close(linger=0)
            self._socket = None
        if self._context is not None:
            self._context.term()
            self._context = None

    def __enter__(self) -> LoopClient:
        return self

    def __exit__(
        self, kind: type[BaseException] | None, value: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()

    @property
    def lease_lost(self) -> bool:
        """True once the heartbeat thread was told this client no longer holds the lease."""
        return self._heartbeat is not None and self._heartbeat.lease_lost

    # ------------------------------------------------------------------ work

    def baseline(
        self,
        window_s: float | None = None,
        *,
        settle_s: float | None = None,
        trace_s: float | None = None,
        record_trace: bool = False,
        eval_id: str | None = None,
    ) -> str:
        """Queue a valves-OFF baseline; return its eval id (the result carries ``unforced_cp``)."""
        eval_id = eval_id or f"baseline-{_random_hex(6)}"
        request = Baseline(
            id=self._next_id(),
            eval_id=eval_id,
            window_s=window_s,
            settle_s=settle_s,
            trace_s=trace_s,
            record_trace=record_trace,
        )
        self.last_accepted = self._expect(self._request(request), Accepted)
        return eval_id

    def submit(
        self,
        law: LawSpec | None = None,
        *,
        replay: bytes | np.ndarray | None = None,
        settle_s: float | None = None,
        window_s: float | None = None,
        record_trace: bool = False,
        eval_id: str | None = None,
    ) -> str:
        """Queue a law (or an N x 4 0/1 ``replay`` command sequence); return its eval id."""
        data: bytes | None = None
        if replay is not None:
            data = (
                np.ascontiguousarray(replay, dtype=np.uint8).tobytes()
                if isinstance(replay, np.ndarray)
                else replay
            )
            replay_ticks(data)
        eval_id = eval_id or f"eval-{_random_hex(6)}"
        request = Evaluate(
            id=self._next_id(),
            eval_id=eval_id,
            law=law,
            replay=data,
            settle_s=settle_s,
            window_s=window_s,
            record_trace=record_trace,
        )
        self.last_accepted = self._expect(self._request(request), Accepted)
        return eval_id

    def poll(self, timeout_s: float | None = None) -> ResultMessage | Rejected | None:
        """The next result, or the ``rejected`` notice of a queued job the loop dropped; None on timeout."""
        if self.dropped:
            return self.dropped.pop(0)
        if self._results:
            return self._results.popleft()
        deadline = time.monotonic() + (self.timeout_s if timeout_s is None else timeout_s)
        while True:
            remaining = deadline - time.monotonic()
            message = self._receive(max(remaining, 0.0))
            if message is None:
                return None
            self._absorb(message, waiting_id=None)
            if self.dropped:
                return self.dropped.pop(0)
            if self._results:
                return self._results.popleft()

    def poll_result(self, timeout_s: float | None = None) -> ResultMessage | None:
        """The next result (dropped-job notices stay in ``dropped``); None on timeout."""
        deadline = time.monotonic() + (self.timeout_s if timeout_s is None else timeout_s)
        while True:
            if self._results:
                return self._results.popleft()
            remaining = deadline - time.monotonic()
            message = self._receive(max(remaining, 0.0))
            if message is None:
                return None
            self._absorb(message, waiting_id=None)

    def results(self, timeout_s: float | None = None) -> Iterator[ResultMessage]:
        """Results as they come, until none arrives for ``timeout_s``."""
        while (result := self.poll_result(timeout_s)) is not None:
            yield result

    def wait_result(self, eval_id: str, timeout_s: float | None = None) -> ResultMessage:
        """The result of ``eval_id`` (others stay queued); LoopRejectedError if the loop dropped it."""
        deadline = time.monotonic() + (self.timeout_s if timeout_s is None else timeout_s)
        while True:
            for result in self._results:
                if result.eval_id == eval_id:
                    self._results.remove(result)
                    return result
            for notice in self.dropped:
                if notice.eval_id == eval_id:
                    self.dropped.remove(notice)
                    raise LoopRejectedError(notice.code, notice.message, eval_id)
            remaining = deadline - time.monotonic()
            message = self._receive(max(remaining, 0.0))
            if message is None:
                raise LoopTimeoutError(f"no result for {eval_id} within {timeout_s or self.timeout_s} s")
            self._absorb(message, waiting_id=None)

    def ack(self, result_id: str, *, wait: bool = True) -> None:
        """Tell the loop the result is stored: it deletes it from its spool and stops re-sending it.

        ``wait=False`` sends the ``ack`` without waiting for its ``ok`` (taken in with later
        replies): an ack that never arrives leaves the result spooled, and the loop re-sends it
        on the next ``hello``, where it is acknowledged again (acks are idempotent).
        """
        request = Ack(id=self._next_id(), result_id=result_id)
        if wait:
            self._expect(self._request(request), Ok)
        else:
            self._send_request(request)

    def forget(self, eval_ids: list[str]) -> list[str]:
        """Tell the loop these results are not wanted (resume, campaign end); return the ids it dropped."""
        return self._expect(self._request(Forget(id=self._next_id(), eval_ids=eval_ids)), Ok).forgotten

    def status(self) -> Status:
        """The loop's state, queue, unacknowledged results and counters."""
        return self._expect(self._request(StatusRequest(id=self._next_id())), Status)

    def abort(self, eval_id: str | None = None) -> list[str]:
        """Drop one evaluation (or all, with None); return the eval ids dropped."""
        return self._expect(self._request(Abort(id=self._next_id(), eval_id=eval_id)), Ok).aborted

    def reset(self) -> None:
        """Leave FAULT (valves stay OFF; the loop returns to IDLE)."""
        self._expect(self._request(Reset(id=self._next_id())), Ok)

    def fetch_trace(self, result_id: str, dest_path: str | Path, chunk_bytes: int = 1 << 19) -> Path:
        """Copy result ``result_id``'s HDF5 trace from the loop to ``dest_path`` in chunks; check its CRC-32.

        Written to ``dest_path`` + ``.part`` and renamed once complete and checked, so a broken
        transfer never leaves a file that looks whole. No lease needed.
        """
        dest = Path(dest_path)
        partial = dest.with_name(dest.name + ".part")
        try:
            total, crc = self._fetch_chunks(result_id, partial, chunk_bytes)
        except BaseException:
            partial.unlink(missing_ok=True)
            raise
        written, got = partial.stat().st_size, _file_crc32(partial)
        if (written, got) != (total, crc):
            partial.unlink()
            raise LoopClientError(
                f"the trace of {result_id} arrived damaged ({written} of {total} bytes, "
                f"CRC-32 {got:08x}, expected {crc:08x}); fetch it again"
            )
        partial.replace(dest)
        return dest

    def _fetch_chunks(self, result_id: str, partial: Path, chunk_bytes: int) -> tuple[int, int]:
        """Write the trace's chunks to ``partial``; the (total_bytes, crc32) the loop announced."""
        offset, announced = 0, None
        with partial.open("wb") as out:
            while True:
                request = TraceRequest(
                    id=self._next_id(), result_id=result_id, offset=offset, max_bytes=chunk_bytes
                )
                chunk = self._expect(self._request(request), TraceChunk)
                if announced is None:
                    announced = (chunk.total_bytes, chunk.crc32)
                elif (chunk.total_bytes, chunk.crc32) != announced:
                    raise LoopClientError(
                        f"the trace of {result_id} changed on the loop while it was fetched"
                    )
                out.write(chunk.data)
                offset += len(chunk.data)
                if offset >= chunk.total_bytes or not chunk.data:
                    return announced

    def heartbeat(self) -> HeartbeatReply:
        """One heartbeat on the main socket (what ``heartbeat=False`` callers must do regularly)."""
        return self._expect(self._request(HeartbeatRequest(id=self._next_id())), HeartbeatReply)

    def bye(self) -> None:
        """Give the lease back (the running evaluation finishes, the queue is dropped)."""
        if self._heartbeat is not None:
            self._heartbeat.stop()
        self._expect(self._request(Bye(id=self._next_id())), Ok)

    # ------------------------------------------------------------------ plumbing

    def _next_id(self) -> int:
        return next(self._ids)

    def _start_heartbeat(self, welcome: Welcome) -> None:
        if not self._heartbeat_wanted or self._context is None:
            return
        if self._heartbeat is not None:
            self._heartbeat.stop()
            self._heartbeat.join(timeout=2.0)
        self._heartbeat = _Heartbeat(
            self._context,
            self._endpoint,
            self._server_key,
            welcome.session,
            welcome.heartbeat_interval_s,
            self._client_keys,
        )
        self._heartbeat.start()

    def _send_request(self, message: BaseModel) -> None:
        if self._socket is None:
            raise LoopClientError("not connected: call connect(endpoint) first")
        self._socket.send(encode_fields(message))

    def _request(self, message: BaseModel) -> Reply:
        request_id = getattr(message, "id", None)
        self._send_request(message)
        deadline = time.monotonic() + self.timeout_s
        while True:
            reply = self._receive(deadline - time.monotonic())
            if reply is None:
                raise LoopTimeoutError(
                    f"no reply to {getattr(message, 'type', '?')} within {self.timeout_s} s "
                    f"from {self._endpoint}"
                )
            if self._absorb(reply, waiting_id=request_id):
                return reply

    def _receive(self, timeout_s: float) -> Reply | None:
        """The next message within ``timeout_s``, or None.

        A receive timeout on the socket, not ``poll``: one C call instead of a Poller built per
        call (on cold caches, after the learner computed, about 40 us less per round trip).
        """
        assert self._socket is not None
        self._socket.setsockopt(zmq.RCVTIMEO, min(max(0, math.ceil(timeout_s * 1000)), _MAX_TIMEOUT_MS))
        try:
            frames = self._socket.recv_multipart()
        except zmq.Again:
            return None
        try:
            reply = decode_reply(frames[-1])
        except ProtocolError as exc:
            raise LoopClientError(f"the loop sent an unreadable message: {exc}") from None
        self.last_heard_s = time.monotonic()
        return reply

    def _absorb(self, reply: Reply, waiting_id: object) -> bool:
        """File an incoming message; True when it is the reply to ``waiting_id``."""
        if isinstance(reply, ResultMessage):
            if reply.result_id not in self._delivered:
                self._delivered.add(reply.result_id)
                self._results.append(reply)
            return False
        if isinstance(reply, HeartbeatReply) and reply.id is None:
            return False
        if waiting_id is not None and reply.id == waiting_id:
            return True
        if isinstance(reply, Rejected) and reply.eval_id is not None:
            self.dropped.append(reply)
        return False

    @staticmethod
    def _expect(reply: Reply, kind: type[_R]) -> _R:
        if isinstance(reply, kind):
            return reply
        if isinstance(reply, Rejected):
            raise LoopRejectedError(reply.code, reply.message, reply.eval_id)
        if isinstance(reply, Error):
            raise LoopRejectedError(reply.code, reply.message)
        raise LoopClientError(f"expected {kind.__name__}, the loop replied {reply.type}")


def _random_hex(n_bytes: int) -> str:
    """``2 * n_bytes`` random hex digits for an eval id (``os.urandom``: a third of ``uuid4``'s cost)."""
    return os.urandom(n_bytes).hex()


def _file_crc32(path: Path) -> int:
    crc = 0
    with path.open("rb") as handle:
        while block := handle.read(1 << 20):
            crc = zlib.crc32(block, crc)
    return crc


__all__ = ["LoopClient", "LoopClientError", "LoopRejectedError", "LoopTimeoutError"]
