"""Turning an accepted ``evaluate``/``baseline`` request into a ``Job`` the loop can run.

Everything a request can get wrong is checked here, before the job is queued: the law
compiles and reads only the rig's feedback taps, a replay is whole 0/1 rows, durations are
within the loop's limits. A failed check raises ``JobRejectedError`` with its protocol code.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from protocol.errors import ErrorCode
from protocol.inputs import InputKind, parse_input
from protocol.messages import Baseline, Evaluate, RequestId, replay_ticks
from protocol.timeline import seconds_to_ticks
from rt_loop.daemon.config import LoopConfig
from rt_loop.law.compile import OFF_LAW, CompiledLaw, compile_law
from rt_loop.law.replay import REPLAY_LAW, commands_from_bytes

DEFAULT_UNFORCED_S = 1.0
"""Seconds of unforced Cp a baseline returns inline when the request names none."""


class JobRejectedError(Exception):
    """A request the loop turns down; ``code`` goes into the ``rejected`` reply."""

    def __init__(self, code: ErrorCode, message: str) -> None:
        super().__init__(message)
        self.code = code
        self.message = message


@dataclass
class Job:
    """An accepted evaluation, baseline or replay, as the companion keeps it (the loop: ``QueuedJob``)."""

    kind: str
    eval_id: str
    request_id: RequestId
    compiled: CompiledLaw
    law_hash: str
    settle_ticks: int
    window_ticks: int
    record_trace: bool
    unforced_ticks: int = 0
    replay: NDArray[np.uint8] | None = None
    seq: int = 0

    @property
    def runs_valves(self) -> bool:
        """False for a baseline (valves OFF throughout)."""
        return self.kind != "baseline"


def _window(value: float | None, default: float, config: LoopConfig, rate_hz: int, what: str) -> int:
    seconds = default if value is None else value
    if seconds > config.max_window_s:
        raise JobRejectedError(
            ErrorCode.OUT_OF_RANGE,
            f"{what} window_s = {seconds} exceeds the loop's max_window_s = {config.max_window_s}",
        )
    ticks = seconds_to_ticks(seconds, rate_hz)
    if ticks < 1:
        raise JobRejectedError(
            ErrorCode.OUT_OF_RANGE, f"{what} window_s = {seconds} is shorter than one sample"
        )
    return ticks


def _settle(value: float | None, config: LoopConfig, rate_hz: int) -> int:
    seconds = config.settle_s if value is None else value
    if seconds > config.max_window_s:
        raise JobRejectedError(
            ErrorCode.OUT_OF_RANGE,
            f"settle_s = {seconds} exceeds the loop's max_window_s = {config.max_window_s}",
        )
    return seconds_to_ticks(seconds, rate_hz)


def check_inputs(compiled: CompiledLaw, feedback_sensors: list[int]) -> None:
    """Raise JobRejectedError when the effective law reads a tap outside ``feedback_sensors``."""
    allowed = set(feedback_sensors)
    lacking = []
    for name in compiled.inputs_read:
        binding = parse_input(name)
        if binding.kind is not InputKind.HARMONIC and binding.sensor + 1 not in allowed:
            lacking.append(name)
    if lacking:
        raise JobRejectedError(
            ErrorCode.INPUT_UNAVAILABLE,
            f"the law reads {', '.join(lacking)}; this rig offers taps {feedback_sensors} for feedback "
            "(and harmonics h1..h9)",
        )


def evaluate_job(request: Evaluate, config: LoopConfig, rate_hz: int) -> Job:
    """A law or replay job from a validated ``evaluate`` request."""
    settle = _settle(request.settle_s, config, rate_hz)
    window = _window(request.window_s, config.window_s, config, rate_hz, "evaluate")
    if request.law is not None:
        try:
            compiled = compile_law(request.law)
        except ValueError as exc:
            raise JobRejectedError(ErrorCode.INVALID_LAW, str(exc)) from None
        check_inputs(compiled, config.feedback_sensors)
        return Job(
            "law",
            request.eval_id,
            request.id,
            compiled,
            compiled.law_hash,
            settle,
            window,
            request.record_trace,
        )
    data = request.replay or b""
    try:
        n = replay_ticks(data)
    except ValueError as exc:
        raise JobRejectedError(ErrorCode.INVALID_REPLAY, str(exc)) from None
    limit = max_replay_ticks(config, rate_hz)
    if n > limit:
        raise JobRejectedError(
            ErrorCode.INVALID_REPLAY, f"replay of {n} ticks exceeds the loop's limit of {limit}"
        )
    digest = "replay-" + hashlib.sha256(data).hexdigest()[:25]
    return Job(
        "replay",
        request.eval_id,
        request.id,
        REPLAY_LAW,
        digest,
        settle,
        window,
        request.record_trace,
        replay=commands_from_bytes(data),
    )


def baseline_job(request: Baseline, config: LoopConfig, rate_hz: int) -> Job:
    """A valves-OFF job from a validated ``baseline`` request (window at least ``min_baseline_window_s``)."""
    default = max(config.window_s, config.min_baseline_window_s)
    window = _window(request.window_s, default, config, rate_hz, "baseline")
    if window < seconds_to_ticks(config.min_baseline_window_s, rate_hz):
        raise JobRejectedError(
            ErrorCode.OUT_OF_RANGE,
            f"baseline window_s = {request.window_s} is below the loop's min_baseline_window_s = "
            f"{config.min_baseline_window_s} (the architecture asks T_baseline >= 10 s on the rig)",
        )
    unforced = window if request.trace_s is None else seconds_to_ticks(request.trace_s, rate_hz)
    if request.trace_s is None:
        unforced = min(window, seconds_to_ticks(DEFAULT_UNFORCED_S, rate_hz))
    if unforced > window:
        raise JobRejectedError(
            ErrorCode.OUT_OF_RANGE, f"trace_s = {request.trace_s} exceeds the baseline window"
        )
    settle = _settle(request.settle_s, config, rate_hz)
    return Job(
        "baseline",
        request.eval_id,
        request.id,
        OFF_LAW,
        OFF_LAW.law_hash,
        settle,
        window,
        request.record_trace,
        unforced_ticks=unforced,
    )


def max_replay_ticks(config: LoopConfig, rate_hz: int) -> int:
    """The longest replay sequence accepted: one max window, and what fits in a message."""
    return min(math.ceil(config.max_window_s * rate_hz), config.max_message_bytes // 4)


__all__ = [
    "Job",
    "JobRejectedError",
    "baseline_job",
    "check_inputs",
    "evaluate_job",
    "max_replay_ticks",
]
