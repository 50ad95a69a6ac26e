"""msgpack bytes <-> protocol messages, with the checks in the order docs/protocol.md gives.

Decoding checks size, then msgpack, then the envelope (``v``, ``type``, ``id``), then the
fields through the direction's discriminated union; each failure is a ``ProtocolError``
with its own code. ``probe()`` round-trips sample messages once at start-up.
"""

from __future__ import annotations

from datetime import UTC, datetime
from typing import Any

import msgpack
from pydantic import BaseModel, TypeAdapter, ValidationError

from protocol.errors import ErrorCode, ProtocolError
from protocol.law import DEFAULT_MAX_INSTRUCTIONS, LawSpec
from protocol.messages import (
    PROTOCOL_VERSION,
    REPLY_ADAPTER,
    REPLY_TYPES,
    REQUEST_ADAPTER,
    REQUEST_TYPES,
    ArrayPayload,
    Evaluate,
    Reply,
    Request,
    ResultMessage,
)
from protocol.results import EvaluationResult, TimingStats

DEFAULT_MAX_MESSAGE_BYTES: int = 1 << 20


def _default(value: object) -> object:
    if isinstance(value, datetime):
        return value.isoformat()
    raise TypeError(f"{type(value).__name__} is not msgpack-native")


def encode(message: BaseModel) -> bytes:
    """The message as one msgpack map (datetimes become ISO 8601 strings)."""
    return encode_map(message.model_dump(mode="python"))


def encode_accepted(
    request_id: int | str | None, eval_id: str, queue_position: int, *, spooled: bool = False
) -> bytes:
    """``encode(Accepted(...))`` byte for byte, without building the model (the accept round trip's reply).

    The caller passes values that already passed validation (the request's id and eval_id).
    """
    return encode_map(
        {
            "v": PROTOCOL_VERSION,
            "id": request_id,
            "type": "accepted",
            "eval_id": eval_id,
            "queue_position": queue_position,
            "spooled": spooled,
        }
    )


def encode_fields(message: BaseModel) -> bytes:
    """``encode(message)`` byte for byte for a message whose fields are msgpack-native or LawSpec.

    Reads the fields in declaration order instead of ``model_dump`` (a third less on cold
    caches, where a client's ``evaluate`` is encoded); for ``Evaluate`` and flat requests.
    """
    data: dict[str, Any] = {}
    for name in type(message).model_fields:
        value = getattr(message, name)
        if isinstance(value, LawSpec):
            value = {field: getattr(value, field) for field in LawSpec.model_fields}
        data[name] = value
    return encode_map(data)


def encode_map(data: dict[str, Any]) -> bytes:
    """A plain map as msgpack (used for hand-built and deliberately bad messages too)."""
    packed: bytes = msgpack.packb(data, use_bin_type=True, default=_default)
    return packed


MAX_MAP_LEN: int = 64
"""No map in a request has more keys than this (a request has at most 8 fields, a law 5)."""

MIN_MAX_ARRAY_LEN: int = 1024
"""Arrays in a request hold at most max(this, max_instructions) elements (``forget.eval_ids`` 1024)."""


class _NonStringKeyError(Exception):
    """A map key that is not a str (bin, int, ...), found while unpacking."""


def _string_keys(obj: dict[Any, Any]) -> dict[str, Any]:
    for key in obj:
        if type(key) is not str:
            kind = "bin" if isinstance(key, bytes) else type(key).__name__
            raise _NonStringKeyError(f"map keys must be strings; found the {kind} key {key!r:.40}")
    return obj


def _unpack(data: bytes, max_bytes: int, max_array_len: int, max_map_len: int) -> dict[str, Any]:
    """Size, then msgpack with string keys only; arrays and maps beyond the limits stop unpacking at once."""
    if len(data) > max_bytes:
        raise ProtocolError(
            ErrorCode.MESSAGE_TOO_LARGE,
            f"message of {len(data)} bytes exceeds max_message_bytes = {max_bytes}",
        )
    try:
        obj = msgpack.unpackb(
            data,
            raw=False,
            strict_map_key=False,
            use_list=True,
            object_hook=_string_keys,
            max_array_len=max_array_len,
            max_map_len=max_map_len,
        )
    except _NonStringKeyError as exc:
        raise ProtocolError(ErrorCode.BAD_ENCODING, str(exc)) from None
    except ValueError as exc:
        text = str(exc)
        if text.endswith(f"exceeds max_array_len({max_array_len})"):
            raise ProtocolError(
                ErrorCode.MESSAGE_TOO_LARGE,
                f"an array of {text.split()[0]} elements exceeds the longest a request may hold "
                f"({max_array_len}: instructions up to max_instructions, forget.eval_ids up to 1024)",
            ) from None
        if text.endswith(f"exceeds max_map_len({max_map_len})"):
            raise ProtocolError(
                ErrorCode.MESSAGE_TOO_LARGE,
                f"a map of {text.split()[0]} keys exceeds the most a request may hold ({max_map_len})",
            ) from None
        raise ProtocolError(ErrorCode.BAD_ENCODING, f"not a msgpack message ({text[:80]})") from None
    except Exception as exc:  # msgpack raises several unrelated types on garbage
        raise ProtocolError(ErrorCode.BAD_ENCODING, f"not a msgpack message ({type(exc).__name__})") from None
    if not isinstance(obj, dict):
        raise ProtocolError(ErrorCode.BAD_ENCODING, f"a message is a msgpack map, got {type(obj).__name__}")
    return obj


def _envelope(obj: dict[str, Any], known: frozenset[str], direction: str) -> int | str | None:
    request_id = obj.get("id")
    if not (
        request_id is None or type(request_id) is int or (type(request_id) is str and len(request_id) <= 64)
    ):
        raise ProtocolError(
            ErrorCode.BAD_ENVELOPE,
            f"id must be nil, an integer or a string of at most 64 characters, got {_kind(request_id)}",
        )
    if "v" not in obj:
        raise ProtocolError(
            ErrorCode.BAD_ENVELOPE,
            f"v (the protocol version, the integer {PROTOCOL_VERSION}) is missing",
            request_id,
        )
    version = obj["v"]
    if type(version) is not int:
        raise ProtocolError(
            ErrorCode.BAD_ENVELOPE,
            f"v must be the protocol version, the integer {PROTOCOL_VERSION}; got {_kind(version)}",
            request_id,
        )
    if version != PROTOCOL_VERSION:
        raise ProtocolError(
            ErrorCode.UNSUPPORTED_VERSION,
            f"protocol version {version} is not supported; this loop speaks v = {PROTOCOL_VERSION}",
            request_id,
        )
    if "type" not in obj:
        raise ProtocolError(ErrorCode.BAD_ENVELOPE, "type (a string) is missing", request_id)
    kind = obj["type"]
    if type(kind) is not str:
        raise ProtocolError(ErrorCode.BAD_ENVELOPE, f"type must be a string, got {_kind(kind)}", request_id)
    if kind not in known:
        raise ProtocolError(
            ErrorCode.UNKNOWN_TYPE,
            f"unknown {direction} type {kind[:40]!r}; expected one of {', '.join(sorted(known))}",
            request_id,
        )
    return request_id


def _kind(value: object) -> str:
    """A wire value's msgpack type for a message: bin, str of 70 characters, bool, float, ..."""
    if isinstance(value, bytes):
        return "bin"
    if isinstance(value, str):
        return f"a string of {len(value)} characters"
    if value is None:
        return "nil"
    return {"list": "an array", "dict": "a map"}.get(type(value).__name__, type(value).__name__)


def describe_validation_error(exc: ValidationError, limit: int = 3) -> str:
    """Up to ``limit`` field errors as ``loc: message`` sentences (the union tag dropped)."""
    parts: list[str] = []
    for error in exc.errors(include_url=False, include_input=False)[:limit]:
        loc = [str(p) for p in error["loc"]]
        if loc and loc[0] in REQUEST_TYPES | REPLY_TYPES:
            loc = loc[1:]
        parts.append(f"{'.'.join(loc) or 'message'}: {error['msg']}")
    more = exc.error_count() - len(parts)
    return "; ".join(parts) + (f"; and {more} more" if more > 0 else "")


def decode_request(
    data: bytes,
    *,
    max_bytes: int = DEFAULT_MAX_MESSAGE_BYTES,
    max_instructions: int = DEFAULT_MAX_INSTRUCTIONS,
) -> Request:
    """Validate bytes from a client; laws longer than ``max_instructions`` are ``invalid_law``."""
    obj = _unpack(data, max_bytes, max(MIN_MAX_ARRAY_LEN, max_instructions), MAX_MAP_LEN)
    request_id = _envelope(obj, REQUEST_TYPES, "request")
    try:
        return REQUEST_ADAPTER.validate_python(obj, context={"max_instructions": max_instructions})
    except ValidationError as exc:
        code = ErrorCode.INVALID_MESSAGE
        if any(len(e["loc"]) > 1 and e["loc"][1] == "law" for e in exc.errors(include_url=False)):
            code = ErrorCode.INVALID_LAW
        raise ProtocolError(code, describe_validation_error(exc), request_id) from None


def decode_reply(data: bytes, *, max_bytes: int = 1 << 30) -> Reply:
    """Validate bytes from the loop."""
    obj = _unpack(data, max_bytes, max_bytes, max_bytes)
    request_id = _envelope(obj, REPLY_TYPES, "reply")
    try:
        return REPLY_ADAPTER.validate_python(obj)
    except ValidationError as exc:
        raise ProtocolError(ErrorCode.INVALID_MESSAGE, describe_validation_error(exc), request_id) from None


def _probe_messages() -> list[tuple[BaseModel, TypeAdapter[Any]]]:
    law = LawSpec(instructions=[(0, 0, 6, 1), (1, 2, 1, 1)], constants=[0.1], inputs=["s'4"], n_outputs=1)
    result = EvaluationResult(
        law_hash=law.content_hash(),
        j=0.5,
        mean_cp=-0.1,
        window_s=1.0,
        window_samples=2000,
        settle_s=0.5,
        rest_s=0.0,
        duty_cycle=[0.5] * 4,
        switch_count=[1] * 4,
        nan_holds=0,
        guard_deferrals=0,
        timing=TimingStats(clock="software", ticks=2000, missed_deadlines=0, late_samples=0),
        q_pa=137.8,
        calibration_hash="0" * 16,
        started_utc=datetime(2024, 1, 1, tzinfo=UTC),
        first_sample_index=0,
        software_version="probe",
        daq="sim",
    )
    cp = ArrayPayload(dtype="float32", shape=[2, 1], data=b"\x00\x00\x80?\x00\x00\x80\xbf")
    return [
        (Evaluate(id=7, eval_id="probe", law=law, settle_s=0.5, window_s=1.0), REQUEST_ADAPTER),
        (Evaluate(id="r", eval_id="probe", replay=b"\x00\x01\x00\x01"), REQUEST_ADAPTER),
        (
            ResultMessage(id=7, result_id="probe", eval_id="probe", result=result, unforced_cp=cp),
            REPLY_ADAPTER,
        ),
    ]


def probe() -> None:
    """Round-trip sample messages through msgpack; raise RuntimeError if any comes back different."""
    for message, adapter in _probe_messages():
        back = adapter.validate_python(msgpack.unpackb(encode(message), raw=False))
        if back != message:
            raise RuntimeError(
                f"codec probe failed: {type(message).__name__} did not round-trip through msgpack"
            )


__all__ = [
    "DEFAULT_MAX_MESSAGE_BYTES",
    "MAX_MAP_LEN",
    "MIN_MAX_ARRAY_LEN",
    "decode_reply",
    "decode_request",
    "describe_validation_error",
    "encode",
    "encode_accepted",
    "encode_fields",
    "encode_map",
    "probe",
]
