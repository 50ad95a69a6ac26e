"""No loss: a client killed with SIGKILL mid-evaluation comes back with hello and gets every result."""

from __future__ import annotations

import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from learner.client import LoopClient, LoopRejectedError
from protocol.errors import ErrorCode
from tests.system.loop_process import PERIODIC, loop_process

pytestmark = pytest.mark.system

CHILD = textwrap.dedent(
    """
    import sys, time
    from learner.client import LoopClient
    from tests.system.loop_process import PERIODIC
    client = LoopClient("campaign-7", timeout_s=30)
    client.connect(sys.argv[1])
    client.hello()
    base = client.baseline(window_s=0.5, settle_s=0.1)
    law = client.submit(PERIODIC, window_s=2.0, settle_s=0.1)
    print(base, law, flush=True)
    time.sleep(120)
    """
)


def _wait_for(predicate, timeout_s: float, what: str) -> None:  # type: ignore[no-untyped-def]
    deadline = time.monotonic() + timeout_s
    while not predicate():
        assert time.monotonic() < deadline, f"{what} within {timeout_s} s"
        time.sleep(0.05)


def test___client_killed_mid_evaluation___gets_every_result_after_hello(tmp_path: Path) -> None:
    with loop_process(tmp_path, "--lease-timeout-s", "30") as loop:
        child = subprocess.Popen(
            [sys.executable, "-c", CHILD, loop.endpoint],
            stdout=subprocess.PIPE,
            cwd=Path(__file__).parents[2],
        )
        try:
            assert child.stdout is not None
            base_id, law_id = child.stdout.readline().decode().split()
            with LoopClient("observer", timeout_s=30, heartbeat=False) as observer:
                observer.connect(loop.endpoint)
                _wait_for(lambda: observer.status().running == law_id, 30, f"{law_id} running")
                assert observer.status().phase in ("settle", "window")
                with pytest.raises(LoopRejectedError) as refused:
                    observer.hello()
                assert refused.value.code is ErrorCode.LEASE_HELD
            child.kill()
            child.wait(10)
        finally:
            if child.poll() is None:
                child.kill()
                child.wait(10)
            if child.stdout is not None:
                child.stdout.close()
        with LoopClient("campaign-7", timeout_s=30) as again:
            again.connect(loop.endpoint)
            welcome = again.hello()
            assert welcome.running == law_id or law_id in welcome.queued or welcome.unacked
            results = {again.wait_result(eval_id, 60).eval_id: None for eval_id in (base_id, law_id)}
            assert set(results) == {base_id, law_id}
            status = again.status()
            assert len(status.unacked) == 2
            for result_id in status.unacked:
                again.ack(result_id)
            assert again.status().unacked == []
            again.bye()
        assert list(loop.spool_dir.glob("*.msgpack")) == []


def test___results_spooled_before_a_loop_restart___are_sent_by_the_next_loop(tmp_path: Path) -> None:
    with loop_process(tmp_path, "--unpaced") as loop, LoopClient("restart", timeout_s=30) as client:
        client.connect(loop.endpoint)
        client.hello()
        base = client.wait_result(client.baseline(window_s=0.5, settle_s=0.1), 60)
        assert loop.stop() == 0
    assert len(list(loop.spool_dir.glob("*.msgpack"))) == 1
    with loop_process(tmp_path, "--unpaced") as loop, LoopClient("restart", timeout_s=30) as client:
        client.connect(loop.endpoint)
        assert client.hello().unacked == [base.result_id]
        again = client.poll_result(30)
        assert again is not None and again.result_id == base.result_id and again.result == base.result
        client.ack(base.result_id)
        with pytest.raises(LoopRejectedError) as refused:
            client.submit(PERIODIC, window_s=0.5, settle_s=0.1)
        assert refused.value.code is ErrorCode.NO_BASELINE
