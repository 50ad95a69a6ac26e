"""The accept path's encoders give ``codec.encode``'s bytes exactly (the wire format does not change)."""

from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st

from protocol import codec
from protocol.law import LawSpec
from protocol.messages import Accepted, Evaluate
from tests.law_strategies import law_specs
from tests.unit.protocol.test_messages import REQUESTS

IDS = st.one_of(st.none(), st.integers(-(2**63), 2**64 - 1), st.text(max_size=64))
NAMES = st.from_regex(r"\A[A-Za-z0-9_.:@+-]{1,64}\Z")
LAWS = law_specs(
    st.lists(st.sampled_from(["s'1", "s'4", "h7", "sbar2"]), min_size=1, max_size=4),
    st.floats(-1e6, 1e6, allow_nan=False),
    max_constants=4,
    max_rows=40,
)


def test___every_request_type___encodes_by_fields_to_the_same_bytes() -> None:
    for message in REQUESTS:
        assert codec.encode_fields(message) == codec.encode(message), message.type  # type: ignore[attr-defined]


@settings(max_examples=150, deadline=None)
@given(
    request_id=IDS,
    eval_id=NAMES,
    law=LAWS,
    settle_s=st.one_of(st.none(), st.floats(0, 3600)),
    window_s=st.one_of(st.none(), st.floats(1e-3, 86_400)),
    record_trace=st.booleans(),
)
def test___any_evaluate___encodes_by_fields_to_the_same_bytes(
    request_id: int | str | None,
    eval_id: str,
    law: LawSpec,
    settle_s: float | None,
    window_s: float | None,
    record_trace: bool,
) -> None:
    message = Evaluate(
        id=request_id,
        eval_id=eval_id,
        law=law,
        settle_s=settle_s,
        window_s=window_s,
        record_trace=record_trace,
    )
    assert codec.encode_fields(message) == codec.encode(message)
    assert codec.decode_request(codec.encode_fields(message)) == message


@settings(max_examples=150, deadline=None)
@given(request_id=IDS, eval_id=NAMES, position=st.integers(0, 64), spooled=st.booleans())
def test___any_accepted___encodes_without_the_model_to_the_same_bytes(
    request_id: int | str | None, eval_id: str, position: int, spooled: bool
) -> None:
    reply = Accepted(id=request_id, eval_id=eval_id, queue_position=position, spooled=spooled)
    fast = codec.encode_accepted(request_id, eval_id, position, spooled=spooled)
    assert fast == codec.encode(reply)
    assert codec.decode_reply(fast) == reply
