"""The protocol as docs/protocol.md states it, through a client that knows only that document.

One unpaced simulated loop process serves every test of this module; each test takes the lease
with the same client_id (a hello from the holder's id takes it over) and gives it back.
"""

from __future__ import annotations

import functools
import random
from collections.abc import Iterator
from typing import Any

import msgpack
import pytest

from tests.protocol_client.client import ProtocolClient, duty_of, law, pack
from tests.system.loop_process import LoopProcess, loop_process

pytestmark = pytest.mark.system

CLIENT_ID = "protocol-client"
WINDOW_S = 0.3
HEARTBEAT_S = 0.2
PERIODIC = law([[0, 0, 0, 1]], ["h7"])
"""r1 = h7 + h7: ON two samples in six (docs/protocol.md, "Two examples")."""


@pytest.fixture(scope="module")
def loop(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LoopProcess]:
    tmp = tmp_path_factory.mktemp("protocol-client")
    settings = ["--unpaced", "--window-s", str(WINDOW_S), "--settle-s", "0.05"]
    settings += ["--min-baseline-window-s", str(WINDOW_S), "--heartbeat-interval-s", str(HEARTBEAT_S)]
    with loop_process(tmp, *settings) as process:
        yield process


@pytest.fixture
def client(loop: LoopProcess) -> Iterator[ProtocolClient]:
    with ProtocolClient(loop.endpoint, timeout_s=30.0) as c:
        welcome = c.hello(CLIENT_ID)
        assert welcome["type"] == "welcome", welcome
        for eval_id in welcome["unacked_eval_ids"]:
            c.ack(c.result(eval_id)["result_id"])
        yield c
        c.request("abort")
        for result_id in c.request("status")["unacked"]:
            c.ack(result_id)
        c.request("bye")


def _measured(client: ProtocolClient, eval_id: str, **fields: Any) -> dict[str, Any]:
    """Queue, wait for the result, ack it; return the result map."""
    accepted = client.evaluate(eval_id, **fields)
    assert accepted["type"] == "accepted", accepted
    message = client.result(eval_id)
    assert client.ack(message["result_id"])["type"] == "ok"
    result: dict[str, Any] = message["result"]
    return result


def _baseline(client: ProtocolClient, eval_id: str) -> dict[str, Any]:
    accepted = client.baseline(eval_id, window_s=WINDOW_S)
    assert accepted["type"] == "accepted" and accepted["eval_id"] == eval_id, accepted
    message = client.result(eval_id)
    assert message["result"]["kind"] == "baseline"
    assert client.ack(message["result_id"])["type"] == "ok"
    result: dict[str, Any] = message["result"]
    return result


def test___hello___welcome_says_rig_limits_and_timeline(client: ProtocolClient) -> None:
    welcome = client.hello(CLIENT_ID)
    assert welcome["v"] == 1 and welcome["protocol_version"] == 1
    assert welcome["clock"] == "unpaced"
    assert welcome["rig"]["sample_rate_hz"] == 2000 and welcome["rig"]["n_sensors"] == 16
    assert welcome["rig"]["actuators"] == ["top", "bottom", "left", "right"]
    assert welcome["limits"]["operators"] == ["+", "-", "*", "/", "sin", "cos", "tanh", "log10"]
    assert welcome["heartbeat_interval_s"] == HEARTBEAT_S
    assert welcome["default_window_s"] == WINDOW_S
    assert len(welcome["unacked"]) == len(welcome["unacked_eval_ids"])


def test___baseline_then_law_as_rows___results_follow_the_documented_semantics(
    client: ProtocolClient,
) -> None:
    baseline = _baseline(client, "pc-base-1")
    assert baseline["valid"], baseline["invalid_reasons"]
    assert baseline["duty_cycle"] == [0.0] * 4
    result = _measured(client, "pc-periodic-1", law=PERIODIC, record_trace=False)
    assert result["kind"] == "law"
    assert result["valid"], result["invalid_reasons"]
    assert result["window_samples"] == round(WINDOW_S * 2000)
    assert result["baseline_id"] is not None and result["j"] is not None
    assert duty_of(PERIODIC, 6) == pytest.approx(1 / 3)
    assert result["duty_cycle"] == pytest.approx([1 / 3] * 4, abs=0.01)
    status = client.request("status")
    assert status["type"] == "status" and "pc-periodic-1" not in status["queued"]
    assert status["unacked"] == []


def test___four_outputs___unary_reads_op1_and_each_line_follows_its_output(client: ProtocolClient) -> None:
    _baseline(client, "pc-base-4")
    spec = law(
        [
            [0, 5, 4, 1],  # r1 = sin(r0): op2 = 5 is ignored by a unary operator
            [0, 0, 1, 2],  # r2 = r0 - r0 = 0: never ON
            [5, 0, 1, 3],  # r3 = 0.5 - h7
            [0, 0, 0, 0],  # r0 = 2 h7: an input register, rewritten for the rest of this tick
            [0, 5, 1, 4],  # r4 = 2 h7 - 0.5
        ],
        ["h7"],
        constants=[0.5],
        n_outputs=4,
    )
    expected = [duty_of(spec, 6, e) for e in range(4)]
    assert expected == [pytest.approx(1 / 3), 0.0, pytest.approx(2 / 3), pytest.approx(1 / 3)]
    result = _measured(client, "pc-four-1", law=spec)
    assert result["duty_cycle"] == pytest.approx(expected, abs=0.01)


def test___heartbeat_with_nil_id___solicited_reply_told_apart_from_unsolicited(
    client: ProtocolClient,
) -> None:
    client.send_bytes(pack({"v": 1, "type": "heartbeat", "id": None}))
    reply = client.wait_for(lambda m: m["type"] == "heartbeat" and m.get("solicited") is True)
    assert reply["id"] is None and isinstance(reply["unacked"], int)
    numbered = client.request("heartbeat")
    assert numbered["solicited"] is True and numbered["id"] is not None
    unsolicited = client.wait_for(
        lambda m: m["type"] == "heartbeat" and m.get("solicited") is False, timeout_s=20 * HEARTBEAT_S
    )
    assert unsolicited["id"] is None


def test___ids___integers_up_to_uint64_and_64_character_strings_echoed(client: ProtocolClient) -> None:
    for request_id in (2**64 - 1, -(2**63), 0, "x" * 64, "id-1"):
        reply = client.request("status", request_id)
        assert reply["type"] == "status" and reply["id"] == request_id
    assert client.raw_request(pack({"v": 1, "type": "status", "id": "x" * 65}))["code"] == "bad_envelope"
    assert client.raw_request(pack({"v": 1, "type": "status", "id": 1.5}))["code"] == "bad_envelope"
    assert client.raw_request(pack({"v": 1, "type": "status", "id": True}))["code"] == "bad_envelope"
    assert client.raw_request(pack({"v": 1, "type": "status", "id": b"1"}))["code"] == "bad_envelope"


@pytest.mark.parametrize(
    ("frame", "code"),
    [
        (b"\xc1", "bad_encoding"),
        (msgpack.packb([1, 2, 3]), "bad_encoding"),
        (msgpack.packb({b"v": 1, "type": "status", "id": 1}, use_bin_type=True), "bad_encoding"),
        (msgpack.packb({1: 1, "type": "status", "id": 1}, strict_types=False), "bad_encoding"),
        (
            msgpack.packb(
                {"v": 1, "type": "hello", "id": 1, "client_id": "x", "extra": {b"k": 1}}, use_bin_type=True
            ),
            "bad_encoding",
        ),
        (
            pack(
                {
                    "v": 1,
                    "type": "evaluate",
                    "id": 1,
                    "eval_id": "big",
                    "law": law([[0, 0, 0, 1]] * 200_000, ["h7"]),
                }
            ),
            "message_too_large",
        ),
    ],
    ids=["garbage", "array", "bin key", "int key", "nested bin key", "200000 rows"],
)
def test___unreadable_message___error_with_nil_id(client: ProtocolClient, frame: bytes, code: str) -> None:
    reply = client.raw_request(frame, None)
    assert reply["code"] == code, reply
    assert "eval_id" not in reply
    assert reply["message"]


@pytest.mark.parametrize(
    ("fields", "code", "says"),
    [
        ({"type": "status"}, "bad_envelope", "v (the protocol version, the integer 1) is missing"),
        ({"v": True, "type": "status"}, "bad_envelope", "got bool"),
        ({"v": 1.0, "type": "status"}, "bad_envelope", "got float"),
        ({"v": 2, "type": "status"}, "unsupported_version", "v = 1"),
        ({"v": 1}, "bad_envelope", "type"),
        ({"v": 1, "type": "teleport"}, "unknown_type", "teleport"),
        ({"v": 1, "type": "status", "colour": "red"}, "invalid_message", "colour"),
        (
            {"v": 1, "type": "evaluate", "eval_id": "s", "replay": "\x00\x00\x00\x00"},
            "invalid_message",
            "replay",
        ),
        (
            {"v": 1, "type": "evaluate", "eval_id": "s", "law": PERIODIC, "settle_s": 3601.0},
            "invalid_message",
            "settle_s",
        ),
        (
            {"v": 1, "type": "evaluate", "eval_id": "s", "law": PERIODIC, "record_trace": 1},
            "invalid_message",
            "record_trace",
        ),
        (
            {"v": 1, "type": "evaluate", "eval_id": "s", "law": law([[0, 0, 0, 2]], ["h7"], [1.0])},
            "invalid_law",
            "constant register",
        ),
        (
            {"v": 1, "type": "evaluate", "eval_id": "s", "law": law([[0, 0, 0, 1]] * 300, ["h7"])},
            "invalid_law",
            "300 instructions",
        ),
        (
            {"v": 1, "type": "evaluate", "eval_id": "s", "law": law([[0, 0, 0, 1.0]], ["h7"])},
            "invalid_law",
            "instructions",
        ),
        (
            {"v": 1, "type": "evaluate", "eval_id": "s", "law": law([[0, 0, 9, 1]], ["h7"])},
            "invalid_law",
            "operator index 9",
        ),
        (
            {"v": 1, "type": "evaluate", "eval_id": "s", "law": law([[0, 0, 0, 1]], ["q1"])},
            "invalid_law",
            "unknown input",
        ),
    ],
)
def test___readable_envelope_bad_request___error_echoes_id_and_names_the_problem(
    client: ProtocolClient, fields: dict[str, Any], code: str, says: str
) -> None:
    reply = client.raw_request(pack({**fields, "id": "bad-1"}), "bad-1")
    assert reply["code"] == code, reply
    assert says in reply["message"], reply
    assert "eval_id" not in reply


def test___loop_limits___rejected_with_eval_id(client: ProtocolClient) -> None:
    _baseline(client, "pc-base-limits")
    too_long = client.evaluate("pc-settle", law=PERIODIC, settle_s=1000.0)
    assert (too_long["type"], too_long["code"], too_long["eval_id"]) == (
        "rejected",
        "out_of_range",
        "pc-settle",
    )
    short = client.baseline("pc-short-base", window_s=WINDOW_S / 2)
    assert (short["type"], short["code"], short["eval_id"]) == ("rejected", "out_of_range", "pc-short-base")
    welcome = client.hello(CLIENT_ID)
    unavailable = [i for i in range(1, 17) if i not in welcome["rig"]["feedback_sensors"]]
    if unavailable:
        reads = law([[0, 0, 0, 1]], [f"s'{unavailable[0]}"])
        reply = client.evaluate("pc-tap", law=reads)
        assert (reply["type"], reply["code"]) == ("rejected", "input_unavailable")
    bad_replay = client.evaluate("pc-replay", replay=b"\x00\x02\x00\x00")
    assert (bad_replay["type"], bad_replay["code"]) == ("rejected", "invalid_replay")


def test___queued_twice___duplicate_eval_id_then_abort_drops_it(client: ProtocolClient) -> None:
    long = client.baseline("pc-long-base", window_s=60.0)
    assert long["type"] == "accepted"
    first = client.evaluate("pc-dup", law=PERIODIC)
    assert first["type"] == "accepted" and first["queue_position"] >= 1
    again = client.evaluate("pc-dup", law=PERIODIC)
    assert (again["type"], again["code"], again["eval_id"]) == ("rejected", "duplicate_eval_id", "pc-dup")
    dropped = client.request("abort")
    assert dropped["type"] == "ok" and set(dropped["aborted"]) >= {"pc-dup"}


def test___replay___runs_the_recorded_rows(client: ProtocolClient) -> None:
    _baseline(client, "pc-base-replay")
    rows = bytes([1, 0, 1, 0, 1, 0, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0])
    result = _measured(client, "pc-replay-ok", replay=rows)
    assert result["kind"] == "replay"
    assert result["duty_cycle"] == pytest.approx([0.5, 0.0, 0.5, 0.0], abs=0.01)


def test___lease___another_client_is_refused_until_bye(loop: LoopProcess, client: ProtocolClient) -> None:
    with ProtocolClient(loop.endpoint, timeout_s=30.0) as other:
        refused = other.hello("someone-else")
        assert (refused["type"], refused["code"]) == ("rejected", "lease_held")
        no_lease = other.evaluate("pc-other", law=PERIODIC)
        assert (no_lease["type"], no_lease["code"]) == ("rejected", "lease_held")
        status = other.request("status")
        assert status["type"] == "status" and status["lease_holder"] == CLIENT_ID
        assert client.request("bye")["type"] == "ok"
        taken = other.hello("someone-else")
        assert taken["type"] == "welcome"
        assert other.request("bye")["type"] == "ok"
    assert client.hello(CLIENT_ID)["type"] == "welcome"


def test___result_not_acked___forget_drops_it_from_the_spool(client: ProtocolClient) -> None:
    _baseline(client, "pc-base-forget")
    assert client.evaluate("pc-forget", law=PERIODIC)["type"] == "accepted"
    kept = client.result("pc-forget")
    status = client.request("status")
    assert kept["result_id"] in status["unacked"]
    assert status["unacked_eval_ids"][status["unacked"].index(kept["result_id"])] == "pc-forget"
    reply = client.request("forget", eval_ids=["pc-forget", "pc-never-ran"])
    assert reply["type"] == "ok" and reply["forgotten"] == ["pc-forget"]
    assert kept["result_id"] not in client.request("status")["unacked"]


def test___eval_id_resent_while_its_result_is_spooled___spooled_result_again_not_a_new_run(
    client: ProtocolClient,
) -> None:
    _baseline(client, "pc-base-spooled")
    assert client.evaluate("pc-spooled", law=PERIODIC)["type"] == "accepted"
    first = client.result("pc-spooled")
    again = client.evaluate("pc-spooled", law=PERIODIC)
    assert again["type"] == "accepted" and again["spooled"] is True
    resent = client.result("pc-spooled")
    assert resent["result_id"] == first["result_id"]
    assert client.ack(first["result_id"])["type"] == "ok"
    after_ack = client.evaluate("pc-spooled", law=PERIODIC)
    assert (after_ack["type"], after_ack["code"]) == ("rejected", "already_delivered")


def _random_value(rng: random.Random, depth: int = 0) -> Any:
    kind = rng.randrange(9 if depth < 3 else 6)
    if kind == 0:
        return None
    if kind == 1:
        return rng.random() < 0.5
    if kind == 2:
        return rng.randint(-(2**63), 2**64 - 1)
    if kind == 3:
        return rng.choice([rng.uniform(-1e6, 1e6), float("nan"), float("inf"), -0.0])
    if kind == 4:
        return "".join(rng.choice("ab'_ 7é") for _ in range(rng.randrange(8)))
    if kind == 5:
        return rng.randbytes(rng.randrange(6))
    if kind == 6:
        return [_random_value(rng, depth + 1) for _ in range(rng.randrange(5))]
    keys = ["v", "type", "id", "law", "eval_id", "instructions", "x"]
    return {rng.choice(keys): _random_value(rng, depth + 1) for _ in range(rng.randrange(5))}


def _error_for(sent_id: Any, message: dict[str, Any]) -> bool:
    return message["type"] == "error" and message["id"] in (sent_id, None)


def test___300_random_malformed_messages___each_gets_a_coded_error_and_the_loop_carries_on(
    client: ProtocolClient,
) -> None:
    rng = random.Random(20261218)
    codes = {
        "bad_encoding",
        "bad_envelope",
        "unsupported_version",
        "unknown_type",
        "message_too_large",
        "invalid_message",
        "invalid_law",
    }
    for n in range(300):
        message = {key: _random_value(rng) for key in rng.sample(["v", "type", "id", "law", "eval_id"], 3)}
        if rng.random() < 0.7:
            message["v"] = 1
        if rng.random() < 0.7:
            message["type"] = rng.choice(["evaluate", "baseline", "hello", "status", "ack", "abort"])
        message["id"] = f"fuzz-{n}" if rng.random() < 0.8 else message.get("id")
        message[f"unknown_{n}"] = _random_value(rng)
        frame = msgpack.packb(message, use_bin_type=True)
        client.send_bytes(frame)
        reply = client.wait_for(functools.partial(_error_for, message["id"]))
        assert reply["code"] in codes, (message, reply)
        assert reply["message"]
    assert client.request("status")["type"] == "status"


def test___trace___chunks_reassemble_the_file_and_unknown_results_are_no_trace(
    loop: LoopProcess, client: ProtocolClient
) -> None:
    _baseline(client, "pc-base-trace")
    accepted = client.evaluate("pc-traced", law=PERIODIC, record_trace=True)
    assert accepted["type"] == "accepted", accepted
    message = client.result("pc-traced")
    trace_ref = message["result"]["trace_ref"]
    data = client.fetch_trace(message["result_id"], max_bytes=20_000)
    assert client.ack(message["result_id"])["type"] == "ok"
    with open(trace_ref, "rb") as original:
        assert data == original.read() and len(data) > 20_000
    refused = client.request("trace", result_id="pc-no-such-result")
    assert refused["type"] == "rejected" and refused["code"] == "no_trace", refused
    with ProtocolClient(loop.endpoint, timeout_s=10.0) as other:  # no lease needed
        assert other.fetch_trace(message["result_id"]) == data
