"""decode_request on arbitrary msgpack: never a crash, always a request or a coded ProtocolError."""

from __future__ import annotations

from typing import Any

import msgpack
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from protocol import codec
from protocol.errors import ErrorCode, ProtocolError
from protocol.messages import REQUEST_TYPES

MSGPACK_INTS = st.integers(min_value=-(2**63), max_value=2**64 - 1)
SCALARS = st.one_of(
    st.none(),
    st.booleans(),
    MSGPACK_INTS,
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=20),
    st.binary(max_size=20),
)
KEYS = st.one_of(
    st.sampled_from(["v", "type", "id", "eval_id", "law", "instructions", "inputs", "constants", "replay"]),
    st.text(max_size=8),
    st.binary(max_size=4),
    st.integers(min_value=-5, max_value=5),
)
VALUES = st.recursive(
    SCALARS,
    lambda children: st.one_of(st.lists(children, max_size=6), st.dictionaries(KEYS, children, max_size=6)),
    max_leaves=30,
)
FIELDS = st.dictionaries(KEYS, VALUES, max_size=8)
ENVELOPE = st.fixed_dictionaries(
    {"v": st.sampled_from([1, 1, 1, 2, True, 1.0, "1"]), "type": st.sampled_from(sorted(REQUEST_TYPES))},
    optional={
        "id": st.one_of(st.none(), MSGPACK_INTS, st.text(max_size=70), st.floats(), st.binary(max_size=3))
    },
)
LAWS = st.fixed_dictionaries(
    {
        "instructions": st.lists(
            st.lists(
                st.one_of(st.integers(-3, 12), st.floats(-1, 12), st.booleans()), min_size=3, max_size=5
            ),
            max_size=8,
        ),
        "inputs": st.lists(st.sampled_from(["h7", "s'4", "sbar1", "shat4_4", "q1", "s'17", ""]), max_size=4),
    },
    optional={
        "constants": st.lists(st.one_of(st.floats(), MSGPACK_INTS, st.text(max_size=3)), max_size=3),
        "n_outputs": st.one_of(st.sampled_from([1, 4, 2, 0]), st.floats(), st.booleans()),
        "operators": st.lists(st.sampled_from(["+", "-", "*", "/", "sin", "exp", ""]), max_size=4),
    },
)


def _outcome(data: bytes) -> ErrorCode | None:
    """None for a request, else the error's code; anything else escapes and fails the test."""
    try:
        codec.decode_request(data)
    except ProtocolError as exc:
        assert exc.message, exc
        assert exc.request_id is None or type(exc.request_id) in (int, str)
        return exc.code
    return None


def _pack(obj: Any) -> bytes:
    packed: bytes = msgpack.packb(obj, use_bin_type=True, strict_types=False)
    return packed


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.binary(max_size=200))
def test___arbitrary_bytes___a_request_or_a_coded_error(data: bytes) -> None:
    _outcome(data)


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(VALUES)
def test___arbitrary_msgpack_value___a_request_or_a_coded_error(value: Any) -> None:
    code = _outcome(_pack(value))
    if not isinstance(value, dict):
        assert code is ErrorCode.BAD_ENCODING


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(ENVELOPE, FIELDS)
def test___envelope_with_arbitrary_fields___a_request_or_a_coded_error(
    envelope: dict[str, Any], fields: dict[Any, Any]
) -> None:
    message = {**fields, **envelope}
    code = _outcome(_pack(message))
    if any(type(key) is not str for key in message):
        assert code is ErrorCode.BAD_ENCODING


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(LAWS, st.one_of(st.none(), MSGPACK_INTS, st.text(max_size=4)))
def test___arbitrary_law___accepted_or_invalid_law(law: dict[str, Any], request_id: Any) -> None:
    message = {"v": 1, "type": "evaluate", "id": request_id, "eval_id": "e", "law": law}
    code = _outcome(_pack(message))
    assert code in (None, ErrorCode.INVALID_LAW, ErrorCode.BAD_ENVELOPE)
    if code is ErrorCode.INVALID_LAW:
        with_error = codec.decode_request  # the same bytes give the same answer every time
        try:
            with_error(_pack(message))
        except ProtocolError as again:
            assert again.code is code and again.request_id == request_id


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    st.integers(min_value=1025, max_value=300_000), st.sampled_from(["instructions", "inputs", "constants"])
)
def test___any_array_beyond_the_limit___message_too_large_without_decoding(length: int, field: str) -> None:
    law: dict[str, Any] = {"instructions": [[0, 0, 0, 1]], "inputs": ["h7"]}
    law[field] = [0] * length
    data = _pack({"v": 1, "type": "evaluate", "id": 3, "eval_id": "e", "law": law})
    assert _outcome(data) is ErrorCode.MESSAGE_TOO_LARGE


def test___deeply_nested_arrays___bad_encoding_not_a_crash() -> None:
    depth = 100_000
    data = b"\x91" * depth + b"\x00"
    assert _outcome(data) is ErrorCode.BAD_ENCODING
    nested_maps = b"\x81\xa1k" * depth + b"\x00"
    assert _outcome(nested_maps) is ErrorCode.BAD_ENCODING
