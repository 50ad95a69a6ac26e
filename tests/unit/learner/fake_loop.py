"""A fake loop peer (a ROUTER in a thread) that keeps the exactly-once rules of docs/protocol.md.

Every accepted evaluation finishes at once and is spooled until acked; ``hello`` re-sends the
spool; a spooled eval_id sent again gets ``accepted`` with ``spooled`` (no new run); an eval_id
acked in this lifetime gets ``already_delivered``; ``forget`` drops results; ``restart()`` is a
new loop process on the same spool. ``runs`` counts the evaluations it actually ran.
"""

from __future__ import annotations

import re
import threading
from collections import Counter
from datetime import UTC, datetime
from typing import Any
from uuid import uuid4

import zmq
from pydantic import BaseModel

from protocol import codec
from protocol.errors import ErrorCode
from protocol.messages import (
    Accepted,
    HeartbeatReply,
    Limits,
    Ok,
    Rejected,
    Request,
    ResultMessage,
    RigDescription,
    Status,
    Welcome,
)
from protocol.results import EvaluationResult, TimingStats
from tests.unit.learner.campaign_fakes import law_j

_INDEX = re.compile(r"-e(\d+)-a\d+$")


def index_of(eval_id: str) -> int | None:
    """The evaluation index an evaluator's eval id names (None for re-baselines and foreign ids)."""
    match = _INDEX.search(eval_id)
    return None if match is None else int(match.group(1))


class FakeRig(threading.Thread):
    """A loop that evaluates instantly with a fixed landscape (J from ``law_j`` of law hash and index)."""

    def __init__(self, spooled_rule: bool = True, lease_rule: bool = False) -> None:
        super().__init__(daemon=True)
        self.spooled_rule = spooled_rule
        """False: a spooled eval_id sent again is run again (only the learner's claim prevents it)."""
        self.lease_rule = lease_rule
        """True: after a restart, work sent before a new ``hello`` is refused ``no_lease``, as a loop does."""
        self.context: zmq.Context[Any] = zmq.Context()
        self.socket: zmq.Socket[Any] = self.context.socket(zmq.ROUTER)
        self.socket.setsockopt(zmq.LINGER, 0)
        self.socket.bind("tcp://127.0.0.1:*")
        self.endpoint = self.socket.getsockopt_string(zmq.LAST_ENDPOINT)
        self.lock = threading.Lock()
        self.done = threading.Event()
        self.spool: dict[str, ResultMessage] = {}
        """Unacked results by eval_id (survives ``restart``)."""
        self.runs: Counter[str] = Counter()
        """How often each eval_id was actually run."""
        self.requests: list[Request] = []
        self.fault_reason: str | None = None
        self.rejections: list[str] = []
        self._new_lifetime()

    def _new_lifetime(self) -> None:
        self.loop_id = uuid4().hex[:8]
        self.session = ""
        self.acked: set[str] = set()
        self.baseline_id: str | None = None

    def restart(self) -> None:
        """A new loop process: new loop_id, no lease, no baseline, nothing acked; the spool stays."""
        with self.lock:
            self._new_lifetime()

    def keep(self, eval_id: str) -> None:
        """Put a finished baseline under ``eval_id`` in the spool (a result nobody claimed yet)."""

        class _Request:
            type = "baseline"
            id = None

            def __init__(self, name: str) -> None:
                self.eval_id = name

        request = _Request(eval_id)
        with self.lock:
            self.spool[eval_id] = ResultMessage(
                result_id=f"r-{self.loop_id}-{eval_id}", eval_id=eval_id, result=self._result(request)
            )

    def runs_per_index(self) -> Counter[int]:
        """Runs of each evaluation index (whatever the attempt)."""
        counts: Counter[int] = Counter()
        for eid, n in self.runs.items():
            index = index_of(eid)
            if index is not None:
                counts[index] += n
        return counts

    def stop(self) -> None:
        self.done.set()
        self.join(5)

    # ------------------------------------------------------------------ serving

    def run(self) -> None:
        while not self.done.is_set():
            if not self.socket.poll(10):
                continue
            identity, payload = self.socket.recv_multipart()
            request = codec.decode_request(payload)
            with self.lock:
                self.requests.append(request)
                replies = self._handle(request)
            for reply in replies:
                self.socket.send_multipart([identity, codec.encode(reply)])
        self.socket.close(linger=0)
        self.context.term()

    def _handle(self, request: Any) -> list[BaseModel]:
        kind = request.type
        if kind == "hello":
            self.session = uuid4().hex
            return [self._welcome(request.id), *self.spool.values()]
        if kind == "status":
            return [self._status(request.id)]
        if kind == "heartbeat":
            session = getattr(request, "session", None)
            if session is not None and session != self.session:
                return [Rejected(id=request.id, code=ErrorCode.NO_LEASE, message="no lease")]
            return [HeartbeatReply(id=request.id, state=self._state())]
        if kind in ("evaluate", "baseline"):
            return self._evaluate(request)
        if kind == "ack":
            for eid, message in list(self.spool.items()):
                if message.result_id == request.result_id:
                    del self.spool[eid]
                    self.acked.add(eid)
            return [Ok(id=request.id)]
        if kind == "forget":
            forgotten = [eid for eid in request.eval_ids if self.spool.pop(eid, None) is not None]
            return [Ok(id=request.id, forgotten=forgotten)]
        return [Ok(id=request.id)]

    def _evaluate(self, request: Any) -> list[BaseModel]:
        eid = request.eval_id
        if self.lease_rule and not self.session:
            self.rejections.append("no_lease")
            return [Rejected(id=request.id, code=ErrorCode.NO_LEASE, message="send hello first", eval_id=eid)]
        if self.fault_reason is not None:
            self.rejections.append("fault")
            return [Rejected(id=request.id, code=ErrorCode.FAULT, message=self.fault_reason, eval_id=eid)]
        if eid in self.spool and self.spooled_rule:
            return [Accepted(id=request.id, eval_id=eid, queue_position=0, spooled=True), self.spool[eid]]
        if eid in self.acked:
            self.rejections.append("already_delivered")
            return [Rejected(id=request.id, code=ErrorCode.ALREADY_DELIVERED, message="acked", eval_id=eid)]
        if request.type == "evaluate" and self.baseline_id is None:
            return [Rejected(id=request.id, code=ErrorCode.NO_BASELINE, message="none", eval_id=eid)]
        self.runs[eid] += 1
        message = ResultMessage(
            id=request.id, result_id=f"r-{self.loop_id}-{eid}", eval_id=eid, result=self._result(request)
        )
        if request.type == "baseline":
            self.baseline_id = message.result_id
        self.spool[eid] = message
        return [Accepted(id=request.id, eval_id=eid, queue_position=0), message]

    def _result(self, request: Any) -> EvaluationResult:
        index = index_of(request.eval_id) or 0
        if request.type == "baseline":
            kind, law_hash, j, mean_cp = "baseline", "off", None, -0.2
        else:
            law_hash = request.law.content_hash()
            kind, j = "law", law_j(law_hash, index)
            mean_cp = -0.2 * j
        return EvaluationResult(
            kind=kind,
            law_hash=law_hash,
            j=j,
            mean_cp=mean_cp,
            window_s=0.1,
            window_samples=200,
            settle_s=0.0,
            rest_s=0.0,
            duty_cycle=[0.3] * 4,
            switch_count=[10] * 4,
            nan_holds=0,
            guard_deferrals=0,
            timing=TimingStats(clock="unpaced", ticks=200),
            q_pa=1.0,
            calibration_hash="c",
            started_utc=datetime(2024, 1, 1, tzinfo=UTC),
            first_sample_index=0,
            software_version="0",
            daq="sim",
        )

    def _state(self) -> str:
        return "FAULT" if self.fault_reason is not None else "IDLE"

    def _status(self, request_id: Any) -> Status:
        return Status(
            id=request_id,
            state=self._state(),
            unacked=[m.result_id for m in self.spool.values()],
            unacked_eval_ids=list(self.spool),
            baseline_id=self.baseline_id,
            fault_reason=self.fault_reason,
        )

    def _welcome(self, request_id: Any) -> Welcome:
        return Welcome(
            id=request_id,
            session=self.session,
            loop_id=self.loop_id,
            software_version="0",
            state=self._state(),
            rig=RigDescription(
                name="fake",
                daq="sim",
                sample_rate_hz=2000,
                n_sensors=16,
                feedback_sensors=list(range(1, 17)),
                actuators=["top"],
                valve_lines=["l0", "l1", "l2", "l3"],
                calibration_hash="c",
                q_kind="constant",
            ),
            limits=Limits(
                max_instructions=256,
                max_message_bytes=1 << 20,
                queue_depth=4,
                max_window_s=60.0,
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
            unacked=[m.result_id for m in self.spool.values()],
            unacked_eval_ids=list(self.spool),
            baseline_id=self.baseline_id,
        )
