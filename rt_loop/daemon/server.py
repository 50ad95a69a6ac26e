"""The loop's ZeroMQ side: one ROUTER socket, non-blocking, and the lease of one client.

Every call here is bounded: receiving checks ``EVENTS`` first and never blocks, sending
uses NOBLOCK and drops (and counts) what the peer cannot take; results are re-sent from
the spool anyway. The lease belongs to one ``client_id``; any message from its holder
renews it, and it lapses after ``lease_timeout_s`` of silence.
"""

from __future__ import annotations

import os
import secrets
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import zmq
from pydantic import BaseModel

from protocol.codec import encode

if TYPE_CHECKING:
    from zmq.auth.thread import ThreadAuthenticator


@dataclass
class Lease:
    """Who holds the loop: the client id, its socket identity, a session token, when last heard."""

    client_id: str
    identity: bytes
    session: str
    last_seen_ns: int

    def lapsed(self, now_ns: int, timeout_s: float) -> bool:
        """True after ``timeout_s`` without a message from the holder."""
        return now_ns - self.last_seen_ns > timeout_s * 1e9


class LoopServer:
    """ROUTER socket bound on the loop's endpoint, plus the lease bookkeeping."""

    def __init__(
        self,
        endpoint: str,
        *,
        max_message_bytes: int,
        curve_secret_key_file: Path | None = None,
        curve_allowed_clients_dir: Path | None = None,
        io_thread_priority: int | None = None,
        io_thread_cpu: int | None = None,
    ) -> None:
        self.context = zmq.Context()
        if io_thread_priority is not None:
            # ZeroMQ's I/O thread moves every byte: under SCHED_FIFO (below the loop's priority) it is not
            # queued behind ordinary processes; options must be set before the first socket starts it
            self.context.set(zmq.THREAD_SCHED_POLICY, os.SCHED_FIFO)
            self.context.set(zmq.THREAD_PRIORITY, io_thread_priority)
        if io_thread_cpu is not None:
            self.context.set(zmq.THREAD_AFFINITY_CPU_ADD, io_thread_cpu)
        self.socket = self.context.socket(zmq.ROUTER)
        self.socket.setsockopt(zmq.LINGER, 0)
        self.socket.setsockopt(zmq.ROUTER_MANDATORY, 1)
        self.socket.setsockopt(zmq.SNDHWM, 10_000)
        self.socket.setsockopt(zmq.RCVHWM, 10_000)
        self.socket.setsockopt(zmq.MAXMSGSIZE, 8 * max_message_bytes)
        if curve_secret_key_file is not None:
            from zmq.auth import load_certificate

            public, secret = load_certificate(str(curve_secret_key_file))
            if secret is None:
                raise ValueError(
                    f"{curve_secret_key_file} holds no secret key; give the server's .key_secret file"
                )
            self.socket.curve_secretkey = secret
            self.socket.curve_publickey = public
            self.socket.curve_server = True
        self.authenticator: ThreadAuthenticator | None = None
        if curve_allowed_clients_dir is not None:
            from rt_loop.daemon.curve_auth import start_allow_list

            self.authenticator = start_allow_list(self.context, curve_allowed_clients_dir)
        self.socket.bind(endpoint)
        self.endpoint: str = self.socket.getsockopt_string(zmq.LAST_ENDPOINT)
        self.fd: int = int(self.socket.getsockopt(zmq.FD))
        """ZeroMQ's edge-triggered notification descriptor: select() on it, then check ``readable()``."""
        self.lease: Lease | None = None
        self.envelopes: dict[bytes, tuple[bytes, ...]] = {}
        """Frames a peer put between its identity and the payload (a REQ socket's empty delimiter)."""
        self.dropped_sends = 0
        self.received = 0

    def readable(self) -> bool:
        """True when a message is waiting (no system call beyond one getsockopt)."""
        events = int(self.socket.getsockopt(zmq.EVENTS))
        return bool(events & zmq.POLLIN)

    def wait_readable(self, timeout_ms: int) -> bool:
        """Block up to ``timeout_ms`` for a message (used only by the unpaced clock while idle)."""
        return bool(self.socket.poll(timeout_ms, zmq.POLLIN))

    def receive(self) -> tuple[bytes, bytes] | None:
        """(identity, payload) of the next message, or None if there is none or it has no payload frame.

        The frames between the identity and the payload (a REQ peer's empty delimiter) are kept and
        sent back in front of every message to that peer, so a REQ socket gets its replies.
        """
        try:
            frames = self.socket.recv_multipart(zmq.NOBLOCK)
        except zmq.Again:
            return None
        self.received += 1
        if len(frames) < 2:
            return None
        identity = frames[0]
        envelope = tuple(frames[1:-1])
        if envelope:
            self.envelopes[identity] = envelope
        elif identity in self.envelopes:
            del self.envelopes[identity]
        return identity, frames[-1]

    def send(self, identity: bytes, message: BaseModel, *, unsolicited: bool = False) -> bool:
        """Encode and send to one peer; False (and counted) when it cannot take it now."""
        return self.send_bytes(identity, encode(message), unsolicited=unsolicited)

    def send_bytes(self, identity: bytes, payload: bytes, *, unsolicited: bool = False) -> bool:
        """Send pre-encoded bytes to one peer without blocking.

        A REQ peer (one that sent an envelope) takes exactly one reply per request, so nothing
        ``unsolicited`` (heartbeats, results, notices) is sent to it.
        """
        envelope = self.envelopes.get(identity, ())
        if unsolicited and envelope:
            return False
        frames = (identity, *envelope, payload)
        try:
            self.socket.send_multipart(frames, zmq.NOBLOCK, copy=len(payload) < 65536)
        except zmq.ZMQError:
            self.dropped_sends += 1
            return False
        return True

    def take_lease(self, client_id: str, identity: bytes) -> Lease:
        """Grant the lease to ``client_id`` at ``identity`` with a fresh session token."""
        self.lease = Lease(client_id, identity, secrets.token_hex(8), time.perf_counter_ns())
        return self.lease

    def holds_lease(self, identity: bytes) -> bool:
        """True when ``identity`` is the lease holder's main socket."""
        return self.lease is not None and self.lease.identity == identity

    def touch(self, identity: bytes, session: str | None = None) -> bool:
        """Renew the lease if the sender is its holder (or presents its session); True if renewed."""
        lease = self.lease
        if lease is None:
            return False
        if lease.identity == identity or (session is not None and session == lease.session):
            lease.last_seen_ns = time.perf_counter_ns()
            return True
        return False

    def release_lease(self) -> Lease | None:
        """Drop the lease; return the one dropped."""
        lease, self.lease = self.lease, None
        return lease

    def close(self, linger_ms: int = 0) -> None:
        """Close the socket (waiting up to ``linger_ms`` for queued sends) and the context."""
        self.socket.close(linger=linger_ms)
        if self.authenticator is not None:
            self.authenticator.stop()
        self.context.term()


__all__ = ["Lease", "LoopServer"]
