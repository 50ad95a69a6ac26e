"""Loop evaluator: evaluations on one or several ``lgpc loop`` processes over ZeroMQ.

Laws are spread over the loops, ``depth`` queued on each so the rig never waits on the
learner. A baseline goes to every loop (each divides its J by its own baseline); the
first loop's result is the campaign's, the others travel as companions. A loop that goes
silent is marked down and its queued work is sent again (to another loop, or to it once
it is back); the campaign waits while no loop is up. A loop that comes back without a
baseline measures one before any law (kept as a companion of its next result).
Evaluation ids carry the campaign and the evaluation index, so results a loop kept for a
learner that died are claimed after a restart instead of being run again.
"""

from __future__ import annotations

import contextlib
import time
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from learner.errors import EvaluatorError
from learner.evaluators.base import Completed, EvaluationTask
from learner.logs import get_logger
from learner.traces import TraceBlob, encode_trace
from protocol.constants import SAMPLE_RATE_HZ
from protocol.inputs import InputKind, parse_input
from protocol.results import EvaluationResult

RECONNECT_EVERY_S = 2.0
SILENCE_PROBE_S = 3.0
WARN_EVERY_S = 30.0
RETRYABLE = ("queue_full", "no_baseline", "fault", "duplicate_eval_id")
"""Rejections after which a law is queued again (the loop is busy, lost its baseline or is in FAULT)."""


def eval_id(campaign_id: str, index: int, attempt: int) -> str:
    """The loop-side id of one attempt at evaluation ``index`` of a campaign."""
    return f"c{campaign_id[:12]}-e{index}-a{attempt}"


def parse_eval_id(text: str, campaign_id: str) -> int | None:
    """The evaluation index an id of this campaign names, else None."""
    prefix = f"c{campaign_id[:12]}-e"
    if not text.startswith(prefix):
        return None
    index, _, attempt = text[len(prefix) :].partition("-a")
    return int(index) if index.isdigit() and attempt.isdigit() else None


def rebaseline_id(campaign_id: str, count: int) -> str:
    """The id of a baseline the evaluator itself asks of a loop that came back without one."""
    return f"c{campaign_id[:12]}-b{count}"


@dataclass
class _Loop:
    """One loop endpoint: its client when up, and what it is running for us."""

    endpoint: str
    client: Any = None
    welcome: Any = None
    up: bool = False
    outstanding: dict[int, str] = field(default_factory=dict)
    next_retry_s: float = 0.0
    probe_after_s: float = SILENCE_PROBE_S
    depth: int = 1
    needs_baseline: bool = False
    rebaselining: str | None = None
    companions: list[tuple[str, Any]] = field(default_factory=list)


@dataclass
class _Baseline:
    """A baseline task broadcast to every loop that is up."""

    task: EvaluationTask
    waiting: set[str]
    results: dict[str, Any] = field(default_factory=dict)


class LoopEvaluator:
    """Evaluations through ``rt_loop.client.LoopClient`` on every endpoint given."""

    durable = True

    def __init__(
        self,
        endpoints: Sequence[str],
        *,
        connect_timeout_s: float = 10.0,
        request_timeout_s: float = 5.0,
        depth: int = 2,
        curve_server_key: bytes | None = None,
        curve_client_keys: tuple[bytes, bytes] | None = None,
    ) -> None:
        self._curve_server_key = curve_server_key
        self._curve_client_keys = curve_client_keys
        if not endpoints:
            raise EvaluatorError("give at least one --loop tcp://HOST:PORT")
        for endpoint in endpoints:
            if not endpoint.startswith(("tcp://", "ipc://", "inproc://")):
                raise EvaluatorError(
                    f"--loop {endpoint!r}: give a ZeroMQ address such as tcp://127.0.0.1:5560"
                )
        self.loops = [_Loop(endpoint) for endpoint in dict.fromkeys(endpoints)]
        self.description = "loop " + ", ".join(loop.endpoint for loop in self.loops)
        self._connect_timeout_s = connect_timeout_s
        self._request_timeout_s = request_timeout_s
        self._depth = max(1, depth)
        self._campaign_id = ""
        self._queue: deque[EvaluationTask] = deque()
        self._attempts: dict[int, int] = {}
        self._tasks: dict[int, EvaluationTask] = {}
        self._baselines: dict[int, _Baseline] = {}
        self._last_baseline: EvaluationTask | None = None
        self._rebaselines = 0
        self._unacked: dict[int, list[tuple[_Loop, str]]] = {}
        self._ready: list[Completed] = []
        self._adopted: set[int] = set()
        self._log = get_logger("lgpc.loop")
        self._last_warning = 0.0

    # ----- connection ----------------------------------------------------------------------

    def bind(self, campaign_id: str, inputs: Sequence[str], max_instructions: int) -> None:
        """Connect to every loop as this campaign's client; check each rig can run its laws."""
        self._campaign_id = campaign_id
        for loop in self.loops:
            self._connect(loop, self._connect_timeout_s)
            if not loop.up:
                raise EvaluatorError(
                    f"loop {loop.endpoint} did not answer within {self._connect_timeout_s:g} s; is "
                    "`lgpc loop` running there (and the address right)?"
                )
            self._check_rig(loop, inputs, max_instructions)

    def _connect(self, loop: _Loop, timeout_s: float) -> None:
        from rt_loop.client import LoopClient, LoopClientError, LoopRejectedError

        client = LoopClient(
            f"lgpc-{self._campaign_id[:24]}",
            timeout_s=timeout_s,
            curve_server_key=self._curve_server_key,
            curve_client_keys=self._curve_client_keys,
        )
        try:
            client.connect(loop.endpoint)
            welcome = client.hello()
        except LoopRejectedError as exc:
            client.close()
            raise EvaluatorError(f"loop {loop.endpoint} refused the learner: {exc.message}") from None
        except LoopClientError:
            client.close()
            loop.up, loop.next_retry_s = False, time.monotonic() + RECONNECT_EVERY_S
            return
        client.timeout_s = self._request_timeout_s
        loop.client, loop.welcome, loop.up = client, welcome, True
        loop.probe_after_s = max(SILENCE_PROBE_S, 3.0 * float(welcome.heartbeat_interval_s))
        loop.depth = max(1, min(self._depth, int(welcome.limits.queue_depth)))
        loop.needs_baseline = welcome.baseline_id is None and self._last_baseline is not None
        loop.rebaselining = None
        for pending in [welcome.running, *welcome.queued]:
            index = None if pending is None else parse_eval_id(pending, self._campaign_id)
            if index is not None:
                self._adopted.add(index)
                loop.outstanding[index] = str(pending)
        self._log.info(
            "loop_connected",
            endpoint=loop.endpoint,
            loop_id=welcome.loop_id,
            state=welcome.state,
            clock=welcome.clock,
            adopted=len(loop.outstanding),
            unacked=len(welcome.unacked),
            needs_baseline=loop.needs_baseline,
        )

    def _check_rig(self, loop: _Loop, inputs: Sequence[str], max_instructions: int) -> None:
        welcome = loop.welcome
        allowed = set(welcome.rig.feedback_sensors)
        for name in inputs:
            binding = parse_input(name)
            if binding.kind is not InputKind.HARMONIC and binding.sensor + 1 not in allowed:
                raise EvaluatorError(
                    f"loop {loop.endpoint} lets laws read taps {sorted(allowed)}; "
                    f"the campaign's input {name} reads another one"
                )
        if max_instructions > welcome.limits.max_instructions:
            raise EvaluatorError(
                f"loop {loop.endpoint} accepts at most {welcome.limits.max_instructions} instructions; "
                f"laws.max_instructions is {max_instructions}"
            )

    def _mark_down(self, loop: _Loop, why: str) -> None:
        if loop.client is not None:
            loop.client.close()
        loop.client, loop.up = None, False
        loop.next_retry_s = time.monotonic() + RECONNECT_EVERY_S
        requeued = sorted(loop.outstanding)
        loop.outstanding.clear()
        for index in reversed(requeued):
            self._adopted.discard(index)
            if index in self._baselines:
                self._baselines[index].waiting.discard(loop.endpoint)
            elif index in self._tasks:
                self._queue.appendleft(self._tasks[index])
        self._log.warning("loop_down", endpoint=loop.endpoint, reason=why, requeued=len(requeued))

    # ----- the evaluator interface ------------------------------------------------------------

    def submit(self, tasks: Sequence[EvaluationTask]) -> None:
        """Queue tasks; adopted ones (still running on a loop after a restart) are not sent again."""
        for task in tasks:
            self._tasks[task.index] = task
            if task.index not in self._adopted:
                self._queue.append(task)
        self._dispatch()

    def collect(self, timeout_s: float) -> list[Completed]:
        """Results that arrived within ``timeout_s`` (polling every loop that is up)."""
        deadline = time.monotonic() + timeout_s
        while True:
            self._reconnect()
            self._dispatch()
            up = [loop for loop in self.loops if loop.up]
            slice_s = max(0.0, min(0.05, deadline - time.monotonic()))
            for loop in up:
                self._poll(loop, slice_s if loop is up[-1] else 0.0)
            self._finish_baselines()
            if self._ready or time.monotonic() >= deadline:
                break
            if not up:
                self._warn_no_loop()
                time.sleep(min(0.2, max(0.0, deadline - time.monotonic())))
        ready, self._ready = self._ready, []
        return ready

    def acknowledge(self, indices: Sequence[int]) -> None:
        """Tell each loop that its results for these evaluations are committed."""
        from rt_loop.client import LoopClientError

        for index in indices:
            for loop, result_id in self._unacked.pop(index, []):
                if loop.up and loop.client is not None:
                    try:
                        loop.client.ack(result_id)
                    except LoopClientError as exc:
                        self._mark_down(loop, f"ack failed: {exc}")

    def pending(self) -> int:
        """Tasks submitted and not yet collected."""
        return len(self._tasks)

    def close(self) -> None:
        """Give every lease back (valves stay OFF on idle loops) and close the sockets."""
        from rt_loop.client import LoopClientError

        for loop in self.loops:
            if loop.client is None:
                continue
            with contextlib.suppress(LoopClientError):
                loop.client.bye()
            loop.client.close()
            loop.client, loop.up = None, False

    # ----- sending -------------------------------------------------------------------------

    def _reconnect(self) -> None:
        now = time.monotonic()
        for loop in self.loops:
            if not loop.up and now >= loop.next_retry_s and self._campaign_id:
                self._connect(loop, self._request_timeout_s)

    def _warn_no_loop(self) -> None:
        now = time.monotonic()
        if now - self._last_warning >= WARN_EVERY_S:
            self._last_warning = now
            self._log.warning(
                "no_loop_up", waiting_tasks=len(self._tasks), endpoints=[loop.endpoint for loop in self.loops]
            )

    def _dispatch(self) -> None:
        for loop in self.loops:
            if loop.up and loop.needs_baseline and loop.rebaselining is None:
                self._rebaseline(loop)
        while self._queue:
            task = self._queue[0]
            if task.kind == "baseline":
                targets = [loop for loop in self.loops if loop.up]
                if not targets or any(loop.outstanding or loop.rebaselining for loop in targets):
                    return
            else:
                free = [
                    loop
                    for loop in self.loops
                    if loop.up and not loop.needs_baseline and len(loop.outstanding) < loop.depth
                ]
                if not free:
                    return
                targets = [min(free, key=lambda loop: len(loop.outstanding))]
            self._queue.popleft()
            attempt = self._attempts.get(task.index, 0)
            self._attempts[task.index] = attempt + 1
            name = eval_id(self._campaign_id, task.index, attempt)
            if task.kind == "baseline":
                self._last_baseline = task
                self._baselines[task.index] = _Baseline(task, {loop.endpoint for loop in targets})
            for loop in targets:
                if self._send(loop, task, name):
                    continue
                if task.kind != "baseline":
                    return
                self._baselines[task.index].waiting.discard(loop.endpoint)

    def _send(self, loop: _Loop, task: EvaluationTask, name: str) -> bool:
        """Send one task to one loop; False (task requeued or loop down) when it did not go."""
        from rt_loop.client import LoopClientError, LoopRejectedError

        try:
            if task.kind == "baseline":
                self._send_baseline(loop, task, name)
            else:
                timeline = task.timeline
                loop.client.submit(
                    task.law,
                    settle_s=timeline.settle_s,
                    window_s=timeline.window_s,
                    record_trace=task.short_trace_samples > 0 or task.full_trace,
                    eval_id=name,
                )
        except LoopRejectedError as exc:
            code = exc.code.value
            if code in RETRYABLE and task.kind != "baseline":
                self._queue.appendleft(task)
                if code == "no_baseline":
                    loop.needs_baseline = True
                if code == "fault":
                    self._mark_down(loop, f"FAULT: {exc.message} (reset the loop to continue)")
                return False
            raise EvaluatorError(f"loop {loop.endpoint} rejected evaluation {task.index}: {exc}") from None
        except LoopClientError as exc:
            self._mark_down(loop, f"submit failed: {exc}")
            if task.kind != "baseline":
                self._queue.appendleft(task)
            return False
        loop.outstanding[task.index] = name
        return True

    def _send_baseline(self, loop: _Loop, task: EvaluationTask, name: str) -> None:
        timeline = task.timeline
        loop.client.baseline(
            timeline.baseline_window_s,
            settle_s=timeline.settle_s,
            trace_s=min(task.short_trace_samples / SAMPLE_RATE_HZ, timeline.baseline_window_s),
            eval_id=name,
        )
        loop.needs_baseline = False

    def _rebaseline(self, loop: _Loop) -> None:
        from rt_loop.client import LoopClientError

        assert self._last_baseline is not None
        self._rebaselines += 1
        name = rebaseline_id(self._campaign_id, self._rebaselines)
        try:
            self._send_baseline(loop, self._last_baseline, name)
        except LoopClientError as exc:
            self._mark_down(loop, f"baseline failed: {exc}")
            return
        loop.needs_baseline, loop.rebaselining = False, name
        self._log.info("loop_rebaseline", endpoint=loop.endpoint, eval_id=name)

    # ----- receiving -----------------------------------------------------------------------

    def _poll(self, loop: _Loop, timeout_s: float) -> None:
        from protocol.messages import Rejected
        from rt_loop.client import LoopClientError

        try:
            message = loop.client.poll(timeout_s)
            while message is not None:
                if isinstance(message, Rejected):
                    self._dropped(loop, message)
                else:
                    self._result(loop, message)
                if not loop.up:
                    return
                message = loop.client.poll(0.0)
            if (loop.outstanding or loop.rebaselining) and (
                time.monotonic() - loop.client.last_heard_s > loop.probe_after_s
            ):
                loop.client.status()
            if loop.client.lease_lost:
                self._mark_down(loop, "the loop gave the lease to another client")
        except LoopClientError as exc:
            self._mark_down(loop, str(exc))

    def _dropped(self, loop: _Loop, notice: Any) -> None:
        index = parse_eval_id(notice.eval_id or "", self._campaign_id)
        if notice.eval_id is not None and notice.eval_id == loop.rebaselining:
            loop.rebaselining, loop.needs_baseline = None, True
            return
        if index is None or index not in loop.outstanding:
            return
        del loop.outstanding[index]
        self._log.warning(
            "evaluation_dropped",
            endpoint=loop.endpoint,
            index=index,
            code=notice.code.value,
            message=notice.message,
        )
        if index in self._baselines:
            self._baselines[index].waiting.discard(loop.endpoint)
        elif index in self._tasks:
            self._queue.appendleft(self._tasks[index])
        if notice.code.value == "fault":
            self._mark_down(loop, f"FAULT: {notice.message} (reset the loop to continue)")

    def _result(self, loop: _Loop, message: Any) -> None:
        if message.eval_id.startswith(f"c{self._campaign_id[:12]}-b"):
            loop.companions.append((message.result_id, message.result))
            if message.eval_id == loop.rebaselining:
                loop.rebaselining = None
            return
        index = parse_eval_id(message.eval_id, self._campaign_id)
        if index is None:
            loop.client.ack(message.result_id)
            return
        loop.outstanding.pop(index, None)
        self._adopted.discard(index)
        self._unacked.setdefault(index, []).append((loop, message.result_id))
        baseline = self._baselines.get(index)
        if baseline is not None:
            baseline.results[loop.endpoint] = message
            baseline.waiting.discard(loop.endpoint)
            return
        task = self._tasks.pop(index, None)
        short, full = (None, None) if task is None else _law_traces(message.result, task)
        companions = self._take_companions(loop, index)
        self._ready.append(Completed(index, message.result, short, full, loop.endpoint, companions))

    def _take_companions(self, loop: _Loop, index: int) -> tuple[tuple[str, EvaluationResult], ...]:
        """Baselines this loop measured on its own since its last delivered result."""
        taken = tuple((loop.endpoint, result) for _, result in loop.companions)
        self._unacked.setdefault(index, []).extend((loop, result_id) for result_id, _ in loop.companions)
        loop.companions.clear()
        return taken

    def _finish_baselines(self) -> None:
        for index, baseline in list(self._baselines.items()):
            if baseline.waiting:
                continue
            del self._baselines[index]
            if not baseline.results:
                self._queue.appendleft(baseline.task)
                continue
            order = [loop for loop in self.loops if loop.endpoint in baseline.results]
            first = baseline.results[order[0].endpoint]
            companions = tuple((loop.endpoint, baseline.results[loop.endpoint].result) for loop in order[1:])
            trace = None
            if first.unforced_cp is not None:
                payload = first.unforced_cp
                cp = np.frombuffer(payload.data, dtype=np.float32).reshape(payload.shape).T
                trace = encode_trace(cp, None, 0, baseline.task.trace_compression)
            companions = self._take_companions(order[0], index) + companions
            self._ready.append(Completed(index, first.result, trace, None, order[0].endpoint, companions))
            self._tasks.pop(index, None)


def _law_traces(result: EvaluationResult, task: EvaluationTask) -> tuple[TraceBlob | None, TraceBlob | None]:
    """The short and full traces of a law's window, read from the loop's HDF5 file when it is local."""
    if result.trace_ref is None or not Path(result.trace_ref).is_file():
        return None, None
    import h5py

    with h5py.File(result.trace_ref, "r") as handle:
        start = int(handle.attrs.get("window_start", 0))
        count = int(handle.attrs.get("window_samples", handle["cp"].shape[1] - start))
        if not task.full_trace:
            count = min(count, task.short_trace_samples)
        cp = np.asarray(handle["cp"][:, start : start + count], dtype=np.float32).T
        commands = np.asarray(handle["commands"][:, start : start + count], dtype=np.uint8).T
    level = task.trace_compression
    short = None
    if task.short_trace_samples > 0:
        n = task.short_trace_samples
        short = encode_trace(cp[:n], commands[:n], result.first_sample_index, level)
    full = encode_trace(cp, commands, result.first_sample_index, level) if task.full_trace else None
    return short, full
