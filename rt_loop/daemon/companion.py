"""The loop's companion process: the ZeroMQ socket, decoding, validation, compiling and the lease.

Forked by the loop before its real-time setup, it answers every client at Python's normal
speed on the other CPU, so nothing of the protocol runs in the loop's tick thread: an
``evaluate`` is decoded, validated, compiled, admitted and answered ``accepted`` here, and
the loop receives the packed job over the link (``rt_loop.daemon.link``). ``ack`` deletes the spool
file here; ``status``, ``abort`` and ``reset`` are forwarded to the loop, which answers them. The loop
publishes its state (queue, baseline, FAULT, ...) after every change; admission reads that
mirror plus the jobs sent since, so a job accepted here always has room in the loop's
queue. Results are spooled by the loop; this process sends them, re-sends them until
acknowledged, and holds the lease. It exits when the loop closes the link (or dies).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import select
import signal
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import structlog
import zmq
from pydantic import BaseModel

from protocol import codec
from protocol.errors import ProtocolError
from protocol.law import LawSpec
from protocol.messages import Accepted, Ack, Evaluate, Hello, Request
from protocol.rig import RigConfig
from rt_loop.daemon.config import LoopConfig
from rt_loop.daemon.jobs import Job, JobRejectedError, evaluate_job, job_to_frame
from rt_loop.daemon.link import Link, LinkClosedError, link_pair
from rt_loop.daemon.realtime import RealtimeReport
from rt_loop.daemon.requests import RequestHandlers
from rt_loop.daemon.server import LoopServer
from rt_loop.daemon.spool import Spool
from rt_loop.daemon.states import LoopState
from rt_loop.daemon.timing import Histogram

log = structlog.get_logger("rt_loop.daemon.companion")

_PR_SET_PDEATHSIG = 1
_POLL_MS = 20
_WARM_PAYLOAD_MAX_BYTES = 1 << 16
_WARM_LAW = LawSpec(instructions=[(0, 1, 0, 3), (3, 4, 2, 3)], constants=[0.5], inputs=["s'1", "s'2", "h7"])
"""What the idle companion keeps warm before the first real ``evaluate``: (s'1 + s'2) * 0.5."""
READY_TIMEOUT_S = 30.0


class CompanionError(RuntimeError):
    """The companion could not start (its socket did not bind, or it died): the loop cannot serve."""


@dataclass
class MirrorJob:
    """What the companion knows of a job the loop holds: enough for admission and ``welcome``."""

    eval_id: str
    kind: str


@dataclass
class MirrorBaseline:
    """The loop's current valid baseline, by result id."""

    result_id: str


class Companion(RequestHandlers):
    """The protocol side of the loop, in its own process (see the module docstring)."""

    def __init__(
        self, config: LoopConfig, rig: RigConfig, link: Link, loop_id: str, rate_hz: int, clock: str
    ) -> None:
        self.config = config
        self.rig = rig
        self.link: Link | None = None
        self.to_loop = link
        self.loop_id = loop_id
        self.rate_hz = rate_hz
        self.server: LoopServer | None = None
        self.outbox: list[tuple[bytes, BaseModel | bytes]] = []
        self.spool = Spool(config.spool_dir)
        self.clock = clock
        self.realtime = RealtimeReport(requested=False)
        self.q_pa = 0.0
        self.state = LoopState.IDLE
        self.phase: str | None = None
        self.current: MirrorJob | None = None  # type: ignore[assignment]
        self.queue: deque[MirrorJob] = deque()  # type: ignore[assignment]
        self.baseline: MirrorBaseline | None = None  # type: ignore[assignment]
        self.fault_reason: str | None = None
        self.shutting_down = False
        self._last_baseline_reasons: list[str] = []
        self._sent_jobs: deque[tuple[int, MirrorJob]] = deque()
        self._seq = 0
        self._payload = b""
        self._builtin_warm_payload = codec.encode(
            Evaluate(id=0, eval_id="keep-warm", law=_WARM_LAW, window_s=config.window_s)
        )
        self._warm_payload = self._builtin_warm_payload
        self._last_handled_ns = 0
        self._log_queue: list[dict[str, Any]] = []
        self._resend: deque[str] = deque()
        self._local_holder: bytes | None = None
        self._lease_client: str | None = None
        self._front_stats: dict[str, list[float]] = {}
        self._mirror_dirty = False
        self._next_heartbeat_ns = 0
        self._next_resend_ns = 0
        self.handle_ns = Histogram()
        self.handle_ns_by_type: dict[str, Histogram] = {}
        self._handlers: dict[str, Callable[[bytes, Any], None]] = {
            "hello": self._on_hello,
            "evaluate": self._on_evaluate,
            "baseline": self._on_baseline,
            "heartbeat": self._on_heartbeat,
            "bye": self._on_bye,
            "status": self._forward,
            "abort": self._forward_holder,
            "reset": self._forward_holder,
            "ack": self._on_ack,
        }

    # ------------------------------------------------------------------ requests

    def handle_payload(self, identity: bytes, payload: bytes) -> str:
        """Keep the raw bytes (forwarded requests travel as they came), then decode and act."""
        self._payload = payload
        kind = super().handle_payload(identity, payload)
        if kind == "evaluate" and len(payload) <= _WARM_PAYLOAD_MAX_BYTES:
            self._warm_payload = payload
        self._last_handled_ns = time.perf_counter_ns()
        return kind

    def _on_hello(self, identity: bytes, request: Hello) -> None:
        assert self.server is not None
        before = self.server.lease
        super()._on_hello(identity, request)
        lease = self.server.lease
        if lease is not None and lease is not before:
            self.to_loop.send("lease", client_id=lease.client_id, reason="hello")

    def _enqueue(self, job: Job) -> None:
        """Send the packed job to the loop; it counts as pending here until the loop's state shows it."""
        self._seq += 1
        self.to_loop.send("enqueue", seq=self._seq, job=job_to_frame(job))
        mirror = MirrorJob(job.eval_id, job.kind)
        self._sent_jobs.append((self._seq, mirror))
        self.queue.append(mirror)

    def _lease_lapsed(self, reason: str) -> None:
        """Release the lease here; the loop drops its queue (a running evaluation finishes)."""
        assert self.server is not None
        lease = self.server.release_lease()
        self._local_holder = None
        self.to_loop.send("lease", client_id=None, reason=reason)
        self.queue.clear()
        self._sent_jobs.clear()
        log.info("lease_released", client_id=lease.client_id if lease else None, reason=reason)

    def _forward(self, identity: bytes, request: Request) -> None:
        """Let the loop answer (``status``): it knows its timing, queue and spool first hand."""
        assert self.server is not None
        self.server.touch(identity)
        stats = {
            kind: [h.quantile_us(0.5), h.quantile_us(0.99), float(h.count)]
            for kind, h in self.handle_ns_by_type.items()
        }
        self.to_loop.send("forward", identity=identity, payload=self._payload, front_stats=stats)

    def _forward_holder(self, identity: bytes, request: Request) -> None:
        """``abort`` and ``reset``: only from the lease holder, then answered by the loop."""
        if self._lease_gate(identity, request.id):
            self.to_loop.send("forward", identity=identity, payload=self._payload, front_stats={})

    def _on_ack(self, identity: bytes, request: Ack) -> None:
        """Delete the spool file and answer here (an unlink is too slow for a tick's slack); tell the loop."""
        pending = request.result_id in self.spool
        super()._on_ack(identity, request)
        if pending and request.result_id not in self.spool:
            self.to_loop.send("acked", result_id=request.result_id)

    # ------------------------------------------------------------------ the loop's frames

    def on_frame(self, frame: dict[str, Any]) -> None:
        """Apply one frame from the loop: its state, a reply to send, or a spooled result."""
        kind = frame["kind"]
        if kind == "state":
            self._mirror(frame)
        elif kind == "send":
            self._relay(frame["identity"], frame["payload"])
        elif kind == "result":
            self._new_result(frame["result_id"], Path(frame["path"]))

    def _mirror(self, frame: dict[str, Any]) -> None:
        self.state = LoopState(frame["state"])
        self.phase = frame["phase"]
        self.fault_reason = frame["fault_reason"]
        self.shutting_down = frame["shutting_down"]
        self.clock = frame["clock"]
        self.q_pa = frame["q_pa"]
        self.realtime = RealtimeReport(
            requested=True, sched_fifo=frame["realtime_granted"], missing=list(frame["realtime_missing"])
        )
        applied = frame["enqueued_seq"]
        while self._sent_jobs and self._sent_jobs[0][0] <= applied:
            self._sent_jobs.popleft()
        current = frame["current"]
        self.current = None if current is None else MirrorJob(*current)
        self.queue = deque(MirrorJob(*job) for job in frame["queued"])
        self.queue.extend(job for _, job in self._sent_jobs)
        baseline_id = frame["baseline_id"]
        self.baseline = None if baseline_id is None else MirrorBaseline(baseline_id)
        self._last_baseline_reasons = list(frame["baseline_reasons"])

    def _relay(self, identity: bytes, payload: bytes) -> None:
        """Send what the loop answered; the empty identity means the lease holder (if any)."""
        assert self.server is not None
        if not identity:
            lease = self.server.lease
            if lease is None:
                return
            identity = lease.identity
        self.server.send_bytes(identity, payload)

    def _new_result(self, result_id: str, path: Path) -> None:
        payload = self.spool.adopt(result_id, path)
        if payload is None:
            log.error("result_file_missing", result_id=result_id, path=str(path))
            return
        assert self.server is not None
        lease = self.server.lease
        if lease is not None:
            self.server.send_bytes(lease.identity, payload)

    # ------------------------------------------------------------------ the process

    def bind(self) -> str:
        """Bind the client socket; the endpoint (a real port for ``*``)."""
        rt = self.config.realtime
        self.server = LoopServer(
            self.config.endpoint,
            max_message_bytes=self.config.max_message_bytes,
            curve_secret_key_file=self.config.curve_secret_key_file,
            io_thread_priority=max(1, self.config.rt_priority - 20) if rt and _has_fifo() else None,
        )
        return self.server.endpoint

    def serve(self) -> None:
        """Serve clients and the loop until the loop closes the link."""
        server = self.server
        assert server is not None
        poller = zmq.Poller()
        poller.register(server.socket, zmq.POLLIN)
        poller.register(self.to_loop.fd, zmq.POLLIN)
        try:
            warm_every_ns = int(self.config.companion_keep_warm_ms * 1e6)
            poll_ms = _POLL_MS if warm_every_ns == 0 else max(1, min(_POLL_MS, warm_every_ns // 1_000_000))
            while True:
                if not poller.poll(poll_ms) and warm_every_ns:
                    now = time.perf_counter_ns()
                    if now - self._last_handled_ns >= warm_every_ns:
                        self._keep_warm()
                        self._last_handled_ns = now
                self._drain_link()
                while server.readable():
                    self._service_one(server)
                    self._drain_link()
                self._housekeeping(time.perf_counter_ns())
                self.to_loop.flush()
        except LinkClosedError:
            self._drain_sends()

    def _keep_warm(self) -> None:
        """Run the evaluate path (decode, validate, compile, encode a reply) on the last law; send nothing.

        A request arrives every few hundred milliseconds; in between, the caches and branch
        predictors forget the path and the next request runs several times slower. Repeating it
        on the last evaluate received (or a small built-in law) keeps it warm.
        """
        try:
            request = codec.decode_request(
                self._warm_payload,
                max_bytes=self.config.max_message_bytes,
                max_instructions=self.config.max_instructions,
            )
            if isinstance(request, Evaluate):
                job = evaluate_job(request, self.config, self.rate_hz)
                codec.encode(Accepted(id=request.id, eval_id=job.eval_id, queue_position=0))
                job_to_frame(job)
        except (ProtocolError, JobRejectedError):
            self._warm_payload = self._builtin_warm_payload

    def _drain_link(self) -> None:
        while True:
            frame = self.to_loop.receive()
            if frame is None:
                return
            self.on_frame(frame)

    def _drain_sends(self) -> None:
        """After the loop has gone: let queued replies and results leave before the socket closes."""
        if self.server is not None:
            self.server.close(linger_ms=500)
            self.server = None

    def _housekeeping(self, now_ns: int) -> None:
        server = self.server
        assert server is not None
        config = self.config
        lease = self._serve_lease(server, now_ns)
        if lease is not None:
            if not self._resend and now_ns >= self._next_resend_ns:
                self._resend.extend(self.spool.ids())
                self._next_resend_ns = now_ns + int(config.resend_interval_s * 1e9)
            while self._resend:
                payload = self.spool.get(self._resend.popleft())
                if payload is not None:
                    server.send_bytes(lease.identity, payload)
        entries, self._log_queue = self._log_queue, []
        for entry in entries:
            event = entry.pop("event")
            log.info(event, **entry)


def _has_fifo() -> bool:
    try:
        return os.sched_getscheduler(0) == os.SCHED_FIFO
    except OSError:
        return False


def _child_setup(config: LoopConfig, loop_cpu: int | None, realtime: bool) -> None:
    """Signals are the loop's business; die with the loop; run beside it, a little below its priority.

    ``realtime`` is what the loop asks for itself (paced clocks with ``realtime``): an unpaced
    loop takes no real-time setup, and neither does its companion.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    signal.signal(signal.SIGALRM, signal.SIG_DFL)
    libc_name = ctypes.util.find_library("c")
    try:
        libc = ctypes.CDLL(libc_name or "libc.so.6", use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
    except (OSError, AttributeError):
        pass
    if not realtime:
        return
    try:
        cpus = set(os.sched_getaffinity(0))
        others = cpus - {loop_cpu} if loop_cpu is not None else cpus
        if others:
            os.sched_setaffinity(0, others)
        priority = max(1, config.rt_priority - 20)
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (OSError, AttributeError):
        pass


@dataclass
class CompanionProcess:
    """The loop's handle on its forked companion: the link, the pid and the bound endpoint."""

    pid: int
    link: Link
    endpoint: str = ""

    def wait_ready(self, timeout_s: float = READY_TIMEOUT_S) -> str:
        """Block until the companion reports its bound endpoint; CompanionError with its reason if not."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            try:
                frame = self.link.receive()
            except LinkClosedError:
                raise CompanionError("the companion process exited before binding its socket") from None
            if frame is None:
                select.select([self.link.fd], [], [], 0.05)
                continue
            if frame["kind"] == "ready":
                self.endpoint = frame["endpoint"]
                return self.endpoint
            if frame["kind"] == "failed":
                raise CompanionError(frame["message"])
        raise CompanionError(f"the companion process did not bind within {timeout_s} s")

    def stop(self, timeout_s: float = 3.0) -> int | None:
        """Close the link (the companion then flushes and exits); kill it after ``timeout_s``."""
        self.link.close()
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            pid, status = os.waitpid(self.pid, os.WNOHANG)
            if pid:
                return os.waitstatus_to_exitcode(status)
            time.sleep(0.01)
        os.kill(self.pid, signal.SIGKILL)
        _, status = os.waitpid(self.pid, 0)
        return os.waitstatus_to_exitcode(status)


def _run_child(
    config: LoopConfig,
    rig: RigConfig,
    link: Link,
    identity: tuple[str, int, str],
    loop_cpu: int | None,
) -> int:
    loop_id, rate_hz, clock = identity
    _child_setup(config, loop_cpu, realtime=config.realtime and clock != "unpaced")
    companion = Companion(config, rig, link, loop_id, rate_hz, clock)
    try:
        endpoint = companion.bind()
    except (zmq.ZMQError, ValueError, OSError) as exc:
        link.send("failed", message=f"cannot bind {config.endpoint}: {exc}")
        link.close()
        return 1
    link.send("ready", endpoint=endpoint)
    companion.serve()
    link.close()
    return 0


def start_companion(
    config: LoopConfig, rig: RigConfig, loop_id: str, rate_hz: int, clock: str, loop_cpu: int | None
) -> CompanionProcess:
    """Fork the companion (before any thread or real-time setup exists) and return its handle."""
    (loop_read, loop_write), (child_read, child_write) = link_pair()
    pid = os.fork()
    if pid == 0:
        code = 1
        try:
            os.close(loop_read)
            os.close(loop_write)
            link = Link(child_read, child_write)
            code = _run_child(config, rig, link, (loop_id, rate_hz, clock), loop_cpu)
        except BaseException:
            log.exception("companion_crashed")
        finally:
            os._exit(code)
    os.close(child_read)
    os.close(child_write)
    return CompanionProcess(pid, Link(loop_read, loop_write))


__all__ = ["Companion", "CompanionError", "CompanionProcess", "MirrorJob", "start_companion"]
