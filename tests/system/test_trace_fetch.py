"""Traces over the protocol: a real unpaced loop serves its HDF5 trace in chunks; the learner uses them."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import pytest

from learner.client import LoopClient, LoopRejectedError
from learner.evaluators.base import EvaluationTask, Timeline
from learner.evaluators.loop import LoopEvaluator, _law_traces
from learner.logs import get_logger
from protocol.errors import ErrorCode
from tests.system.loop_process import PERIODIC, loop_process

pytestmark = pytest.mark.system


def test___fetch_trace___gives_the_loops_file_byte_for_byte(tmp_path: Path) -> None:
    with loop_process(tmp_path, "--unpaced") as loop, LoopClient("fetch", timeout_s=30) as client:
        client.connect(loop.endpoint)
        client.hello()
        client.wait_result(client.baseline(window_s=0.5, settle_s=0.1), 60)
        message = client.wait_result(
            client.submit(PERIODIC, record_trace=True, window_s=1.0, settle_s=0.2), 60
        )
        ref = message.result.trace_ref
        assert ref is not None and Path(ref).is_file()
        copy = client.fetch_trace(message.result_id, tmp_path / "copy.h5", chunk_bytes=50_000)
        original = Path(ref).read_bytes()
        assert len(original) > 3 * 50_000, "the trace spans several chunks"
        assert copy.read_bytes() == original

        with pytest.raises(LoopRejectedError) as caught:
            client.fetch_trace("not-a-result", tmp_path / "none.h5")
        assert caught.value.code is ErrorCode.NO_TRACE

        # the learner on another host: the loop's path does not exist there, so it fetches the trace
        task = EvaluationTask(
            index=1,
            kind="law",
            seed=0,
            timeline=Timeline(0.2, 1.0, 0.0, 0.5),
            law=PERIODIC,
            short_trace_samples=500,
            full_trace=True,
        )
        elsewhere = message.model_copy(
            update={"result": message.result.model_copy(update={"trace_ref": "/elsewhere/" + Path(ref).name})}
        )
        evaluator = SimpleNamespace(_log=get_logger("test"))
        remote = SimpleNamespace(client=client, endpoint=loop.endpoint)
        short, full = LoopEvaluator._law_traces_of(evaluator, remote, task, elsewhere)  # type: ignore[arg-type]
        local_short, local_full = _law_traces(message.result, task)
        assert short is not None and full is not None and local_short is not None and local_full is not None
        assert (short.cp, short.commands, full.cp, full.n_samples) == (
            local_short.cp,
            local_short.commands,
            local_full.cp,
            local_full.n_samples,
        )
        assert full.n_samples == 2000
