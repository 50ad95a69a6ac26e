"""From a finished job's window statistics and timing to the ``EvaluationResult`` it reports.

A result is invalid (the learner re-runs it instead of ranking it) when its window had more
missed deadlines than allowed, late samples, a non-finite or saturated sensor, DAQ errors,
a fault, was cut short, or (for a law) no valid baseline to divide by.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from datetime import UTC, datetime

import numpy as np

from protocol.messages import ArrayPayload
from protocol.results import EvaluationResult
from protocol.version import SOFTWARE_VERSION
from rt_loop.daemon.jobs import Job
from rt_loop.daemon.timing import Histogram, timing_stats
from rt_loop.law.kernel import WindowStats


@dataclass(frozen=True)
class BaselineRef:
    """The baseline later laws divide by: its result id and mean Cp."""

    result_id: str
    mean_cp: float


@dataclass(frozen=True)
class ResultContext:
    """Loop-wide facts every result carries."""

    clock: str
    realtime_granted: bool
    max_missed_per_window: int
    rate_hz: int
    calibration_hash: str
    daq: str
    seed: int | None
    baseline: BaselineRef | None
    diagnostics: dict[str, float] = field(default_factory=dict)


def invalid_reasons(job: Job, stats: WindowStats, context: ResultContext) -> list[str]:
    """Why the window cannot be ranked (empty when it is valid)."""
    reasons: list[str] = []
    if job.window_missed > context.max_missed_per_window:
        reasons.append(
            f"{job.window_missed} missed deadlines in the window "
            f"(max_missed_per_window = {context.max_missed_per_window})"
        )
    if job.late_samples:
        reasons.append(f"{job.late_samples} late samples reported by the DAQ")
    if stats.nonfinite_ticks:
        reasons.append(f"{stats.nonfinite_ticks} ticks with a non-finite sensor value")
    if stats.saturated_ticks:
        reasons.append(f"{stats.saturated_ticks} ticks with a saturated sensor")
    if job.daq_errors:
        reasons.append(f"{job.daq_errors} DAQ read errors")
    if stats.window_ticks < job.window_ticks:
        reasons.append(f"window cut short: {stats.window_ticks} of {job.window_ticks} samples")
    reasons.extend(job.notes)
    return reasons


def build_result(
    job: Job,
    stats: WindowStats,
    context: ResultContext,
    lateness: Histogram,
    compute: Histogram,
    *,
    trace_ref: str | None,
) -> tuple[EvaluationResult, ArrayPayload | None]:
    """The job's EvaluationResult and, for a baseline, the unforced Cp trace of its window start."""
    reasons = invalid_reasons(job, stats, context)
    baseline = context.baseline
    j: float | None = None
    baseline_mean: float | None = None
    baseline_id: str | None = None
    if job.kind != "baseline":
        if baseline is None or baseline.mean_cp == 0.0 or not math.isfinite(baseline.mean_cp):
            reasons.append("no valid baseline to divide by")
        else:
            baseline_mean = baseline.mean_cp
            baseline_id = baseline.result_id
            j = stats.mean_cp / baseline.mean_cp
    timing = timing_stats(
        context.clock,
        stats.window_ticks,
        lateness,
        compute,
        job.window_missed,
        job.late_samples,
        context.realtime_granted,
    )
    result = EvaluationResult(
        kind=job.kind,
        law_hash=job.law_hash,
        j=j,
        mean_cp=stats.mean_cp,
        mean_cp_per_tap=stats.mean_cp_per_tap,
        baseline_mean_cp=baseline_mean,
        baseline_id=baseline_id,
        window_s=max(stats.window_ticks, 1) / context.rate_hz,
        window_samples=max(stats.window_ticks, 1),
        settle_s=job.settle_ticks / context.rate_hz,
        rest_s=max(job.rest_s, 0.0),
        duty_cycle=stats.duty_cycle,
        switch_count=stats.switch_count,
        nan_holds=stats.nan_holds,
        guard_deferrals=stats.guard_deferrals,
        timing=timing,
        valid=not reasons,
        invalid_reasons=reasons,
        q_pa=job.q_pa,
        calibration_hash=context.calibration_hash,
        started_utc=job.started_utc or datetime.now(UTC),
        first_sample_index=max(job.first_sample_index, 0),
        software_version=SOFTWARE_VERSION,
        daq=context.daq,
        seed=context.seed,
        trace_ref=trace_ref,
        diagnostics=context.diagnostics,
    )
    unforced = None
    if job.unforced is not None and job.unforced.n:
        data = job.unforced.cp_channels_first().astype("<f4")
        unforced = ArrayPayload(dtype="float32", shape=list(data.shape), data=data.tobytes())
    return result, unforced


def unforced_array(payload: ArrayPayload) -> np.ndarray:
    """The 16 x N float32 array of a baseline's ``unforced_cp``."""
    return np.frombuffer(payload.data, dtype="<f4").reshape(payload.shape)


__all__ = ["BaselineRef", "ResultContext", "build_result", "invalid_reasons", "unforced_array"]
