"""Exactly once per loop lifetime: a re-sent eval_id gets its stored result, never a second run."""

from __future__ import annotations

from pathlib import Path

from protocol import codec
from protocol.errors import ErrorCode
from protocol.messages import (
    Accepted,
    Ack,
    Evaluate,
    Forget,
    Hello,
    Ok,
    Rejected,
    ResultMessage,
    StatusRequest,
    Welcome,
)
from tests.unit.rt_loop.daemon.daemon_fakes import (
    ALWAYS_ON,
    evaluate,
    hello_and_baseline,
    make_daemon,
    results,
    send,
)


def test___re_sent_eval_id_with_a_spooled_result___is_accepted_spooled_and_resent_not_run(
    tmp_path: Path,
) -> None:
    loop = make_daemon(tmp_path)
    hello_and_baseline(loop)
    first = evaluate(loop, ALWAYS_ON, eval_id="e1")
    ticks = loop.ticks_run
    before = len(loop.outbox)
    reply = send(loop, Evaluate(id=11, eval_id="e1", law=ALWAYS_ON))
    assert isinstance(reply, Accepted) and reply.spooled and reply.eval_id == "e1"
    resent = codec.decode_reply(loop.outbox[before + 1][1])  # type: ignore[arg-type]
    assert isinstance(resent, ResultMessage) and resent.result_id == first.result_id
    assert resent.result == first.result
    loop.run(max_ticks=500)
    assert loop.ticks_run == ticks and loop.state.value == "IDLE", "a spooled eval_id must not run again"


def test___re_sent_eval_id_after_its_ack___is_rejected_already_delivered(tmp_path: Path) -> None:
    loop = make_daemon(tmp_path)
    hello_and_baseline(loop)
    first = evaluate(loop, ALWAYS_ON, eval_id="e1")
    assert isinstance(send(loop, Ack(id=12, result_id=first.result_id)), Ok)
    reply = send(loop, Evaluate(id=13, eval_id="e1", law=ALWAYS_ON))
    assert isinstance(reply, Rejected) and reply.code is ErrorCode.ALREADY_DELIVERED and reply.id == 13
    assert "new eval_id" in reply.message


def test___welcome_and_status___list_unacked_results_by_eval_id(tmp_path: Path) -> None:
    loop = make_daemon(tmp_path)
    base = hello_and_baseline(loop)
    law = evaluate(loop, ALWAYS_ON, eval_id="e1")
    welcome = send(loop, Hello(id=20, client_id="test"))
    assert isinstance(welcome, Welcome)
    assert welcome.unacked == [base.result_id, law.result_id] and welcome.unacked_eval_ids == ["base", "e1"]
    status = send(loop, StatusRequest(id=21))
    assert status.unacked_eval_ids == ["base", "e1"]  # type: ignore[union-attr]


def test___forget___drops_spooled_results_and_their_eval_ids_never_run_again(tmp_path: Path) -> None:
    loop = make_daemon(tmp_path)
    hello_and_baseline(loop)
    evaluate(loop, ALWAYS_ON, eval_id="e1")
    reply = send(loop, Forget(id=30, eval_ids=["e1", "unknown"]))
    assert isinstance(reply, Ok) and reply.forgotten == ["e1"]
    assert [path.name.split(".")[1] for path in (tmp_path / "spool").glob("*.msgpack")] == [
        results(loop)[0].result_id
    ]
    again = send(loop, Evaluate(id=31, eval_id="e1", law=ALWAYS_ON))
    assert isinstance(again, Rejected) and again.code is ErrorCode.ALREADY_DELIVERED


def test___a_result_spooled_by_the_previous_loop___is_claimed_not_rerun(tmp_path: Path) -> None:
    loop = make_daemon(tmp_path)
    hello_and_baseline(loop)
    first = evaluate(loop, ALWAYS_ON, eval_id="e1")
    loop.shutdown()
    again = make_daemon(tmp_path)
    welcome = send(again, Hello(id=1, client_id="test"))
    assert isinstance(welcome, Welcome) and "e1" in welcome.unacked_eval_ids
    reply = send(again, Evaluate(id=2, eval_id="e1", law=ALWAYS_ON))
    assert isinstance(reply, Accepted) and reply.spooled
    assert again.ticks_run == 0
    assert any(r.result_id == first.result_id for r in results(again))
