"""The loop's companion: the only thing that speaks ZeroMQ, and everything the tick thread does not do.

One handler table answers every request (decode, validate, compile, admission, lease,
exactly-once by eval_id). Accepted jobs go to the tick thread as ``enqueue`` frames; the
tick thread's ``state`` snapshots keep a mirror here that admission, ``welcome`` and
``status`` read. The samples of every tick come through the shared-memory ring
(``collector``); when a window ends (``window_done``) this side builds the result, writes
its HDF5 trace, spools it (fsync) and sends it, and re-sends it until acknowledged. A spool
or trace directory that stops taking writes sends the loop to FAULT (``spool_unwritable``,
``trace_unwritable``) while the result stays in memory and is still delivered.

It runs in a process the loop forks before any real-time setup (the daemon), on a thread
(tests that want one process), or pumped by the caller (no socket): ``rt_loop.daemon.spawn``.
"""

from __future__ import annotations

import contextlib
import itertools
import os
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
from protocol.errors import ErrorCode, ProtocolError
from protocol.law import OPERATOR_NAMES, LawSpec
from protocol.messages import (
    Abort,
    Accepted,
    Ack,
    AuxiliaryDescription,
    Baseline,
    Bye,
    Error,
    Evaluate,
    Forget,
    HeartbeatReply,
    HeartbeatRequest,
    Hello,
    Limits,
    Ok,
    Rejected,
    Request,
    Reset,
    ResultMessage,
    RigDescription,
    Status,
    StatusRequest,
    TraceRequest,
    Welcome,
)
from protocol.results import EvaluationResult, TimingStats
from protocol.rig import RigConfig
from protocol.version import SOFTWARE_VERSION
from rt_loop.daemon.collector import JobSamples, SampleCollector
from rt_loop.daemon.config import LoopConfig
from rt_loop.daemon.frames import ToCompanion, ToLoop, is_window_done, unpack_window_done
from rt_loop.daemon.jobs import (
    Job,
    JobRejectedError,
    baseline_job,
    evaluate_job,
    max_replay_ticks,
)
from rt_loop.daemon.link import Link, LinkClosedError
from rt_loop.daemon.outcome import BaselineRef, ResultContext, WindowReport, build_result, report_from_frame
from rt_loop.daemon.queued import pack_enqueue
from rt_loop.daemon.realtime import RealtimeReport
from rt_loop.daemon.recorder import write_trace
from rt_loop.daemon.reservoir import open_reservoir_pressure
from rt_loop.daemon.ring import (
    H_DAQ_ERRORS,
    H_LATE_SAMPLES,
    H_LONGEST_OP_CPU_NS,
    H_LONGEST_OP_NS,
    H_MISSED,
    H_OPS,
    H_OPS_OVER_TARGET,
    H_TICKS,
    SampleRing,
)
from rt_loop.daemon.server import Lease, LoopServer
from rt_loop.daemon.spool import Spool
from rt_loop.daemon.states import LoopState
from rt_loop.daemon.timing import Histogram, timing_stats
from rt_loop.daemon.trace_files import TraceFiles

log = structlog.get_logger("rt_loop")

ACTUATORS = ["top", "bottom", "left", "right"]
_POLL_IDLE_MS = 20
_POLL_BUSY_MS = 5
"""While jobs are in flight: read the ring this often (10 records paced; the unpaced loop waits only
when the 65536 records are full, and every wake-up here would preempt its ticking)."""
_WARM_PAYLOAD_MAX_BYTES = 1 << 16
_WARM_LAW = LawSpec(instructions=[(0, 1, 0, 3), (3, 4, 2, 3)], constants=[0.5], inputs=["s'1", "s'2", "h7"])
"""What the idle companion keeps warm before the first real ``evaluate``: (s'1 + s'2) * 0.5."""
READY_TIMEOUT_S = 30.0
_RETRY_STORE_S = 1.0


class CompanionError(RuntimeError):
    """The companion could not start (its socket did not bind, or it died): the loop cannot serve."""


@dataclass
class MirrorJob:
    """What the companion knows of a job the loop holds: its sequence number, id and kind."""

    seq: int
    eval_id: str
    kind: str


@dataclass
class Unstored:
    """A finished result the spool could not take yet: kept in memory, sent, retried."""

    result_id: str
    eval_id: str
    payload: bytes


class Companion:
    """The protocol front and the result side of the loop (see the module docstring)."""

    def __init__(
        self,
        config: LoopConfig,
        rig: RigConfig,
        link: Link,
        ring: SampleRing,
        identity: tuple[str, int, str],
    ) -> None:
        self.config = config
        self.rig = rig
        self.to_loop = link
        self.ring = ring.arrays
        self.loop_id, self.rate_hz, self.clock = identity
        self.server: LoopServer | None = None
        self.outbox: list[tuple[bytes, BaseModel | bytes]] = []
        self.spool = Spool(config.spool_dir)
        self.realtime = RealtimeReport(requested=False)
        self.q_pa = 0.0
        self.state = LoopState.IDLE
        self.phase: str | None = None
        self.current: MirrorJob | None = None
        self.queue: deque[MirrorJob] = deque()
        self.fault_reason: str | None = None
        self.shutting_down = False
        self.op_max_us: dict[str, float] = {}
        self.baseline: BaselineRef | None = None
        self._last_baseline_reasons: list[str] = []
        self.jobs: dict[int, Job] = {}
        self._sent_jobs: deque[MirrorJob] = deque()
        self._seq = 0
        self._tokens = itertools.count(1)
        self._awaiting: dict[int, tuple[bytes, Request]] = {}
        self._finishing: deque[WindowReport] = deque()
        self.delivered: set[str] = set()
        self.unstored: list[Unstored] = []
        self._retry_store_ns = 0
        self._payload = b""
        self._builtin_warm_payload = codec.encode(
            Evaluate(id=0, eval_id="keep-warm", law=_WARM_LAW, window_s=config.window_s)
        )
        self._warm_payload = self._builtin_warm_payload
        self._last_handled_ns = 0
        self._resend: deque[str] = deque()
        self._next_heartbeat_ns = 0
        self._next_resend_ns = 0
        self._next_second_ns = 0
        self._missed_at_last_second = 0
        self._started_ns = time.perf_counter_ns()
        self.all_windows_lateness = Histogram()
        self.all_windows_compute = Histogram()
        self.all_windows_missed = 0
        self.chore_ns = Histogram()
        self.handle_ns = Histogram()
        self.handle_ns_by_type: dict[str, Histogram] = {}
        n_aux = len(rig.auxiliary)
        self.collector = SampleCollector(self.ring, n_aux, 1 if rig.q.pitot is not None else 0)
        self._eval_of: dict[str, str] = {}
        for result_id, payload in self.spool.pending():
            self._check_spooled(result_id, payload)
        self._handlers: dict[str, Callable[[bytes, Any], None]] = {
            "hello": self._on_hello,
            "evaluate": self._on_evaluate,
            "baseline": self._on_baseline,
            "status": self._on_status,
            "abort": self._on_abort,
            "reset": self._on_reset,
            "ack": self._on_ack,
            "forget": self._on_forget,
            "heartbeat": self._on_heartbeat,
            "bye": self._on_bye,
            "trace": self._on_trace,
        }

    # ------------------------------------------------------------------ the socket

    def bind(self) -> str:
        """Bind the client socket; the endpoint (a real port for ``*``)."""
        rt = self.config.realtime and self.clock != "unpaced"
        self.server = LoopServer(
            self.config.endpoint,
            max_message_bytes=self.config.max_message_bytes,
            curve_secret_key_file=self.config.curve_secret_key_file,
            curve_allowed_clients_dir=self.config.curve_allowed_clients_dir,
            io_thread_priority=_io_thread_priority(self.config.rt_priority) if rt else None,
        )
        return self.server.endpoint

    def _send(self, identity: bytes, message: BaseModel | bytes, *, unsolicited: bool = False) -> None:
        """Reply (or, ``unsolicited``, notify: heartbeats, results, dropped jobs) without blocking."""
        server = self.server
        if server is None:
            self.outbox.append((identity, message))
        elif isinstance(message, bytes):
            server.send_bytes(identity, message, unsolicited=unsolicited)
        else:
            server.send(identity, message, unsolicited=unsolicited)

    def _send_accepted(
        self, identity: bytes, request_id: Any, eval_id: str, position: int, *, spooled: bool = False
    ) -> None:
        """``accepted``, encoded without building the model (the round trip clients wait on).

        Without a socket the outbox keeps replies as models, as its in-process readers expect.
        """
        if self.server is None:
            reply = Accepted(id=request_id, eval_id=eval_id, queue_position=position, spooled=spooled)
            self.outbox.append((identity, reply))
        else:
            self.server.send_bytes(
                identity, codec.encode_accepted(request_id, eval_id, position, spooled=spooled)
            )

    def _holder(self) -> bytes | None:
        """Socket identity of the lease holder (without a socket: the last ``hello`` sender)."""
        if self.server is None:
            return self._local_holder
        lease = self.server.lease
        return lease.identity if lease is not None else None

    _local_holder: bytes | None = None
    _lease_client: str | None = None

    # ------------------------------------------------------------------ requests

    def handle_payload(self, identity: bytes, payload: bytes) -> str:
        """Decode, validate and act on one message; every failure becomes an ``error`` or ``rejected``.

        Returns the request type (``error`` when the message could not be read).
        """
        start = time.perf_counter_ns()
        self._payload = payload
        kind = self._handle(identity, payload)
        if kind == "evaluate" and len(payload) <= _WARM_PAYLOAD_MAX_BYTES:
            self._warm_payload = payload
        now = time.perf_counter_ns()
        self._last_handled_ns = now
        self.handle_ns.record(now - start)
        by_type = self.handle_ns_by_type.get(kind)
        if by_type is None:
            by_type = self.handle_ns_by_type[kind] = Histogram()
        by_type.record(now - start)
        return kind

    def _handle(self, identity: bytes, payload: bytes) -> str:
        try:
            request: Request = codec.decode_request(
                payload,
                max_bytes=self.config.max_message_bytes,
                max_instructions=self.config.max_instructions,
            )
        except ProtocolError as exc:
            self._send(identity, Error(id=exc.request_id, code=exc.code, message=exc.message))
            return "error"
        try:
            self._handlers[request.type](identity, request)
        except Exception as exc:  # a bug must not stop the loop: report and carry on
            log.error("handler_failed", type=request.type, error=repr(exc))
            self._send(
                identity,
                Error(id=request.id, code=ErrorCode.INTERNAL, message=f"{type(exc).__name__}: {exc}"),
            )
        return request.type

    def _lease_gate(self, identity: bytes, request_id: Any, eval_id: str | None = None) -> bool:
        server = self.server
        if server is None or server.touch(identity):
            return True
        lease = server.lease
        if lease is None:
            code, text = ErrorCode.NO_LEASE, "no client holds the lease: send hello first"
        else:
            code, text = ErrorCode.LEASE_HELD, f"client {lease.client_id!r} holds the lease"
        self._send(identity, Rejected(id=request_id, code=code, message=text, eval_id=eval_id))
        return False

    def _on_hello(self, identity: bytes, request: Hello) -> None:
        if self.shutting_down:
            self._send(
                identity,
                Rejected(id=request.id, code=ErrorCode.SHUTTING_DOWN, message="the loop is stopping"),
            )
            return
        server = self.server
        session = "local"
        before = server.lease if server is not None else None
        if server is not None:
            lease = server.lease
            now = time.perf_counter_ns()
            if (
                lease is not None
                and lease.client_id != request.client_id
                and not lease.lapsed(now, self.config.lease_timeout_s)
            ):
                self._send(
                    identity,
                    Rejected(
                        id=request.id,
                        code=ErrorCode.LEASE_HELD,
                        message=(
                            f"client {lease.client_id!r} holds the lease; it lapses "
                            f"{self.config.lease_timeout_s} s after that client's last message"
                        ),
                    ),
                )
                return
            if lease is not None and lease.client_id != request.client_id:
                self._lease_lapsed("another client said hello after the lease lapsed")
            session = server.take_lease(request.client_id, identity).session
        self._local_holder = identity
        self._lease_client = request.client_id
        if server is None or server.lease is not before:
            self.to_loop.send(ToLoop.LEASE.value, client_id=request.client_id, reason="hello")
        log.info("lease_taken", client_id=request.client_id)
        self._send(identity, self._welcome(request, session))
        self._resend.clear()
        self._resend.extend(self._unacked())

    def _unacked(self) -> list[str]:
        """Result ids not yet acknowledged: spooled ones, then those only in memory (spool unwritable)."""
        return self.spool.ids() + [u.result_id for u in self.unstored]

    def _unacked_eval_ids(self) -> list[str]:
        return [self._eval_of.get(result_id, "") for result_id in self._unacked()]

    def _welcome(self, request: Hello, session: str) -> Welcome:
        config = self.config
        rig = self.rig
        return Welcome(
            id=request.id,
            session=session,
            loop_id=self.loop_id,
            software_version=SOFTWARE_VERSION,
            state=self.state.value,
            rig=RigDescription(
                name=rig.name,
                daq=config.daq,
                sample_rate_hz=self.rate_hz,
                n_sensors=len(rig.sensors),
                feedback_sensors=list(config.feedback_sensors),
                actuators=list(ACTUATORS),
                valve_lines=list(rig.valve_lines),
                auxiliary=[
                    AuxiliaryDescription(name=a.name, role=a.role, unit=a.unit) for a in rig.auxiliary
                ],
                calibration_hash=rig.calibration_hash(),
                q_kind=rig.q.kind,
                q_pa=self.q_pa if self.q_pa > 0 else None,
            ),
            limits=Limits(
                max_instructions=config.max_instructions,
                max_message_bytes=config.max_message_bytes,
                queue_depth=config.queue_depth,
                max_window_s=config.max_window_s,
                min_baseline_window_s=config.min_baseline_window_s,
                max_replay_ticks=max_replay_ticks(config, self.rate_hz),
                operators=list(OPERATOR_NAMES),
            ),
            clock=self.clock,
            realtime_granted=self.realtime.granted,
            realtime_missing=list(self.realtime.missing),
            rest_s=config.effective_rest_s,
            default_settle_s=config.settle_s,
            default_window_s=config.window_s,
            heartbeat_interval_s=config.heartbeat_interval_s,
            lease_timeout_s=config.lease_timeout_s,
            running=self._running(),
            queued=[job.eval_id for job in self.queue],
            unacked=self._unacked(),
            unacked_eval_ids=self._unacked_eval_ids(),
            baseline_id=self.baseline.result_id if self.baseline is not None else None,
        )

    def _pending(self) -> list[MirrorJob]:
        """Jobs queued, running, or finished in the loop but whose result is not built yet."""
        jobs = list(self.queue)
        if self.current is not None:
            jobs.append(self.current)
        jobs.extend(
            MirrorJob(r.seq, r.eval_id, self.jobs[r.seq].kind if r.seq in self.jobs else "")
            for r in self._finishing
        )
        return jobs

    def _running(self) -> str | None:
        """The job in progress: running in the loop, or finished there with its result still being built."""
        if self.current is not None:
            return self.current.eval_id
        return self._finishing[0].eval_id if self._finishing else None

    def _queue_job(self, identity: bytes, request_id: Any, eval_id: str, build: Callable[[], Job]) -> None:
        if not self._lease_gate(identity, request_id, eval_id):
            return
        if self._exactly_once(identity, request_id, eval_id):
            return
        code: ErrorCode | None = None
        text = ""
        pending = len(self.queue) + (1 if self.current is not None else 0)
        if self.shutting_down:
            code, text = ErrorCode.SHUTTING_DOWN, "the loop is stopping"
        elif self.state is LoopState.FAULT:
            code, text = ErrorCode.FAULT, f"the loop is in FAULT ({self.fault_reason}); send reset"
        elif any(job.eval_id == eval_id for job in self._pending()):
            code, text = ErrorCode.DUPLICATE_EVAL_ID, f"eval_id {eval_id!r} is already queued or running"
        elif pending >= self.config.queue_depth:
            code, text = (
                ErrorCode.QUEUE_FULL,
                f"{pending} evaluations pending (queue_depth = {self.config.queue_depth})",
            )
        if code is None:
            try:
                job = build()
            except JobRejectedError as exc:
                code, text = exc.code, exc.message
        if code is not None:
            self._send(identity, Rejected(id=request_id, code=code, message=text, eval_id=eval_id))
            return
        if (
            job.kind != "baseline"
            and self.baseline is None
            and not any(j.kind == "baseline" for j in self._pending())
        ):
            self._send(
                identity,
                Rejected(
                    id=request_id,
                    code=ErrorCode.NO_BASELINE,
                    message=self._no_baseline_message(),
                    eval_id=eval_id,
                ),
            )
            return
        self._send_accepted(identity, request_id, eval_id, pending)
        self._seq += 1
        job.seq = self._seq
        self.jobs[job.seq] = job
        self.collector.watch(job)
        self.to_loop.send_body(pack_enqueue(job.seq, job))
        mirror = MirrorJob(job.seq, job.eval_id, job.kind)
        self._sent_jobs.append(mirror)
        self.queue.append(mirror)

    def _exactly_once(self, identity: bytes, request_id: Any, eval_id: str) -> bool:
        """An eval_id runs at most once per loop lifetime: re-send a stored result, refuse a delivered one."""
        if eval_id in self.delivered:
            self._send(
                identity,
                Rejected(
                    id=request_id,
                    code=ErrorCode.ALREADY_DELIVERED,
                    message=f"eval_id {eval_id!r} was run and its result acknowledged (or forgotten) in this "
                    "loop's lifetime; use a new eval_id to run it again",
                    eval_id=eval_id,
                ),
            )
            return True
        result_id = next((rid for rid in self._unacked() if self._eval_of.get(rid) == eval_id), None)
        if result_id is None:
            return False
        self._send_accepted(identity, request_id, eval_id, 0, spooled=True)
        payload = self._payload_of(result_id)
        if payload is not None:
            self._send(identity, payload, unsolicited=True)
        return True

    def _payload_of(self, result_id: str) -> bytes | None:
        payload = self.spool.get(result_id)
        if payload is None:
            payload = next((u.payload for u in self.unstored if u.result_id == result_id), None)
        return payload

    def _no_baseline_message(self) -> str:
        if self._last_baseline_reasons:
            return (
                "no valid baseline: the last one was invalid ("
                + "; ".join(self._last_baseline_reasons)
                + "); send baseline again (J divides by it)"
            )
        return "no baseline measured or queued yet: send baseline first (J divides by it)"

    def _on_evaluate(self, identity: bytes, request: Evaluate) -> None:
        self._queue_job(
            identity, request.id, request.eval_id, lambda: evaluate_job(request, self.config, self.rate_hz)
        )

    def _on_baseline(self, identity: bytes, request: Baseline) -> None:
        self._queue_job(
            identity, request.id, request.eval_id, lambda: baseline_job(request, self.config, self.rate_hz)
        )

    def _on_status(self, identity: bytes, request: StatusRequest) -> None:
        if self.server is not None:
            self.server.touch(identity)
        self._send(identity, self.status(request.id))

    def status(self, request_id: Any = None) -> Status:
        """The loop's state as a ``status`` reply (the mirror, the ring's counters, our histograms)."""
        self.collector.poll()
        header = self.ring.header
        ticks = int(header[H_TICKS])
        missed = int(header[H_MISSED])
        late = int(header[H_LATE_SAMPLES])
        lease = self.server.lease if self.server is not None else None
        p50 = {k: h.quantile_us(0.5) for k, h in self.handle_ns_by_type.items()}
        p99 = {k: h.quantile_us(0.99) for k, h in self.handle_ns_by_type.items()}
        count = {k: h.count for k, h in self.handle_ns_by_type.items()}
        return Status(
            id=request_id,
            state=self.state.value,
            phase=self.phase,
            lease_holder=lease.client_id if lease is not None else self._lease_client,
            running=self._running(),
            queued=[job.eval_id for job in self.queue],
            unacked=self._unacked(),
            unacked_eval_ids=self._unacked_eval_ids(),
            baseline_id=self.baseline.result_id if self.baseline is not None else None,
            ticks=ticks,
            missed_deadlines=missed,
            late_samples=late,
            clock=self.clock,
            realtime_granted=self.realtime.granted,
            fault_reason=self.fault_reason,
            uptime_s=(time.perf_counter_ns() - self._started_ns) / 1e9,
            run_timing=timing_stats(
                self.clock,
                ticks,
                self.collector.run_lateness,
                self.collector.run_compute,
                missed,
                late,
                self.realtime.granted,
            ),
            last_window_timing=self._last_window[1] if self._last_window is not None else None,
            last_window_eval_id=self._last_window[0] if self._last_window is not None else None,
            baseline_age_s=self._baseline_age_s(),
            window_timing=timing_stats(
                self.clock,
                self.all_windows_lateness.count,
                self.all_windows_lateness,
                self.all_windows_compute,
                self.all_windows_missed,
                0,
                self.realtime.granted,
            ),
            chore_max_us=self.chore_ns.max_us,
            tick_thread_longest_op_us=int(header[H_LONGEST_OP_NS]) / 1000,
            tick_thread_op_max_us=dict(self.op_max_us),
            tick_thread_longest_op_cpu_us=int(header[H_LONGEST_OP_CPU_NS]) / 1000,
            tick_thread_ops=int(header[H_OPS]),
            tick_thread_ops_over_100us=int(header[H_OPS_OVER_TARGET]),
            messages_handled=self.handle_ns.count,
            handle_p99_us=self.handle_ns.quantile_us(0.99),
            handle_max_us=self.handle_ns.max_us,
            handle_p50_us_by_type=p50,
            handle_p99_us_by_type=p99,
            handle_count_by_type=count,
            dropped_sends=self.server.dropped_sends if self.server is not None else 0,
        )

    def _on_abort(self, identity: bytes, request: Abort) -> None:
        if self._lease_gate(identity, request.id, request.eval_id):
            token = next(self._tokens)
            self._awaiting[token] = (identity, request)
            self.to_loop.send(ToLoop.ABORT.value, token=token, eval_id=request.eval_id)

    def _on_reset(self, identity: bytes, request: Reset) -> None:
        if self._lease_gate(identity, request.id):
            token = next(self._tokens)
            self._awaiting[token] = (identity, request)
            self.to_loop.send(ToLoop.RESET.value, token=token)

    def _on_ack(self, identity: bytes, request: Ack) -> None:
        if not self._lease_gate(identity, request.id):
            return
        removed = self._drop_result(request.result_id)
        self._send(
            identity, Ok(id=request.id, detail="" if removed else "not pending (already acknowledged?)")
        )

    def _drop_result(self, result_id: str) -> bool:
        """Forget an acknowledged (or unwanted) result: spool file and memory; its eval_id is delivered."""
        removed = self.spool.ack(result_id)
        kept = len(self.unstored)
        self.unstored = [u for u in self.unstored if u.result_id != result_id]
        removed = removed or len(self.unstored) < kept
        eval_id = self._eval_of.pop(result_id, None)
        if removed and eval_id is not None:
            self.delivered.add(eval_id)
        return removed

    def _on_forget(self, identity: bytes, request: Forget) -> None:
        if not self._lease_gate(identity, request.id):
            return
        wanted = set(request.eval_ids)
        forgotten = []
        for result_id in self._unacked():
            eval_id = self._eval_of.get(result_id)
            if eval_id in wanted and self._drop_result(result_id):
                forgotten.append(eval_id)
        log.info("results_forgotten", eval_ids=forgotten)
        self._send(identity, Ok(id=request.id, forgotten=forgotten))

    def _on_heartbeat(self, identity: bytes, request: HeartbeatRequest) -> None:
        server = self.server
        if server is not None and not server.touch(identity, request.session):
            self._lease_gate(identity, request.id)
            return
        unacked = len(self._unacked())
        reply = HeartbeatReply(id=request.id, state=self.state.value, unacked=unacked, solicited=True)
        self._send(identity, reply)

    def _on_bye(self, identity: bytes, request: Bye) -> None:
        if not self._lease_gate(identity, request.id):
            return
        self._send(identity, Ok(id=request.id, detail="lease released"))
        self._lease_lapsed("client said bye")

    def _lease_lapsed(self, reason: str) -> None:
        """Release the lease here; the loop drops its queue (a running evaluation finishes)."""
        lease = self.server.release_lease() if self.server is not None else None
        client_id = lease.client_id if lease is not None else self._lease_client
        self._local_holder = None
        self._lease_client = None
        self.to_loop.send(ToLoop.LEASE.value, client_id=None, reason=reason)
        dropped = [job.eval_id for job in self.queue]
        self.queue.clear()
        self._sent_jobs.clear()
        log.info(
            "lease_released",
            client_id=client_id,
            reason=reason,
            dropped=dropped,
            running=self.current.eval_id if self.current else None,
        )

    def _serve_lease(self, now_ns: int) -> Lease | None:
        """Let a silent holder's lease lapse, send the holder its heartbeat; the lease still held."""
        server = self.server
        if server is None:
            return None
        config = self.config
        lease = server.lease
        if lease is not None and lease.lapsed(now_ns, config.lease_timeout_s):
            self._lease_lapsed(f"no message for {config.lease_timeout_s} s")
            return None
        if lease is not None and now_ns >= self._next_heartbeat_ns:
            self._next_heartbeat_ns = now_ns + int(config.heartbeat_interval_s * 1e9)
            heartbeat = HeartbeatReply(state=self.state.value, unacked=len(self._unacked()))
            server.send(lease.identity, heartbeat, unsolicited=True)
        return lease

    # ------------------------------------------------------------------ the tick thread's frames

    def on_frame(self, frame: dict[str, Any] | bytes) -> None:
        """Apply one frame from the tick thread (``frames.ToCompanion``; ``window_done`` is binary)."""
        if isinstance(frame, bytes):
            if not is_window_done(frame):
                log.error("link_frame_unknown", detail=f"a {len(frame)}-byte binary frame, tag {frame[0]}")
                return
            frame = unpack_window_done(frame)
        kind = frame["kind"]
        if kind == ToCompanion.STATE:
            self._mirror(frame)
        elif kind == ToCompanion.WINDOW_DONE:
            self._finishing.append(report_from_frame(frame))
        elif kind == ToCompanion.DROPPED:
            self._dropped(frame)
        elif kind == ToCompanion.REPLY:
            self._reply(frame)
        elif kind == ToCompanion.EVENT:
            log.info(
                frame.get("event", "loop_event"),
                **{k: v for k, v in frame.items() if k not in ("kind", "event")},
            )

    def _mirror(self, frame: dict[str, Any]) -> None:
        for from_state, to_state, reason, tick in frame.get("transitions", ()):
            log.info("transition", from_state=from_state, to_state=to_state, reason=reason, tick=tick)
        previous = self.state
        self.state = LoopState(frame["state"])
        self.phase = frame["phase"]
        self.fault_reason = frame["fault_reason"]
        self.shutting_down = frame["shutting_down"]
        self.clock = frame["clock"]
        self.q_pa = frame["q_pa"]
        self.op_max_us = dict(frame["op_max_us"])
        self.realtime = RealtimeReport(
            requested=True, sched_fifo=frame["realtime_granted"], missing=list(frame["realtime_missing"])
        )
        applied = frame["enqueued_seq"]
        while self._sent_jobs and self._sent_jobs[0].seq <= applied:
            self._sent_jobs.popleft()
        current = frame["current"]
        self.current = None if current is None else MirrorJob(*current)
        self.queue = deque(MirrorJob(*job) for job in frame["queued"])
        self.queue.extend(self._sent_jobs)
        live = {job.seq for job in self._pending()} | {r.seq for r in self._finishing}
        for seq in [s for s in self.jobs if s <= applied and s not in live]:
            self.jobs.pop(seq)
            self.collector.release(seq)
        if previous is LoopState.FAULT and self.state is not LoopState.FAULT:
            self._retry_store_ns = 0

    def _dropped(self, frame: dict[str, Any]) -> None:
        job = self.jobs.pop(frame["seq"], None)
        self.collector.release(frame["seq"])
        holder = self._holder()
        if holder is not None:
            self._send(
                holder,
                Rejected(
                    id=None if job is None else job.request_id,
                    code=ErrorCode(frame["code"]),
                    message=frame["message"],
                    eval_id=frame["eval_id"],
                ),
                unsolicited=True,
            )

    def _reply(self, frame: dict[str, Any]) -> None:
        awaiting = self._awaiting.pop(frame["token"], None)
        if awaiting is None:
            return
        identity, request = awaiting
        if isinstance(request, Abort):
            self._send(identity, Ok(id=request.id, aborted=list(frame["aborted"])))
        elif frame["reset"]:
            self._send(identity, Ok(id=request.id))
        else:
            self._send(
                identity,
                Rejected(
                    id=request.id,
                    code=ErrorCode.BAD_STATE,
                    message=f"reset applies in FAULT; the loop is {frame['state']}",
                ),
            )

    # ------------------------------------------------------------------ results

    def _finish_ready(self, settled: bool = True) -> None:
        """Build, trace, spool and send every finished window whose samples have all been read."""
        while self._finish_one(settled):
            pass

    def _finish_one(self, settled: bool = True) -> bool:
        """Build, trace, spool and send the oldest finished window if its samples are read; True if done.

        ``settled``: also wait for the loop's snapshot to show the job finished, so a client that
        asks ``status`` after its result sees the loop past that job.
        """
        if not (self._finishing and self.collector.last_k >= self._finishing[0].last_k):
            return False
        if settled and self.current is not None and self.current.seq == self._finishing[0].seq:
            return False
        report = self._finishing.popleft()
        start = time.perf_counter_ns()
        self._finish(report)
        self.chore_ns.record(time.perf_counter_ns() - start)
        return True

    def _finish(self, report: WindowReport) -> None:
        job = self.jobs.pop(report.seq, None)
        samples = self.collector.release(report.seq)
        if job is None or samples is None or report.stats.window_ticks == 0:
            return
        notes = list(report.notes)
        if samples.lost:
            notes.append(
                f"{samples.lost} samples of the sample ring were overwritten before the companion read them "
                "(trace, timing and diagnostics incomplete)"
            )
        report = WindowReport(**{**report.__dict__, "notes": notes})
        self.all_windows_lateness.merge(samples.lateness)
        self.all_windows_compute.merge(samples.compute)
        self.all_windows_missed += report.window_missed
        result_id = os.urandom(8).hex()
        trace_ref = self._write_trace(job, samples, report, result_id)
        context = ResultContext(
            clock=self.clock,
            realtime_granted=self.realtime.granted,
            miss_policy=self.config.miss_policy,
            rate_hz=self.rate_hz,
            calibration_hash=self.rig.calibration_hash(),
            daq=self.config.daq,
            seed=self.config.sim_seed if self.config.daq == "sim" else None,
            baseline=self.baseline,
        )
        result, unforced = build_result(
            job,
            report,
            context,
            samples.lateness,
            samples.compute,
            trace_ref=trace_ref,
            unforced_cp=samples.unforced_cp(),
            longest_late_run=samples.longest_late_run,
        )
        diagnostics = self._diagnostics(result.j, samples)
        diagnostics = {**diagnostics, **open_reservoir_pressure(self.rig, samples)}
        if diagnostics:
            result = result.model_copy(update={"diagnostics": diagnostics})
        message = ResultMessage(
            id=job.request_id, result_id=result_id, eval_id=job.eval_id, result=result, unforced_cp=unforced
        )
        payload = codec.encode(message)
        self._eval_of[result_id] = job.eval_id
        self._store(result_id, job.eval_id, payload)
        self._note_window(result_id, job.eval_id, result)
        if job.kind == "baseline":
            self._last_baseline_reasons = list(result.invalid_reasons)
            if result.valid:
                self.baseline = BaselineRef(result_id=result_id, mean_cp=result.mean_cp)
        log.info(
            "result",
            eval_id=job.eval_id,
            result_id=result_id,
            kind=job.kind,
            j=result.j,
            valid=result.valid,
            reasons=result.invalid_reasons,
            missed=result.timing.missed_deadlines,
            lateness_p999_us=result.timing.lateness_p999_us,
        )
        holder = self._holder()
        if holder is not None:
            self._send(holder, payload, unsolicited=True)

    def _store(self, result_id: str, eval_id: str, payload: bytes) -> None:
        """Spool the result (fsync); if the spool cannot take it, keep it in memory and go to FAULT."""
        try:
            self.spool.put(result_id, payload)
        except OSError as exc:
            self.unstored.append(Unstored(result_id, eval_id, payload))
            self._environment_fault(
                "spool_unwritable",
                f"cannot write result {result_id} to the spool {self.config.spool_dir}: {exc}; "
                "free space or fix the directory, then reset (the result is kept in memory and re-sent)",
            )

    def _retry_unstored(self) -> None:
        """Write results kept in memory once the spool takes writes again."""
        still: list[Unstored] = []
        for entry in self.unstored:
            try:
                self.spool.put(entry.result_id, entry.payload)
            except OSError:
                still.append(entry)
        if len(still) < len(self.unstored):
            log.info("results_spooled_late", count=len(self.unstored) - len(still))
        self.unstored = still

    def _environment_fault(self, code: str, detail: str) -> None:
        log.error(code, detail=detail)
        self.to_loop.send(ToLoop.FAULT.value, reason=f"{code}: {detail}")

    def _diagnostics(self, j: float | None, samples: JobSamples) -> dict[str, float]:
        """Plant energetics of the window (C_mu, drag coefficient, ...) with the simulated DAQ."""
        if self.config.daq != "sim" or samples.window_rows == 0:
            return {}
        from sim_plant.config import load_plant_config
        from sim_plant.energetics import energetics

        plant_config = _plant_config(self.config, load_plant_config)
        m = samples.m_sum / samples.window_rows
        v3 = samples.v3_sum / samples.window_rows
        return energetics(plant_config, 1.0 if j is None else j, m, v3)

    def _write_trace(self, job: Job, samples: JobSamples, report: WindowReport, result_id: str) -> str | None:
        if samples.trace is None:
            return None
        aux = self.rig.auxiliary
        path = self.config.trace_dir / f"{job.eval_id}-{result_id}.h5"
        try:
            written = write_trace(
                path,
                samples.trace,
                aux_names=[a.name for a in aux],
                aux_gain=[a.gain_per_v for a in aux],
                aux_offset_v=[a.offset_v for a in aux],
                aux_units=[a.unit for a in aux],
                attrs={
                    "eval_id": job.eval_id,
                    "result_id": result_id,
                    "kind": job.kind,
                    "law_hash": job.law_hash,
                    "sample_rate_hz": self.rate_hz,
                    "settle_samples": job.settle_ticks,
                    "window_start": job.settle_ticks,
                    "window_samples": job.window_ticks,
                    "first_sample_index": report.first_sample_index - job.settle_ticks,
                    "calibration_hash": self.rig.calibration_hash(),
                    "q_pa": report.q_pa,
                    "started_utc": time.strftime("%Y-%m-%dT%H:%M:%S+00:00", time.gmtime(report.started_unix)),
                },
            )
        except OSError as exc:
            self._environment_fault(
                "trace_unwritable",
                f"cannot write the trace of {job.eval_id} to {self.config.trace_dir}: {exc}; "
                "free space or fix the directory, then reset",
            )
            return None
        return str(written)

    def _check_spooled(self, result_id: str, payload: bytes) -> None:
        try:
            reply = codec.decode_reply(payload)
        except ProtocolError as exc:
            moved = self.spool.quarantine(result_id)
            log.error("spool_unreadable", result_id=result_id, error=str(exc), moved_to=str(moved))
            return
        if isinstance(reply, ResultMessage):
            self._eval_of[result_id] = reply.eval_id

    _traces: TraceFiles | None = None
    _last_window: tuple[str, TimingStats] | None = None
    _result_made_ns: dict[str, int] | None = None

    def _note_window(self, result_id: str, eval_id: str, result: EvaluationResult) -> None:
        """Remember the last window's timing and when each valid baseline's result was made (``status``)."""
        self._last_window = (eval_id, result.timing)
        if result.kind == "baseline" and result.valid:
            self._result_made_ns = {result_id: time.monotonic_ns()}

    def _baseline_age_s(self) -> float | None:
        """Seconds since the current baseline's result was made here; None without one."""
        made = self._result_made_ns or {}
        if self.baseline is None or self.baseline.result_id not in made:
            return None
        return (time.monotonic_ns() - made[self.baseline.result_id]) / 1e9

    def _on_trace(self, identity: bytes, request: TraceRequest) -> None:
        """A chunk of a recorded trace, at most our message size; no lease needed (it changes nothing)."""
        if self.server is not None:
            self.server.touch(identity)
        if self._traces is None:
            self._traces = TraceFiles(self.config.trace_dir)
        size = min(request.max_bytes, self.config.max_message_bytes)
        try:
            reply: BaseModel = self._traces.chunk(request.result_id, request.offset, size, request.id)
        except ProtocolError as exc:
            reply = Rejected(id=request.id, code=exc.code, message=exc.message)
        self._send(identity, reply)

    # ------------------------------------------------------------------ running

    def busy(self) -> bool:
        """Jobs in flight or samples waiting: poll the ring often."""
        return bool(self.jobs) or bool(self._finishing) or self.collector.reader.behind > 0

    def pump(self) -> None:
        """One pass: frames, requests, the ring, one finished result, requests again, housekeeping.

        Requests are answered before and after the ring work and each result, so a result being
        built (a few ms: trace, fsync) delays an ``accepted`` by at most one result.
        """
        self._drain_link()
        self._serve_requests()
        self.collector.poll()
        self._drain_link()
        while self._finish_one():
            self._serve_requests()
        self._serve_requests()
        self._housekeeping(time.perf_counter_ns())
        self.to_loop.flush()

    def _serve_requests(self) -> None:
        server = self.server
        if server is None:
            return
        while server.readable():
            received = server.receive()
            if received is not None:
                self.handle_payload(*received)
            self._drain_link()

    def _drain_link(self) -> None:
        while True:
            frame = self.to_loop.receive()
            if frame is None:
                return
            self.on_frame(frame)

    def serve(self) -> None:
        """Serve clients and the tick thread until the tick thread closes the link."""
        server = self.server
        assert server is not None
        poller = zmq.Poller()
        poller.register(server.socket, zmq.POLLIN)
        poller.register(self.to_loop.fd, zmq.POLLIN)
        warm_every_ns = int(self.config.companion_keep_warm_ms * 1e6) if self.clock != "unpaced" else 0
        try:
            while True:
                timeout = _POLL_BUSY_MS if self.busy() else _POLL_IDLE_MS
                if warm_every_ns:
                    timeout = max(1, min(timeout, warm_every_ns // 1_000_000))
                ready = poller.poll(timeout)
                if any(source is server.socket for source, _ in ready):
                    # a request woke us: answer it before the pass reads the link (an empty read
                    # costs ~60 us on cold caches); admission uses the mirror of the last pass
                    self._serve_requests()
                elif not ready and warm_every_ns:
                    now = time.perf_counter_ns()
                    if now - self._last_handled_ns >= warm_every_ns:
                        self._keep_warm()
                        self._last_handled_ns = now
                self.pump()
        except LinkClosedError:
            self.finish()

    def finish(self) -> None:
        """After the tick thread has gone: read the rest of the ring, finish results, let replies leave."""
        with contextlib.suppress(LinkClosedError):
            self._drain_link()
        self.collector.poll()
        self._finishing = deque(r for r in self._finishing if r.last_k <= self.collector.last_k)
        self._finish_ready(settled=False)
        if self.unstored:
            self._retry_unstored()
        if self.unstored:
            log.error(
                "results_not_stored",
                result_ids=[u.result_id for u in self.unstored],
                detail=f"the spool {self.config.spool_dir} took no writes; these results were sent but "
                "are not on disk, so a loop restarted now will not re-send them",
            )
        if self.server is not None:
            self.server.close(linger_ms=500)
            self.server = None

    def _keep_warm(self) -> None:
        """Run the evaluate path (decode, validate, compile, encode a reply) on the last law; send nothing."""
        try:
            request = codec.decode_request(
                self._warm_payload,
                max_bytes=self.config.max_message_bytes,
                max_instructions=self.config.max_instructions,
            )
            if isinstance(request, Evaluate):
                job = evaluate_job(request, self.config, self.rate_hz)
                codec.encode_accepted(request.id, job.eval_id, 0)
                pack_enqueue(0, job)
        except (ProtocolError, JobRejectedError):
            self._warm_payload = self._builtin_warm_payload

    def _housekeeping(self, now_ns: int) -> None:
        lease = self._serve_lease(now_ns)
        holder = (
            lease.identity if lease is not None else (self._local_holder if self.server is None else None)
        )
        if holder is not None:
            if not self._resend and now_ns >= self._next_resend_ns:
                self._resend.extend(self._unacked())
                self._next_resend_ns = now_ns + int(self.config.resend_interval_s * 1e9)
            while self._resend:
                payload = self._payload_of(self._resend.popleft())
                if payload is not None:
                    self._send(holder, payload, unsolicited=True)
        if self.unstored and now_ns >= self._retry_store_ns:
            self._retry_store_ns = now_ns + int(_RETRY_STORE_S * 1e9)
            self._retry_unstored()
        if now_ns >= self._next_second_ns:
            self._each_second(now_ns)

    def _each_second(self, now_ns: int) -> None:
        self._next_second_ns = now_ns + 1_000_000_000
        header = self.ring.header
        missed_total = int(header[H_MISSED])
        missed = missed_total - self._missed_at_last_second
        self._missed_at_last_second = missed_total
        log.info(
            "loop_tick_stats",
            state=self.state.value,
            ticks=int(header[H_TICKS]),
            missed_last_s=missed,
            missed_total=missed_total,
            lateness_max_us=self.collector.run_lateness.max_us,
            compute_max_us=self.collector.run_compute.max_us,
            tick_thread_longest_op_us=int(header[H_LONGEST_OP_NS]) / 1000,
            daq_errors=int(header[H_DAQ_ERRORS]),
            unacked=len(self._unacked()),
            fault_reason=self.fault_reason,
        )


_PLANT_CACHE: dict[tuple[object, str], Any] = {}


def _plant_config(config: LoopConfig, load: Callable[[Path | None, str], Any]) -> Any:
    key = (config.sim_plant_file, config.sim_variant)
    if key not in _PLANT_CACHE:
        _PLANT_CACHE[key] = load(config.sim_plant_file, config.sim_variant)
    return _PLANT_CACHE[key]


def _io_thread_priority(loop_priority: int) -> int | None:
    """One above this thread's SCHED_FIFO priority, below the tick thread's; None when not under SCHED_FIFO.

    The I/O thread shares this thread's CPU: at the same priority a reply queued by ``send`` would
    wait until this thread next blocks (after the enqueue frame and the rest of the pump).
    """
    try:
        if os.sched_getscheduler(0) != os.SCHED_FIFO:
            return None
        own = os.sched_getparam(0).sched_priority
    except OSError:
        return None
    return max(1, min(own + 1, loop_priority - 1))


__all__ = ["ACTUATORS", "READY_TIMEOUT_S", "Companion", "CompanionError", "MirrorJob"]
