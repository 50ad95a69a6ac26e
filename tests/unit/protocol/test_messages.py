"""Messages and codec: every type round-trips; every kind of bad input gets its own error code."""

from __future__ import annotations

import re
from datetime import UTC, datetime

import msgpack
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pydantic import ValidationError

from protocol import codec
from protocol.errors import ErrorCode, ProtocolError
from protocol.law import LawSpec
from protocol.messages import (
    PROTOCOL_VERSION,
    REPLY_ADAPTER,
    REPLY_TYPES,
    REQUEST_ADAPTER,
    REQUEST_TYPES,
    Abort,
    Accepted,
    Ack,
    ArrayPayload,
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
    Reset,
    ResultMessage,
    RigDescription,
    Status,
    StatusRequest,
    TraceChunk,
    TraceRequest,
    Welcome,
    replay_ticks,
)
from protocol.results import EvaluationResult, TimingStats

FEEDBACK = LawSpec(
    instructions=[(3, 3, 6, 12), (12, 12, 6, 12), (12, 13, 1, 12)],
    constants=[0.1],
    inputs=[f"s'{i}" for i in range(1, 13)],
)


def _result() -> EvaluationResult:
    return EvaluationResult(
        law_hash=FEEDBACK.content_hash(),
        j=0.7,
        mean_cp=-0.14,
        mean_cp_per_tap=[-0.14] * 16,
        baseline_mean_cp=-0.2,
        baseline_id="b",
        window_s=1.0,
        window_samples=2000,
        settle_s=0.2,
        rest_s=0.0,
        duty_cycle=[0.3] * 4,
        switch_count=[10] * 4,
        nan_holds=0,
        guard_deferrals=2,
        timing=TimingStats(
            clock="software", ticks=2000, lateness_p50_us=1.0, missed_deadlines=0, late_samples=0
        ),
        q_pa=137.8,
        calibration_hash="c" * 16,
        started_utc=datetime(2025, 5, 1, 12, tzinfo=UTC),
        first_sample_index=42,
        software_version="1",
        daq="sim",
        diagnostics={"c_mu": 0.01},
    )


REQUESTS = [
    Hello(id=1, client_id="learner-1", client_version="0.1"),
    Evaluate(id=2, eval_id="e1", law=FEEDBACK, settle_s=0.5, window_s=10.0, record_trace=True),
    Evaluate(id="r3", eval_id="e2", replay=b"\x01\x01\x01\x01\x00\x00\x00\x00"),
    Baseline(id=4, eval_id="b1", window_s=10.0, trace_s=1.0),
    StatusRequest(id=5),
    Abort(id=6, eval_id=None),
    Ack(id=7, result_id="abc"),
    Forget(id=12, eval_ids=["e1", "e2"]),
    HeartbeatRequest(id=8, session="s"),
    Reset(id=9),
    Bye(id=10),
    TraceRequest(id=13, result_id="r1", offset=1024, max_bytes=4096),
]

REPLIES = [
    Welcome(
        id=1,
        session="s",
        loop_id="l",
        software_version="1",
        state="IDLE",
        rig=RigDescription(
            name="r",
            daq="sim",
            sample_rate_hz=2000,
            n_sensors=16,
            feedback_sensors=[1, 2],
            actuators=["top"],
            valve_lines=["Dev1/port0/line0"],
            calibration_hash="c",
            q_kind="constant",
            q_pa=137.8,
        ),
        limits=Limits(
            max_instructions=256,
            max_message_bytes=1 << 20,
            queue_depth=4,
            max_window_s=600.0,
            min_baseline_window_s=10.0,
            max_replay_ticks=1000,
            operators=["+"],
        ),
        clock="software",
        realtime_granted=False,
        rest_s=1.0,
        default_settle_s=0.5,
        default_window_s=10.0,
        heartbeat_interval_s=0.5,
        lease_timeout_s=5.0,
        unacked=["a"],
        unacked_eval_ids=["e0"],
    ),
    Accepted(id=2, eval_id="e1", queue_position=1),
    Accepted(id=2, eval_id="e0", queue_position=0, spooled=True),
    Rejected(id=3, code=ErrorCode.QUEUE_FULL, message="full", eval_id="e3"),
    ResultMessage(
        id=2,
        result_id="r1",
        eval_id="e1",
        result=_result(),
        unforced_cp=ArrayPayload(dtype="float32", shape=[16, 2], data=bytes(16 * 2 * 4)),
    ),
    Status(id=5, state="IDLE", queued=["e2"], run_timing=TimingStats(clock="unpaced", ticks=5)),
    Error(id=None, code=ErrorCode.BAD_ENCODING, message="x"),
    HeartbeatReply(state="IDLE", unacked=2),
    Ok(id=6, aborted=["e1"]),
    Ok(id=7, forgotten=["e0"]),
    TraceChunk(id=13, result_id="r1", offset=1024, data=b"\x89HDF", total_bytes=1028, crc32=123),
]


def test___every_type___is_listed_once_per_direction() -> None:
    assert {getattr(m, "type") for m in REQUESTS} == REQUEST_TYPES  # noqa: B009
    assert {getattr(m, "type") for m in REPLIES} == REPLY_TYPES  # noqa: B009


@pytest.mark.parametrize("message", REQUESTS, ids=lambda m: m.type)
def test___request___round_trips_through_msgpack(message: object) -> None:
    data = codec.encode(message)  # type: ignore[arg-type]
    assert isinstance(msgpack.unpackb(data), dict)
    assert codec.decode_request(data) == message


@pytest.mark.parametrize("message", REPLIES, ids=lambda m: m.type)
def test___reply___round_trips_through_msgpack(message: object) -> None:
    assert codec.decode_reply(codec.encode(message)) == message  # type: ignore[arg-type]


def test___probe___passes() -> None:
    codec.probe()


def test___encoded_message___carries_version_type_and_id() -> None:
    raw = msgpack.unpackb(codec.encode(Ack(id=17, result_id="x")))
    assert raw["v"] == PROTOCOL_VERSION and raw["type"] == "ack" and raw["id"] == 17


def _code(data: bytes, **kwargs: int) -> ProtocolError:
    with pytest.raises(ProtocolError) as info:
        codec.decode_request(data, **kwargs)
    return info.value


@pytest.mark.parametrize("data", [b"", b"\xc1", b"garbage bytes", b"\x92\x01\x02", msgpack.packb([1, 2])])
def test___garbage___is_bad_encoding(data: bytes) -> None:
    assert _code(data).code is ErrorCode.BAD_ENCODING


def test___map_with_non_string_keys___is_bad_encoding() -> None:
    assert _code(msgpack.packb({1: 2})).code is ErrorCode.BAD_ENCODING


@pytest.mark.parametrize(
    ("fields", "code"),
    [
        ({"type": "status", "id": 1}, ErrorCode.BAD_ENVELOPE),
        ({"v": True, "type": "status", "id": 1}, ErrorCode.BAD_ENVELOPE),
        ({"v": 1, "type": "status", "id": [1]}, ErrorCode.BAD_ENVELOPE),
        ({"v": 1, "id": 1}, ErrorCode.BAD_ENVELOPE),
        ({"v": 2, "type": "status", "id": 1}, ErrorCode.UNSUPPORTED_VERSION),
        ({"v": 1, "type": "launch", "id": 1}, ErrorCode.UNKNOWN_TYPE),
        ({"v": 1, "type": "welcome", "id": 1}, ErrorCode.UNKNOWN_TYPE),
        ({"v": 1, "type": "status", "id": 1, "extra": 0}, ErrorCode.INVALID_MESSAGE),
        ({"v": 1, "type": "hello", "id": 1}, ErrorCode.INVALID_MESSAGE),
        ({"v": 1, "type": "evaluate", "id": 1, "eval_id": "e"}, ErrorCode.INVALID_MESSAGE),
        (
            {"v": 1, "type": "evaluate", "id": 1, "eval_id": "e", "replay": b"\x00" * 4, "window_s": -1},
            ErrorCode.INVALID_MESSAGE,
        ),
    ],
)
def test___bad_envelope_or_fields___get_their_code(fields: dict[str, object], code: ErrorCode) -> None:
    assert _code(codec.encode_map(fields)).code is code


def test___wrong_version___echoes_the_request_id_and_names_the_version() -> None:
    error = _code(codec.encode_map({"v": 9, "type": "status", "id": "q7"}))
    assert error.request_id == "q7"
    assert "v = 1" in error.message


def test___oversized_message___is_refused_before_decoding() -> None:
    data = codec.encode(Evaluate(id=1, eval_id="e", replay=b"\x00" * 40_000))
    assert _code(data, max_bytes=10_000).code is ErrorCode.MESSAGE_TOO_LARGE


@pytest.mark.parametrize(
    ("law", "fragment"),
    [
        ({"instructions": [[0, 0, 0, 9]], "inputs": ["h1"]}, "destination 9 is out of range"),
        ({"instructions": [[0, 0, 0, 2]], "inputs": ["h1"], "constants": [0.5]}, "constant register"),
        ({"instructions": [[0, 0, 0, 1]], "inputs": ["h1"], "operators": ["pow"]}, "not an operator"),
        ({"instructions": [[0, 0, 0, 1]], "inputs": ["s'99"]}, "unknown input"),
    ],
)
def test___invalid_law___is_invalid_law_with_the_reason(law: dict[str, object], fragment: str) -> None:
    error = _code(codec.encode_map({"v": 1, "type": "evaluate", "id": 3, "eval_id": "e", "law": law}))
    assert error.code is ErrorCode.INVALID_LAW
    assert fragment in error.message
    assert error.request_id == 3


def test___law_longer_than_the_loop_allows___is_invalid_law() -> None:
    law = LawSpec(instructions=[(0, 0, 0, 1)] * 20, inputs=["h1"])
    data = codec.encode(Evaluate(id=1, eval_id="e", law=law))
    decoded = codec.decode_request(data, max_instructions=20)
    assert isinstance(decoded, Evaluate) and decoded.law == law
    error = _code(data, max_instructions=19)
    assert error.code is ErrorCode.INVALID_LAW and "maximum of 19" in error.message


def test___evaluate_with_both_law_and_replay___is_refused() -> None:
    with pytest.raises(ValidationError, match="exactly one"):
        Evaluate(eval_id="e", law=FEEDBACK, replay=b"\x00" * 4)


@pytest.mark.parametrize(
    ("data", "fragment"), [(b"", "N >= 1"), (b"\x00" * 5, "N x 4"), (b"\x00\x01\x02\x00", "0 (OFF) or 1")]
)
def test___bad_replay_bytes___are_refused(data: bytes, fragment: str) -> None:
    with pytest.raises(ValueError, match=re.escape(fragment)):
        replay_ticks(data)


def test___replay_ticks___counts_rows() -> None:
    assert replay_ticks(b"\x01\x00\x00\x01" * 3) == 3


def test___array_payload_of_the_wrong_size___is_refused() -> None:
    with pytest.raises(ValidationError, match="needs 8"):
        ArrayPayload(dtype="float32", shape=[2, 1], data=b"\x00" * 4)


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=200))
def test___any_bytes___decode_or_raise_protocol_error(data: bytes) -> None:
    try:
        message = codec.decode_request(data)
    except ProtocolError as exc:
        assert isinstance(exc.code, ErrorCode)
    else:
        assert message.type in REQUEST_TYPES


@settings(max_examples=100, deadline=None)
@given(
    st.dictionaries(
        st.sampled_from(
            ["v", "type", "id", "eval_id", "law", "replay", "window_s", "client_id", "result_id"]
        ),
        st.one_of(st.none(), st.integers(-3, 3), st.text(max_size=5), st.binary(max_size=8), st.floats()),
    )
)
def test___any_map___decodes_or_raises_protocol_error(fields: dict[str, object]) -> None:
    try:
        codec.decode_request(codec.encode_map(fields))
    except ProtocolError as exc:
        assert exc.code is not ErrorCode.INTERNAL


def test___adapters___are_discriminated_unions() -> None:
    assert REQUEST_ADAPTER.validate_python({"v": 1, "type": "bye"}) == Bye()
    assert REPLY_ADAPTER.validate_python({"v": 1, "type": "ok"}) == Ok()
