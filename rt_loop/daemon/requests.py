"""The loop's side of every protocol request: decode, check the lease, act, reply.

A mixin of ``LoopDaemon`` (its methods take the daemon as ``self``). Every handler runs in the
slack after a tick's write and is bounded: decode, validate and compile one message, queue a
job, reply with a non-blocking send (docs/protocol.md).
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from pydantic import BaseModel

from protocol import codec
from protocol.constants import GUARD_MIN_TICKS
from protocol.errors import ErrorCode, ProtocolError
from protocol.law import OPERATOR_NAMES
from protocol.messages import (
    Abort,
    Accepted,
    Ack,
    AuxiliaryDescription,
    Baseline,
    Bye,
    Error,
    Evaluate,
    HeartbeatReply,
    HeartbeatRequest,
    Hello,
    Limits,
    Ok,
    Rejected,
    Request,
    Reset,
    RigDescription,
    Status,
    StatusRequest,
    Welcome,
)
from protocol.version import SOFTWARE_VERSION
from rt_loop.daemon.jobs import Job, JobRejectedError, baseline_job, evaluate_job, max_replay_ticks
from rt_loop.daemon.link import Link
from rt_loop.daemon.server import Lease, LoopServer
from rt_loop.daemon.states import LoopState
from rt_loop.daemon.timing import Histogram, timing_stats

if TYPE_CHECKING:
    from numpy.typing import NDArray

    from hw_drivers.base import DaqBackend
    from protocol.rig import RigConfig
    from rt_loop.daemon.config import LoopConfig
    from rt_loop.daemon.outcome import BaselineRef
    from rt_loop.daemon.realtime import RealtimeReport
    from rt_loop.daemon.spool import Spool

ACTUATORS = ["top", "bottom", "left", "right"]


class RequestHandlers:
    """Protocol handlers of ``LoopDaemon``; ``handle_payload`` is the entry point."""

    if TYPE_CHECKING:  # the daemon state these handlers read and change (set in LoopDaemon.__init__)
        config: LoopConfig
        rig: RigConfig
        daq: DaqBackend
        server: LoopServer | None
        link: Link | None
        spool: Spool
        outbox: list[tuple[bytes, BaseModel | bytes]]
        realtime: RealtimeReport
        loop_id: str
        clock: str
        rate_hz: int
        q_pa: float
        state: LoopState
        phase: str | None
        phase_left: int
        queue: deque[Job]
        current: Job | None
        baseline: BaselineRef | None
        fault_reason: str | None
        invalid_in_row: int
        shutting_down: bool
        k: int
        valves_off_k: int
        ticks_run: int
        missed_total: int
        run_lateness: Histogram
        run_compute: Histogram
        all_windows_lateness: Histogram
        all_windows_compute: Histogram
        all_windows_missed: int
        chore_ns: Histogram
        handle_ns: Histogram
        handle_ns_by_type: dict[str, Histogram]
        line_view: NDArray[Any]
        _handlers: dict[str, Callable[[bytes, Any], None]]
        _log_queue: list[dict[str, Any]]
        _resend: deque[str]
        _local_holder: bytes | None
        _last_baseline_reasons: list[str]
        _started_ns: int
        _chores_due: bool
        _mirror_dirty: bool
        _next_heartbeat_ns: int
        _lease_client: str | None
        _front_stats: dict[str, list[float]]

        def _transition(self, target: LoopState, reason: str) -> None: ...
        def _begin_rest(self, reason: str) -> None: ...
        def _idle(self, reason: str) -> None: ...
        def _run_off(self) -> None: ...

    def _send(self, identity: bytes, message: BaseModel | bytes) -> None:
        server = self.server
        if server is None and self.link is not None:
            payload = message if isinstance(message, bytes) else codec.encode(message)
            self.link.send("send", identity=identity, payload=payload)
        elif server is None:
            self.outbox.append((identity, message))
        elif isinstance(message, bytes):
            server.send_bytes(identity, message)
        else:
            server.send(identity, message)

    def _service_one(self, server: LoopServer) -> None:
        start = time.perf_counter_ns()
        received = server.receive()
        if received is not None:
            kind = self.handle_payload(*received)
            self._record_handling(kind, time.perf_counter_ns() - start)

    def _record_handling(self, kind: str, elapsed_ns: int) -> None:
        """Add one handled message to the overall and the per-type histograms."""
        self.handle_ns.record(elapsed_ns)
        by_type = self.handle_ns_by_type.get(kind)
        if by_type is None:
            by_type = self.handle_ns_by_type[kind] = Histogram()
        by_type.record(elapsed_ns)

    def _serve_lease(self, server: LoopServer, now_ns: int) -> Lease | None:
        """Let a silent holder's lease lapse, send the holder its heartbeat; the lease still held."""
        config = self.config
        lease = server.lease
        if lease is not None and lease.lapsed(now_ns, config.lease_timeout_s):
            self._lease_lapsed(f"no message for {config.lease_timeout_s} s")
            return None
        if lease is not None and now_ns >= self._next_heartbeat_ns:
            self._next_heartbeat_ns = now_ns + int(config.heartbeat_interval_s * 1e9)
            server.send(lease.identity, HeartbeatReply(state=self.state.value, unacked=len(self.spool)))
        return lease

    def handle_payload(self, identity: bytes, payload: bytes) -> str:
        """Decode, validate and act on one message; every failure becomes an ``error`` or ``rejected``.

        Returns the request type (``error`` when the message could not be read).
        """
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
            self._log_queue.append({"event": "handler_failed", "type": request.type, "error": repr(exc)})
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
        self._log_queue.append({"event": "lease_taken", "client_id": request.client_id})
        self._send(identity, self._welcome(request, session))
        self._resend.clear()
        self._resend.extend(self.spool.ids())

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
            running=self.current.eval_id if self.current is not None else None,
            queued=[job.eval_id for job in self.queue],
            unacked=self.spool.ids(),
            baseline_id=self.baseline.result_id if self.baseline is not None else None,
        )

    def _queue_job(self, identity: bytes, request_id: Any, eval_id: str, build: Callable[[], Job]) -> None:
        if not self._lease_gate(identity, request_id, eval_id):
            return
        code: ErrorCode | None = None
        text = ""
        pending = len(self.queue) + (1 if self.current is not None else 0)
        if self.shutting_down:
            code, text = ErrorCode.SHUTTING_DOWN, "the loop is stopping"
        elif self.state is LoopState.FAULT:
            code, text = ErrorCode.FAULT, f"the loop is in FAULT ({self.fault_reason}); send reset"
        elif any(job.eval_id == eval_id for job in self._pending_jobs()):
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
            and not any(j.kind == "baseline" for j in self._pending_jobs())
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
        self._send(identity, Accepted(id=request_id, eval_id=eval_id, queue_position=pending))
        self._enqueue(job)

    def _enqueue(self, job: Job) -> None:
        """Queue an accepted job (and leave IDLE for its rest)."""
        self.queue.append(job)
        self._mirror_dirty = True
        if self.state is LoopState.IDLE:
            self._begin_rest(f"{job.eval_id} queued")

    def _no_baseline_message(self) -> str:
        if self._last_baseline_reasons:
            return (
                "no valid baseline: the last one was invalid ("
                + "; ".join(self._last_baseline_reasons)
                + "); send baseline again (J divides by it)"
            )
        return "no baseline measured or queued yet: send baseline first (J divides by it)"

    def _pending_jobs(self) -> list[Job]:
        jobs = list(self.queue)
        if self.current is not None:
            jobs.append(self.current)
        return jobs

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
        """The loop's state as a ``status`` reply."""
        lease = self.server.lease if self.server is not None else None
        by_type = self._handling_by_type()
        return Status(
            id=request_id,
            state=self.state.value,
            phase=self.phase,
            lease_holder=lease.client_id if lease is not None else self._lease_client,
            running=self.current.eval_id if self.current is not None else None,
            queued=[job.eval_id for job in self.queue],
            unacked=self.spool.ids(),
            baseline_id=self.baseline.result_id if self.baseline is not None else None,
            ticks=self.ticks_run,
            missed_deadlines=self.missed_total,
            late_samples=self.daq.late_samples,
            clock=self.clock,
            realtime_granted=self.realtime.granted,
            fault_reason=self.fault_reason,
            uptime_s=(time.perf_counter_ns() - self._started_ns) / 1e9,
            run_timing=timing_stats(
                self.clock,
                self.ticks_run,
                self.run_lateness,
                self.run_compute,
                self.missed_total,
                self.daq.late_samples,
                self.realtime.granted,
            ),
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
            messages_handled=self._messages_handled(),
            handle_p99_us=self.handle_ns.quantile_us(0.99),
            handle_max_us=self.handle_ns.max_us,
            handle_p50_us_by_type=by_type[0],
            handle_p99_us_by_type=by_type[1],
            handle_count_by_type=by_type[2],
            dropped_sends=self.server.dropped_sends if self.server is not None else 0,
        )

    def _handling_by_type(self) -> tuple[dict[str, float], dict[str, float], dict[str, int]]:
        """Handling p50, p99 (us) and counts by message type; with a companion, its figures and ours."""
        prefix = "loop_" if self.link is not None else ""
        p50 = {prefix + k: h.quantile_us(0.5) for k, h in self.handle_ns_by_type.items()}
        p99 = {prefix + k: h.quantile_us(0.99) for k, h in self.handle_ns_by_type.items()}
        count = {prefix + k: h.count for k, h in self.handle_ns_by_type.items()}
        for kind, (front_p50, front_p99, front_count) in self._front_stats.items():
            p50[kind] = front_p50
            p99[kind] = front_p99
            count[kind] = int(front_count)
        return p50, p99, count

    def _messages_handled(self) -> int:
        """Client messages handled: by the companion when there is one (it serves the socket)."""
        if self.link is not None:
            return int(sum(count for _, _, count in self._front_stats.values()))
        return self.handle_ns.count

    def _on_abort(self, identity: bytes, request: Abort) -> None:
        if not self._lease_gate(identity, request.id, request.eval_id):
            return
        aborted = self._abort(request.eval_id)
        self._send(identity, Ok(id=request.id, aborted=aborted))

    def _abort(self, eval_id: str | None) -> list[str]:
        self._mirror_dirty = True
        aborted = [job.eval_id for job in self.queue if eval_id is None or job.eval_id == eval_id]
        self.queue = deque(job for job in self.queue if eval_id is not None and job.eval_id != eval_id)
        job = self.current
        if job is not None and (eval_id is None or job.eval_id == eval_id):
            aborted.insert(0, job.eval_id)
            if job.started:
                self._run_off()
                self.valves_off_k = self.k
            if self.queue:
                self._begin_rest_from_current(f"{job.eval_id} aborted")
            else:
                self._idle(f"{job.eval_id} aborted")
        return aborted

    def _begin_rest_from_current(self, reason: str) -> None:
        self._mirror_dirty = True
        if self.state is LoopState.REST:
            self.current = self.queue.popleft()
            self.phase_left = max(self.phase_left, GUARD_MIN_TICKS)
            self._chores_due = True
            return
        self._begin_rest(reason)

    def _on_ack(self, identity: bytes, request: Ack) -> None:
        if not self._lease_gate(identity, request.id):
            return
        removed = self.spool.ack(request.result_id)
        self._send(
            identity, Ok(id=request.id, detail="" if removed else "not pending (already acknowledged?)")
        )

    def _on_heartbeat(self, identity: bytes, request: HeartbeatRequest) -> None:
        server = self.server
        if server is not None and not server.touch(identity, request.session):
            self._lease_gate(identity, request.id)
            return
        reply = HeartbeatReply(id=request.id, state=self.state.value, unacked=len(self.spool), solicited=True)
        self._send(identity, reply)

    def _on_reset(self, identity: bytes, request: Reset) -> None:
        if not self._lease_gate(identity, request.id):
            return
        if self.state is not LoopState.FAULT:
            self._send(
                identity,
                Rejected(
                    id=request.id,
                    code=ErrorCode.BAD_STATE,
                    message=f"reset applies in FAULT; the loop is {self.state.value}",
                ),
            )
            return
        self.fault_reason = None
        self.invalid_in_row = 0
        self._transition(LoopState.IDLE, "reset")
        self._send(identity, Ok(id=request.id))

    def _on_bye(self, identity: bytes, request: Bye) -> None:
        if not self._lease_gate(identity, request.id):
            return
        self._send(identity, Ok(id=request.id, detail="lease released"))
        self._lease_lapsed("client said bye")

    def _lease_lapsed(self, reason: str) -> None:
        """Drop the queue and the lease; a running evaluation finishes and its result is kept."""
        server = self.server
        lease = server.release_lease() if server is not None else None
        client_id = lease.client_id if lease is not None else self._lease_client
        self._local_holder = None
        self._lease_client = None
        self._mirror_dirty = True
        dropped = [job.eval_id for job in self.queue]
        self.queue.clear()
        job = self.current
        if job is not None and not job.started:
            dropped.insert(0, job.eval_id)
            self._idle("lease lapsed before the next evaluation started")
        self._log_queue.append(
            {
                "event": "lease_released",
                "client_id": client_id,
                "reason": reason,
                "dropped": dropped,
                "running": self.current.eval_id if self.current else None,
            }
        )


__all__ = ["ACTUATORS", "RequestHandlers"]
