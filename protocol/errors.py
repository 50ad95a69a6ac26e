"""Error codes of the loop protocol, and the exception the codec raises.

Codes are stable lower-case strings: clients switch on them, people read them. Each
`rejected` or `error` reply carries one code and a sentence saying what to change.
"""

from __future__ import annotations

from enum import StrEnum


class ErrorCode(StrEnum):
    """Why a message was refused (``error``) or a request turned down (``rejected``)."""

    BAD_ENCODING = "bad_encoding"
    """The bytes are not one msgpack map."""
    BAD_ENVELOPE = "bad_envelope"
    """The map lacks a valid ``v``, ``type`` or ``id``."""
    UNSUPPORTED_VERSION = "unsupported_version"
    """``v`` is not the protocol version the loop speaks."""
    UNKNOWN_TYPE = "unknown_type"
    """``type`` names no request."""
    MESSAGE_TOO_LARGE = "message_too_large"
    """The message is longer than the loop's ``max_message_bytes``."""
    INVALID_MESSAGE = "invalid_message"
    """A field is missing, of the wrong type or out of its range."""
    INVALID_LAW = "invalid_law"
    """The law does not validate (register index, constant destination, operator, length)."""
    INVALID_REPLAY = "invalid_replay"
    """The replay command sequence is not N x 4 bytes of 0 and 1 within the loop's limit."""
    INPUT_UNAVAILABLE = "input_unavailable"
    """The law reads a signal this rig does not offer for feedback."""
    OUT_OF_RANGE = "out_of_range"
    """A duration is outside the loop's configured limits."""
    LEASE_HELD = "lease_held"
    """Another client holds the lease; wait for it to say ``bye`` or lapse."""
    NO_LEASE = "no_lease"
    """The request needs the lease: send ``hello`` first."""
    QUEUE_FULL = "queue_full"
    """``queue_depth`` evaluations are already waiting or running."""
    DUPLICATE_EVAL_ID = "duplicate_eval_id"
    """An evaluation with this ``eval_id`` is already queued or running."""
    ALREADY_DELIVERED = "already_delivered"
    """This ``eval_id``'s result was acknowledged in this loop's lifetime; use a new eval_id to run again."""
    NO_BASELINE = "no_baseline"
    """J needs a baseline: request a ``baseline`` first."""
    FAULT = "fault"
    """The loop is in FAULT (valves OFF); send ``reset`` after fixing the cause."""
    BAD_STATE = "bad_state"
    """The request does not apply in the loop's current state (e.g. ``reset`` outside FAULT)."""
    ABORTED = "aborted"
    """A queued evaluation was dropped by an ``abort``."""
    LEASE_LAPSED = "lease_lapsed"
    """A queued evaluation was dropped because the lease lapsed or the client said ``bye``."""
    NO_TRACE = "no_trace"
    """No trace of that result is in the loop's ``trace_dir`` (not recorded, or pruned)."""
    SHUTTING_DOWN = "shutting_down"
    """The loop is stopping and accepts no new work."""
    INTERNAL = "internal"
    """The loop failed handling the message; it carries on, the message had no effect."""


class ProtocolError(Exception):
    """A message that cannot be accepted: carries the code, a sentence and the request id if known."""

    def __init__(self, code: ErrorCode, message: str, request_id: int | str | None = None) -> None:
        super().__init__(f"{code.value}: {message}")
        self.code = code
        self.message = message
        self.request_id = request_id


__all__ = ["ErrorCode", "ProtocolError"]
