"""Disk and directory faults are states, not crashes: FAULT with a reason, the result kept and delivered."""

from __future__ import annotations

import errno
from pathlib import Path
from typing import Any

import pytest

from protocol.messages import Ack, Evaluate, Hello, Ok, Reset, StatusRequest, Welcome
from rt_loop.daemon import companion as companion_module
from rt_loop.daemon.spool import StorageError
from rt_loop.daemon.states import LoopState
from tests.unit.rt_loop.daemon.daemon_fakes import (
    ALWAYS_ON,
    hello_and_baseline,
    make_daemon,
    results,
    run_until,
    send,
)


def _no_space(*_: Any, **__: Any) -> Any:
    raise OSError(errno.ENOSPC, "No space left on device")


@pytest.mark.parametrize("key", ["spool_dir", "trace_dir"])
def test___a_directory_under_a_file___stops_the_start_with_its_path(tmp_path: Path, key: str) -> None:
    blocker = tmp_path / "a-file"
    blocker.write_text("not a directory")
    with pytest.raises(StorageError, match=r"a-file/sub is not writable.*give another directory with --"):
        make_daemon(tmp_path, **{key: blocker / "sub"})  # type: ignore[arg-type]


def test___spool_full_after_ready___fault_spool_unwritable_result_kept_and_sent(tmp_path: Path) -> None:
    loop = make_daemon(tmp_path)
    hello_and_baseline(loop)
    real_put = loop.spool.put
    loop.spool.put = _no_space
    send(loop, Evaluate(id=3, eval_id="e1", law=ALWAYS_ON))
    run_until(loop, lambda: any(r.eval_id == "e1" for r in results(loop)))
    loop.run(max_ticks=10)
    assert loop.state is LoopState.FAULT and (loop.fault_reason or "").startswith("spool_unwritable")
    assert "No space left" in (loop.fault_reason or "")
    status = send(loop, StatusRequest(id=4))
    assert status.fault_reason == loop.fault_reason  # type: ignore[union-attr]
    e1 = next(r for r in results(loop) if r.eval_id == "e1")
    welcome = send(loop, Hello(id=5, client_id="test"))
    assert isinstance(welcome, Welcome) and e1.result_id in welcome.unacked
    assert "e1" in welcome.unacked_eval_ids
    loop.spool.put = real_put
    loop.companion._retry_store_ns = 0
    loop.run(max_ticks=1)
    assert e1.result_id in loop.spool and not loop.companion.unstored
    assert isinstance(send(loop, Reset(id=6)), Ok)
    assert loop.state.value == "IDLE"
    assert isinstance(send(loop, Ack(id=7, result_id=e1.result_id)), Ok) and e1.result_id not in loop.spool


def test___a_result_acked_while_only_in_memory___is_forgotten(tmp_path: Path) -> None:
    loop = make_daemon(tmp_path)
    hello_and_baseline(loop)
    loop.spool.put = _no_space
    send(loop, Evaluate(id=3, eval_id="e1", law=ALWAYS_ON))
    run_until(loop, lambda: any(r.eval_id == "e1" for r in results(loop)))
    e1 = next(r for r in results(loop) if r.eval_id == "e1")
    reply = send(loop, Ack(id=4, result_id=e1.result_id))
    assert isinstance(reply, Ok) and reply.detail == "" and not loop.companion.unstored


def test___trace_dir_unwritable_after_ready___fault_trace_unwritable_result_still_delivered(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    loop = make_daemon(tmp_path)
    hello_and_baseline(loop)
    monkeypatch.setattr(companion_module, "write_trace", _no_space)
    send(loop, Evaluate(id=3, eval_id="e1", law=ALWAYS_ON, record_trace=True))
    run_until(loop, lambda: any(r.eval_id == "e1" for r in results(loop)))
    loop.run(max_ticks=10)
    e1 = next(r for r in results(loop) if r.eval_id == "e1")
    assert e1.result.trace_ref is None and e1.result_id in loop.spool
    assert loop.state is LoopState.FAULT and (loop.fault_reason or "").startswith("trace_unwritable")
    assert str(tmp_path / "traces") in (loop.fault_reason or "")
