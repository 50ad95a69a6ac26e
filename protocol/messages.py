"""Every message of the loop protocol as a pydantic model; docs/protocol.md is the prose.

A message is a msgpack map ``{v, type, id, ...}``: ``v`` the protocol version, ``type``
the discriminator, ``id`` the sender's request id (replies echo it). Requests go client to
loop, replies loop to client; the two directions are separate discriminated unions, so
``status`` and ``heartbeat`` exist as both a request and a reply. Fields are msgpack-native:
nil, bool, int, float, str, bin, array, map (datetimes travel as ISO 8601 strings).
"""

from __future__ import annotations

import math
from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, TypeAdapter, model_validator

from protocol.errors import ErrorCode
from protocol.law import LawSpec
from protocol.results import EvaluationResult, TimingStats

PROTOCOL_VERSION: int = 1
"""The ``v`` of every message; the loop refuses any other with ``unsupported_version``."""

RequestId = int | Annotated[str, Field(max_length=64)] | None
Name = Annotated[str, Field(min_length=1, max_length=64, pattern=r"^[A-Za-z0-9_.:@+-]+$")]
Seconds = Annotated[float, Field(gt=0, le=86_400, allow_inf_nan=False)]


class _Message(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    v: int = PROTOCOL_VERSION
    id: RequestId = None


class _Request(_Message):
    """A request: every field exactly its msgpack type (no bin for str, no bool or str for numbers)."""

    model_config = ConfigDict(extra="forbid", frozen=True, strict=True)


# --------------------------------------------------------------------------- requests


class Hello(_Request):
    """Take the lease (or take it back after a reconnect); the reply is ``welcome``."""

    type: Literal["hello"] = "hello"
    client_id: Name
    client_version: str = Field(default="", max_length=64)


class Evaluate(_Request):
    """Queue one evaluation of a law, or of a recorded command sequence (``replay``)."""

    type: Literal["evaluate"] = "evaluate"
    eval_id: Name
    law: LawSpec | None = None
    replay: bytes | None = Field(default=None, description="N x 4 uint8 (0/1) commands, row-major, cycled")
    settle_s: Annotated[float, Field(ge=0, le=3600, allow_inf_nan=False)] | None = None
    window_s: Seconds | None = None
    record_trace: bool = False

    @model_validator(mode="after")
    def _law_or_replay(self) -> Evaluate:
        if (self.law is None) == (self.replay is None):
            raise ValueError("give exactly one of law (a LawSpec map) or replay (N x 4 bytes)")
        return self


class Baseline(_Request):
    """Queue a baseline: the evaluation timeline with valves OFF throughout."""

    type: Literal["baseline"] = "baseline"
    eval_id: Name
    settle_s: Annotated[float, Field(ge=0, le=3600, allow_inf_nan=False)] | None = None
    window_s: Seconds | None = None
    trace_s: Annotated[float, Field(ge=0, le=60, allow_inf_nan=False)] | None = Field(
        default=None, description="seconds of unforced Cp returned inline; nil: 1 s (at most the window)"
    )
    record_trace: bool = False


class StatusRequest(_Request):
    """Ask for the loop's state; anyone may ask, no lease needed."""

    type: Literal["status"] = "status"


class Abort(_Request):
    """Drop one queued or running evaluation (``eval_id``) or all of them (``eval_id`` nil)."""

    type: Literal["abort"] = "abort"
    eval_id: Name | None = None


class Ack(_Request):
    """The client has stored result ``result_id``: the loop deletes it from its spool."""

    type: Literal["ack"] = "ack"
    result_id: Name


class HeartbeatRequest(_Request):
    """Keeps the lease alive; ``session`` (from ``welcome``) lets a second socket of the holder send it."""

    type: Literal["heartbeat"] = "heartbeat"
    session: str | None = Field(default=None, max_length=64)


class Reset(_Request):
    """Leave FAULT for IDLE once the cause is fixed."""

    type: Literal["reset"] = "reset"


class Forget(_Request):
    """The client no longer wants these results (resume, campaign end): the loop drops them from its spool."""

    type: Literal["forget"] = "forget"
    eval_ids: list[Name] = Field(min_length=1, max_length=1024)


class Bye(_Request):
    """Give up the lease: the running evaluation finishes (its result is kept), the queue is dropped."""

    type: Literal["bye"] = "bye"


class TraceRequest(_Request):
    """Ask for ``max_bytes`` of result ``result_id``'s HDF5 trace from byte ``offset``; anyone may ask."""

    type: Literal["trace"] = "trace"
    result_id: Name
    offset: Annotated[int, Field(ge=0)] = 0
    max_bytes: Annotated[int, Field(ge=1, le=1 << 28)] = 1 << 19


Request = Annotated[
    Hello
    | Evaluate
    | Baseline
    | StatusRequest
    | Abort
    | Ack
    | Forget
    | HeartbeatRequest
    | Reset
    | Bye
    | TraceRequest,
    Field(discriminator="type"),
]
REQUEST_ADAPTER: TypeAdapter[Request] = TypeAdapter(Request)
REQUEST_TYPES: frozenset[str] = frozenset(
    (
        "hello",
        "evaluate",
        "baseline",
        "status",
        "abort",
        "ack",
        "forget",
        "heartbeat",
        "reset",
        "bye",
        "trace",
    )
)


# --------------------------------------------------------------------------- replies


class AuxiliaryDescription(BaseModel):
    """An auxiliary analog channel the loop records with traces."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    name: str
    role: str
    unit: str


class RigDescription(BaseModel):
    """What the loop reads and drives, as a client needs it to build laws and read results."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    name: str
    daq: str = Field(description="sim or nidaqmx")
    sample_rate_hz: int
    n_sensors: int
    feedback_sensors: list[int] = Field(description="1-based taps a law may read")
    actuators: list[str]
    valve_lines: list[str]
    auxiliary: list[AuxiliaryDescription] = Field(default_factory=list)
    calibration_hash: str
    q_kind: str
    q_pa: float | None = None


class Limits(BaseModel):
    """The loop's bounds on what a client may ask."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    max_instructions: int
    max_message_bytes: int
    queue_depth: int
    max_window_s: float
    min_baseline_window_s: float
    max_replay_ticks: int
    operators: list[str]


class Welcome(_Message):
    """Reply to ``hello``: the lease is yours; rig, limits, timing and what is still pending."""

    type: Literal["welcome"] = "welcome"
    session: str
    loop_id: str
    software_version: str
    protocol_version: int = PROTOCOL_VERSION
    state: str
    rig: RigDescription
    limits: Limits
    clock: Literal["hardware", "software", "unpaced"]
    realtime_granted: bool
    realtime_missing: list[str] = Field(default_factory=list)
    rest_s: float
    default_settle_s: float
    default_window_s: float
    heartbeat_interval_s: float
    lease_timeout_s: float
    running: str | None = None
    queued: list[str] = Field(default_factory=list)
    unacked: list[str] = Field(default_factory=list)
    unacked_eval_ids: list[str] = Field(
        default_factory=list, description="the eval_id of each unacked result, in the order of unacked"
    )
    baseline_id: str | None = None


class Accepted(_Message):
    """Reply to ``evaluate``/``baseline``: queued; ``queue_position`` evaluations run before it."""

    type: Literal["accepted"] = "accepted"
    eval_id: str
    queue_position: int = Field(ge=0)
    spooled: bool = Field(
        default=False,
        description="the eval_id's result is already spooled: it is re-sent at once, not run again",
    )


class Rejected(_Message):
    """A well-formed request the loop turned down (or a queued evaluation it dropped)."""

    type: Literal["rejected"] = "rejected"
    code: ErrorCode
    message: str
    eval_id: str | None = None


class ArrayPayload(BaseModel):
    """A little-endian C-order array: ``dtype`` float32 or uint8, ``shape``, raw ``data`` bytes."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    dtype: Literal["float32", "uint8"]
    shape: list[Annotated[int, Field(ge=0)]]
    data: bytes

    @model_validator(mode="after")
    def _size_matches(self) -> ArrayPayload:
        itemsize = 4 if self.dtype == "float32" else 1
        expected = math.prod(self.shape) * itemsize
        if len(self.data) != expected:
            raise ValueError(
                f"data has {len(self.data)} bytes; shape {self.shape} of {self.dtype} needs {expected}"
            )
        return self


class ResultMessage(_Message):
    """One finished evaluation; re-sent until the client acks ``result_id``."""

    type: Literal["result"] = "result"
    result_id: str
    eval_id: str
    result: EvaluationResult
    unforced_cp: ArrayPayload | None = Field(
        default=None, description="baselines: 16 x N Cp of the window start"
    )


class Status(_Message):
    """Reply to ``status``: the state machine, the lease, the queue and the counters."""

    type: Literal["status"] = "status"
    state: str
    phase: str | None = None
    lease_holder: str | None = None
    running: str | None = None
    queued: list[str] = Field(default_factory=list)
    unacked: list[str] = Field(default_factory=list)
    unacked_eval_ids: list[str] = Field(
        default_factory=list, description="the eval_id of each unacked result, in the order of unacked"
    )
    baseline_id: str | None = None
    ticks: int = 0
    missed_deadlines: int = 0
    late_samples: int = 0
    clock: str = "software"
    realtime_granted: bool = False
    fault_reason: str | None = None
    uptime_s: float = 0.0
    run_timing: TimingStats | None = Field(default=None, description="every tick since start, all states")
    window_timing: TimingStats | None = Field(
        default=None, description="the ticks of every window since start"
    )
    last_window_timing: TimingStats | None = Field(
        default=None, description="the timing of the last finished window (its result's timing)"
    )
    last_window_eval_id: str | None = Field(default=None, description="whose window that was")
    baseline_age_s: float | None = Field(
        default=None, description="seconds since the current baseline's result was made; nil without one"
    )
    chore_max_us: float = Field(
        default=0.0, description="longest between-evaluation chore (result, spool, trace)"
    )
    tick_thread_longest_op_us: float = Field(
        default=0.0, description="longest operation of the loop's tick thread other than the tick itself"
    )
    tick_thread_op_max_us: dict[str, float] = Field(
        default_factory=dict, description="that maximum by kind of operation (frame, state, phase, ...)"
    )
    tick_thread_longest_op_cpu_us: float = Field(
        default=0.0, description="the most CPU time (the tick thread's own) any such operation took"
    )
    tick_thread_ops: int = Field(default=0, description="operations of the tick thread other than the tick")
    tick_thread_ops_over_100us: int = Field(default=0, description="those that took longer than 100 us")
    messages_handled: int = 0
    handle_p99_us: float = 0.0
    handle_max_us: float = 0.0
    handle_p50_us_by_type: dict[str, float] = Field(default_factory=dict)
    handle_p99_us_by_type: dict[str, float] = Field(default_factory=dict)
    handle_count_by_type: dict[str, int] = Field(default_factory=dict)
    dropped_sends: int = 0


class Error(_Message):
    """A message the loop could not understand (bytes, envelope, version, type, fields, size)."""

    type: Literal["error"] = "error"
    code: ErrorCode
    message: str


class HeartbeatReply(_Message):
    """The loop is alive: the reply to a ``heartbeat`` (``solicited``) and, unsolicited, every interval."""

    type: Literal["heartbeat"] = "heartbeat"
    state: str
    unacked: int = 0
    solicited: bool = Field(
        default=False, description="true in the reply to a heartbeat request, false when sent unasked"
    )


class Ok(_Message):
    """Reply to ``ack``, ``abort``, ``reset`` and ``bye``: done; ``aborted`` lists dropped eval ids."""

    type: Literal["ok"] = "ok"
    aborted: list[str] = Field(default_factory=list)
    forgotten: list[str] = Field(default_factory=list, description="eval ids a ``forget`` dropped")
    detail: str = ""


class TraceChunk(_Message):
    """Reply to ``trace``: ``data`` is the trace file's bytes from ``offset`` (empty at or past its end)."""

    type: Literal["trace_chunk"] = "trace_chunk"
    result_id: str
    offset: int
    data: bytes
    total_bytes: int = Field(description="the whole file's length")
    crc32: int = Field(description="zlib.crc32 of the whole file, to check the assembled copy")


Reply = Annotated[
    Welcome | Accepted | Rejected | ResultMessage | Status | Error | HeartbeatReply | Ok | TraceChunk,
    Field(discriminator="type"),
]
REPLY_ADAPTER: TypeAdapter[Reply] = TypeAdapter(Reply)
REPLY_TYPES: frozenset[str] = frozenset(
    ("welcome", "accepted", "rejected", "result", "status", "error", "heartbeat", "ok", "trace_chunk")
)

Message = Request | Reply


def replay_ticks(commands: bytes) -> int:
    """Rows of an N x 4 replay sequence; raise ValueError unless it is 0/1 bytes in whole rows."""
    if len(commands) == 0 or len(commands) % 4:
        raise ValueError(
            f"replay has {len(commands)} bytes; give N x 4 (one byte per valve line per tick), N >= 1"
        )
    if commands.translate(None, b"\x00\x01"):
        raise ValueError("replay bytes must each be 0 (OFF) or 1 (ON)")
    return len(commands) // 4


__all__ = [
    "PROTOCOL_VERSION",
    "REPLY_ADAPTER",
    "REPLY_TYPES",
    "REQUEST_ADAPTER",
    "REQUEST_TYPES",
    "Abort",
    "Accepted",
    "Ack",
    "ArrayPayload",
    "AuxiliaryDescription",
    "Baseline",
    "Bye",
    "Error",
    "Evaluate",
    "Forget",
    "HeartbeatReply",
    "HeartbeatRequest",
    "Hello",
    "Limits",
    "Message",
    "Ok",
    "Rejected",
    "Reply",
    "Request",
    "Reset",
    "ResultMessage",
    "RigDescription",
    "Status",
    "Welcome",
    "replay_ticks",
]
