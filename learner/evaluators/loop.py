"""Loop evaluator: evaluations on one or several ``lgpc loop`` processes over ZeroMQ.

Laws are spread over the loops, ``depth`` (4, or the loop's ``queue_depth`` if lower) pending
on each so the rig never waits on the learner (an unpaced loop finishes an evaluation in
about 25 ms, about the time one result takes from the loop's window end to the learner's
next submit). A baseline goes to every loop (each divides its J by its own baseline); the
first loop's result is the campaign's, the others travel as companions. A loop that goes
silent is marked down and its queued work is sent again (to another loop, or to it once
it is back); the campaign waits while no loop is up. A loop that comes back without a
baseline measures one before any law (kept as a companion of its next result).
Evaluation ids carry the campaign and the evaluation index, so results a loop kept for a
learner that died are claimed after a restart (``welcome.unacked_eval_ids``) instead of being
run again; results nobody will claim are ``forget``-ed when the campaign ends (docs/protocol.md,
"Exactly once").
"""

from __future__ import annotations

import contextlib
import time
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any
from uuid import uuid4

import numpy as np

from learner.errors import EvaluatorError
from learner.evaluators.base import Companion, Completed, EvaluationTask
from learner.logs import get_logger
from learner.traces import TraceBlob, encode_trace
from protocol.constants import SAMPLE_RATE_HZ
from protocol.inputs import parse_input
from protocol.results import EvaluationResult

RECONNECT_EVERY_S = 2.0
SILENCE_PROBE_S = 3.0
WARN_EVERY_S = 30.0
RETRYABLE = ("queue_full", "no_baseline", "fault", "already_delivered")
"""Rejections after which a task is queued again (the loop is busy, lost its baseline, is in FAULT, or
already delivered that eval_id: the next attempt has a new one)."""
FORGET_BATCH = 1024
"""Most eval ids in one ``forget`` request."""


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


def rebaseline_id(campaign_id: str, count: int, run: str = "") -> str:
    """The id of a baseline the evaluator itself asks of a loop that came back without one.

    ``run`` names the learner process, so a restarted learner never re-sends an id a loop already delivered.
    """
    return f"c{campaign_id[:12]}-b{run}{count}"


def campaign_prefix(campaign_id: str) -> str:
    """What every eval id of a campaign starts with."""
    return f"c{campaign_id[:12]}-"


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
    loop_id: str | None = None
    """The loop process's id at the last welcome: another one means the loop restarted."""
    fault_reason: str | None = None
    """Why the loop was last seen in FAULT (shown while the campaign waits), or None."""


@dataclass
class _Baseline:
    """A baseline task broadcast to every loop that is up."""

    task: EvaluationTask
    waiting: set[str]
    results: dict[str, Any] = field(default_factory=dict)


class LoopEvaluator:
    """Evaluations through ``learner.client.LoopClient`` on every endpoint given."""

    durable = True

    def __init__(
        self,
        endpoints: Sequence[str],
        *,
        connect_timeout_s: float = 10.0,
        request_timeout_s: float = 5.0,
        depth: int = 4,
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
        self._held: dict[int, tuple[_Loop, Any]] = {}
        """Results that came before the campaign asked for their task (kept for a learner that died)."""
        self._acknowledged: set[int] = set()
        self._delivered: set[int] = set()
        self._run = uuid4().hex[:6]
        self.claimed = 0
        """Results the loops had kept (spooled) that were claimed instead of being run again."""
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
        from learner.client import LoopClient, LoopClientError, LoopRejectedError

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
        restarted = loop.loop_id is not None and welcome.loop_id != loop.loop_id
        if restarted:
            self._log.warning("loop_restarted", endpoint=loop.endpoint, previous_loop_id=loop.loop_id,
                              loop_id=welcome.loop_id, unacked=len(welcome.unacked))
        loop.client, loop.welcome, loop.up = client, welcome, True
        loop.loop_id = welcome.loop_id
        loop.fault_reason = None
        loop.probe_after_s = max(SILENCE_PROBE_S, 3.0 * float(welcome.heartbeat_interval_s))
        loop.depth = max(1, min(self._depth, int(welcome.limits.queue_depth)))
        loop.needs_baseline = welcome.baseline_id is None and self._last_baseline is not None
        loop.rebaselining = None
        loop.companions.clear()
        claimed = 0
        for pending in [welcome.running, *welcome.queued, *welcome.unacked_eval_ids]:
            index = None if pending is None else parse_eval_id(pending, self._campaign_id)
            if index is None or index in self._acknowledged or index in self._delivered:
                continue
            claimed += pending in welcome.unacked_eval_ids
            self._adopted.add(index)
            loop.outstanding[index] = str(pending)
            if index in self._tasks:
                self._claim_queued(loop, self._tasks[index])
        self.claimed += claimed
        self._log.info("loop_connected", endpoint=loop.endpoint, loop_id=welcome.loop_id, state=welcome.state,
                       clock=welcome.clock, adopted=len(loop.outstanding), claimed=claimed,
                       unacked=len(welcome.unacked), needs_baseline=loop.needs_baseline)
        self._take_resent(loop, len(welcome.unacked))

    def _take_resent(self, loop: _Loop, expected: int) -> None:
        """Take the results a loop re-sends after ``hello`` before sending it anything, so a result it
        kept is claimed, not run again (also from loops whose welcome lacks ``unacked_eval_ids``)."""
        from learner.client import LoopClientError
        from protocol.messages import Rejected

        received = 0
        deadline = time.monotonic() + self._request_timeout_s
        try:
            while received < expected and (remaining := deadline - time.monotonic()) > 0:
                message = loop.client.poll(remaining)
                if message is None:
                    break
                if isinstance(message, Rejected):
                    self._dropped(loop, message)
                    continue
                received += 1
                self._result(loop, message)
        except LoopClientError as exc:
            self._mark_down(loop, str(exc))

    def _claim_queued(self, loop: _Loop, task: EvaluationTask) -> None:
        """A task queued again here is running or kept on ``loop``: wait for it there instead."""
        with contextlib.suppress(ValueError):
            self._queue.remove(task)
        if task.kind == "baseline":
            baseline = self._baselines.setdefault(task.index, _Baseline(task, set()))
            baseline.waiting.add(loop.endpoint)

    def _check_rig(self, loop: _Loop, inputs: Sequence[str], max_instructions: int) -> None:
        welcome = loop.welcome
        allowed = set(welcome.rig.feedback_sensors)
        for name in inputs:
            binding = parse_input(name)
            if not {sensor + 1 for sensor in binding.sensors} <= allowed:
                raise EvaluatorError(
                    f"loop {loop.endpoint} lets laws read taps {sorted(allowed)}; "
                    f"the campaign's input {name} reads another one"
                )
        if max_instructions > welcome.limits.max_instructions:
            raise EvaluatorError(
                f"loop {loop.endpoint} accepts at most {welcome.limits.max_instructions} instructions; "
                f"laws.max_instructions is {max_instructions}"
            )

    def _mark_down(self, loop: _Loop, why: str, quiet: bool = False) -> None:
        from learner.client import LoopClientError

        if loop.client is not None and why.startswith("FAULT"):
            with contextlib.suppress(LoopClientError):
                loop.fault_reason = loop.client.status().fault_reason or "unknown"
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
        if not quiet:
            self._log.warning("loop_down", endpoint=loop.endpoint, reason=why, requeued=len(requeued),
                              fault_reason=loop.fault_reason)

    # ----- the evaluator interface ------------------------------------------------------------

    def submit(self, tasks: Sequence[EvaluationTask]) -> None:
        """Queue tasks; adopted ones (running, queued or kept on a loop after a restart) are not sent."""
        for task in tasks:
            self._tasks[task.index] = task
            if task.kind == "baseline":
                self._last_baseline = task
            held = self._held.pop(task.index, None)
            if held is not None and self._matches(task, held[1]):
                if task.kind == "baseline":
                    self._baselines[task.index] = _Baseline(task, {held[0].endpoint})
                self._deliver(held[0], task, held[1])
                continue
            if held is not None:
                # Kept for another plan (a store written by another run): drop it, run this task anew.
                self._log.warning("kept_result_not_wanted", endpoint=held[0].endpoint,
                                  eval_id=held[1].eval_id)
                self._drop_kept(held[0], held[1].result_id)
                self._attempts[task.index] = max(self._attempts.get(task.index, 0), 1)
            if task.index in self._adopted:
                if task.kind == "baseline":
                    holders = {loop.endpoint for loop in self.loops if task.index in loop.outstanding}
                    self._baselines[task.index] = _Baseline(task, holders)
                continue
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
        """Tell each loop that its results for these evaluations are committed.

        The acks go without waiting for their ``ok`` (the campaign goes on at once); one that is
        lost leaves the result spooled, and the loop re-sends it on reconnecting, where it is
        acknowledged again, never recorded twice.
        """
        from learner.client import LoopClientError

        for index in indices:
            self._acknowledged.add(index)
            held = self._held.pop(index, None)
            pending = self._unacked.pop(index, [])
            if held is not None:
                pending.append((held[0], held[1].result_id))
            for loop, result_id in pending:
                if loop.up and loop.client is not None:
                    try:
                        loop.client.ack(result_id, wait=False)
                    except LoopClientError as exc:
                        self._mark_down(loop, f"ack failed: {exc}")

    def pending(self) -> int:
        """Tasks submitted and not yet collected."""
        return len(self._tasks)

    def finish(self) -> None:
        """The campaign ended: every result of it a loop still keeps is unwanted, so ``forget`` them all
        (and ack those it re-sent, which also drops them from a loop that does not know ``forget``)."""
        from learner.client import LoopClientError

        prefix = campaign_prefix(self._campaign_id)
        for loop in self.loops:
            if not loop.up or loop.client is None or not self._campaign_id:
                continue
            try:
                kept = [eid for eid in loop.client.status().unacked_eval_ids if eid.startswith(prefix)]
            except LoopClientError as exc:
                self._log.warning("forget_failed", endpoint=loop.endpoint, reason=str(exc))
                continue
            self._forget(loop, kept)
        self.acknowledge(sorted(self._held))

    def _drop_kept(self, loop: _Loop, result_id: str) -> None:
        """``ack`` one kept result nobody wants (every loop version drops an acked result)."""
        from learner.client import LoopClientError

        if loop.client is None:
            return
        try:
            loop.client.ack(result_id)
        except LoopClientError as exc:
            self._mark_down(loop, f"ack failed: {exc}")

    def _forget(self, loop: _Loop, eval_ids: Sequence[str]) -> None:
        """Tell ``loop`` to drop these results from its spool (nobody will claim them)."""
        from learner.client import LoopClientError

        if not eval_ids or loop.client is None:
            return
        try:
            for start in range(0, len(eval_ids), FORGET_BATCH):
                loop.client.forget(list(eval_ids[start : start + FORGET_BATCH]))
        except LoopClientError as exc:
            self._log.warning("forget_failed", endpoint=loop.endpoint, reason=str(exc))
            return
        self._log.info("results_forgotten", endpoint=loop.endpoint, count=len(eval_ids))

    def close(self) -> None:
        """Give every lease back (valves stay OFF on idle loops) and close the sockets."""
        from learner.client import LoopClientError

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
            faults = {loop.endpoint: loop.fault_reason for loop in self.loops if loop.fault_reason}
            self._log.warning("no_loop_up", waiting_tasks=len(self._tasks),
                              endpoints=[loop.endpoint for loop in self.loops], faults=faults,
                              hint="the loop is in FAULT: fix the cause, then `reset` it" if faults
                              else "is `lgpc loop` running at every endpoint?")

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
        from learner.client import LoopClientError, LoopRejectedError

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
            if code == "duplicate_eval_id":
                loop.outstanding[task.index] = name
                return True
            if code in ("no_lease", "lease_held"):
                # the loop restarted (or another client took it) between our hello and this request
                if task.kind != "baseline":
                    self._queue.appendleft(task)
                self._lease_lost(loop)
                return False
            if code in RETRYABLE:
                if task.kind != "baseline":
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
        accepted = loop.client.last_accepted
        if accepted is not None and accepted.spooled:
            self.claimed += 1
            self._log.info("result_claimed", endpoint=loop.endpoint, eval_id=name)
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
        from learner.client import LoopClientError, LoopRejectedError

        assert self._last_baseline is not None
        self._rebaselines += 1
        name = rebaseline_id(self._campaign_id, self._rebaselines, self._run)
        try:
            self._send_baseline(loop, self._last_baseline, name)
        except LoopRejectedError as exc:
            if exc.code.value == "fault":
                self._mark_down(loop, f"FAULT: {exc.message} (reset the loop to continue)")
            elif exc.code.value not in RETRYABLE:
                raise EvaluatorError(f"loop {loop.endpoint} rejected a baseline: {exc}") from None
            return
        except LoopClientError as exc:
            self._mark_down(loop, f"baseline failed: {exc}")
            return
        loop.needs_baseline, loop.rebaselining = False, name
        self._log.info("loop_rebaseline", endpoint=loop.endpoint, eval_id=name)

    # ----- receiving -----------------------------------------------------------------------

    def _poll(self, loop: _Loop, timeout_s: float) -> None:
        from learner.client import LoopClientError
        from protocol.messages import Rejected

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
                self._lease_lost(loop)
        except LoopClientError as exc:
            self._mark_down(loop, str(exc))

    def _lease_lost(self, loop: _Loop) -> None:
        """The loop no longer knows our session: it restarted (a new loop_id on ``hello``), or another
        client took the lease. Say which, and take the lease again."""
        previous = loop.loop_id
        self._mark_down(loop, "lease lost", quiet=True)
        self._connect(loop, self._request_timeout_s)
        if not loop.up or loop.loop_id == previous:
            self._log.warning("loop_down", endpoint=loop.endpoint,
                              reason="the loop gave the lease to another client")

    def _dropped(self, loop: _Loop, notice: Any) -> None:
        index = parse_eval_id(notice.eval_id or "", self._campaign_id)
        if notice.eval_id is not None and notice.eval_id == loop.rebaselining:
            loop.rebaselining, loop.needs_baseline = None, True
            return
        if index is None or index not in loop.outstanding:
            return
        del loop.outstanding[index]
        self._adopted.discard(index)
        self._log.warning("evaluation_dropped", endpoint=loop.endpoint, index=index,
                          code=notice.code.value, message=notice.message)
        if index in self._baselines:
            self._baselines[index].waiting.discard(loop.endpoint)
        elif index in self._tasks:
            self._queue.appendleft(self._tasks[index])
        if notice.code.value == "fault":
            self._mark_down(loop, f"FAULT: {notice.message} (reset the loop to continue)")

    def _result(self, loop: _Loop, message: Any) -> None:
        if message.eval_id.startswith(f"c{self._campaign_id[:12]}-b"):
            if all(result_id != message.result_id for result_id, _ in loop.companions):
                loop.companions.append((message.result_id, message.result))
            if message.eval_id == loop.rebaselining:
                loop.rebaselining = None
            return
        index = parse_eval_id(message.eval_id, self._campaign_id)
        if index is None:
            return  # another campaign's or client's result: theirs to claim or forget
        loop.outstanding.pop(index, None)
        self._adopted.discard(index)
        if index in self._acknowledged:
            loop.client.ack(message.result_id)
            return
        if index in self._delivered:
            unacked = self._unacked.setdefault(index, [])
            if all(result_id != message.result_id for _, result_id in unacked):
                unacked.append((loop, message.result_id))
            return
        task = self._tasks.get(index)
        if task is None:
            self._held.setdefault(index, (loop, message))
            return
        self._deliver(loop, task, message)

    def _matches(self, task: EvaluationTask, message: Any) -> bool:
        """True when a kept result is of this task (same kind, and same law for a law)."""
        result = message.result
        if task.kind == "baseline":
            return bool(result.kind == "baseline")
        return task.law is not None and result.kind == "law" and result.law_hash == task.law.content_hash()

    def _deliver(self, loop: _Loop, task: EvaluationTask, message: Any) -> None:
        """A result of a task the campaign asked for: ready to collect (a baseline waits for every loop)."""
        index = task.index
        if any(result_id == message.result_id for _, result_id in self._unacked.get(index, [])):
            return
        with contextlib.suppress(ValueError):
            self._queue.remove(task)  # queued again when its loop went down; the kept result will do
        self._unacked.setdefault(index, []).append((loop, message.result_id))
        baseline = self._baselines.get(index)
        if baseline is not None:
            baseline.results.setdefault(loop.endpoint, message)
            baseline.waiting.discard(loop.endpoint)
            return
        if task.kind == "baseline":
            return
        self._tasks.pop(index, None)
        self._delivered.add(index)
        short, full = self._law_traces_of(loop, task, message)
        companions = self._take_companions(loop, index)
        self._ready.append(
            Completed(index, message.result, short, full, loop.endpoint, companions, message.result_id)
        )

    def _law_traces_of(
        self, loop: _Loop, task: EvaluationTask, message: Any
    ) -> tuple[TraceBlob | None, TraceBlob | None]:
        """The law's traces: from the loop's HDF5 file in place when on this host, else over the protocol."""
        ref = message.result.trace_ref
        if ref is None or Path(ref).is_file():
            return _law_traces(message.result, task)
        import tempfile

        from learner.client import LoopClientError

        with tempfile.TemporaryDirectory(prefix="lgpc-trace-") as folder:
            try:
                fetched = loop.client.fetch_trace(message.result_id, Path(folder) / Path(ref).name)
            except LoopClientError as exc:
                self._log.warning("trace_fetch_failed", endpoint=loop.endpoint, result_id=message.result_id,
                                  reason=str(exc))
                return None, None
            return _law_traces(message.result, task, fetched)

    def _take_companions(self, loop: _Loop, index: int) -> tuple[Companion, ...]:
        """Baselines this loop measured on its own since its last delivered result."""
        taken = tuple(Companion(loop.endpoint, result, result_id) for result_id, result in loop.companions)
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
            others = tuple(
                Companion(loop.endpoint, baseline.results[loop.endpoint].result,
                          baseline.results[loop.endpoint].result_id)
                for loop in order[1:]
            )
            trace = None
            if first.unforced_cp is not None:
                payload = first.unforced_cp
                cp = np.frombuffer(payload.data, dtype=np.float32).reshape(payload.shape).T
                trace = encode_trace(cp, None, 0, baseline.task.trace_compression)
            companions = self._take_companions(order[0], index) + others
            self._ready.append(
                Completed(index, first.result, trace, None, order[0].endpoint, companions, first.result_id)
            )
            self._tasks.pop(index, None)
            self._delivered.add(index)


def _law_traces(
    result: EvaluationResult, task: EvaluationTask, path: Path | None = None
) -> tuple[TraceBlob | None, TraceBlob | None]:
    """The short and full traces of a law's window from the loop's HDF5 file (``path``: a fetched copy)."""
    source = path if path is not None else result.trace_ref
    if source is None or not Path(source).is_file():
        return None, None
    import h5py

    with h5py.File(source, "r") as handle:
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
