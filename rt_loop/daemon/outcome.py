"""From a finished job's window report and its samples to the ``EvaluationResult`` it reports.

The tick thread reports a window's counters and kernel statistics (``WindowReport``, from
its ``window_done`` frame); the companion adds the timing histograms and the unforced Cp it
collected from the sample ring.

A result is invalid (the learner re-runs it instead of ranking it) when its window missed
deadlines beyond the ``MissPolicy`` (a rate per 10^4 ticks and a longest run of late ticks,
or an absolute count when ``max_missed_per_window`` is set), had late samples, a
non-finite or saturated sensor, DAQ errors, a fault, was cut short, or (for a law) no
valid baseline to divide by.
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
from rt_loop.daemon.miss_policy import MissPolicy
from rt_loop.daemon.timing import Histogram, timing_stats
from rt_loop.law import layout as L
from rt_loop.law.kernel import KernelState, WindowStats, window_stats


@dataclass(frozen=True)
class WindowReport:
    """What the tick thread knows of a finished window (its ``window_done`` frame)."""

    seq: int
    eval_id: str
    last_k: int
    stats: WindowStats
    window_missed: int
    late_samples: int
    daq_errors: int
    rest_s: float
    q_pa: float
    started_unix: float
    first_sample_index: int
    notes: list[str]


def stats_from_accumulators(acc_f: bytes, acc_i: bytes) -> WindowStats:
    """``kernel.window_stats`` of the raw accumulator slices a ``window_done`` frame carries."""
    state = KernelState(f=np.zeros(L.F_SIZE, dtype=np.float64), i=np.zeros(L.I_SIZE, dtype=np.int64))
    state.f[L.F_ACC_MEAN : L.F_ACC_END] = np.frombuffer(acc_f, dtype=np.float64)
    state.i[L.I_WINDOW_TICKS : L.I_ACC_END] = np.frombuffer(acc_i, dtype=np.int64)
    return window_stats(state)


def report_from_frame(frame: dict[str, object]) -> WindowReport:
    """The WindowReport of a ``window_done`` frame; with a Pitot channel, q is the window's mean."""
    stats = stats_from_accumulators(frame["acc_f"], frame["acc_i"])  # type: ignore[arg-type]
    return WindowReport(
        seq=int(frame["seq"]),  # type: ignore[call-overload]
        eval_id=str(frame["eval_id"]),
        last_k=int(frame["last_k"]),  # type: ignore[call-overload]
        stats=stats,
        window_missed=int(frame["window_missed"]),  # type: ignore[call-overload]
        late_samples=int(frame["late_samples"]),  # type: ignore[call-overload]
        daq_errors=int(frame["daq_errors"]),  # type: ignore[call-overload]
        rest_s=float(frame["rest_s"]),  # type: ignore[arg-type]
        q_pa=stats.q_window_pa if stats.q_window_pa is not None else float(frame["q_pa"]),  # type: ignore[arg-type]
        started_unix=float(frame["started_unix"]),  # type: ignore[arg-type]
        first_sample_index=int(frame["first_sample_index"]),  # type: ignore[call-overload]
        notes=[str(n) for n in frame["notes"]],  # type: ignore[attr-defined]
    )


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
    miss_policy: MissPolicy
    rate_hz: int
    calibration_hash: str
    daq: str
    seed: int | None
    baseline: BaselineRef | None
    diagnostics: dict[str, float] = field(default_factory=dict)


def invalid_reasons(
    job: Job, report: WindowReport, context: ResultContext, longest_late_run: int = 0
) -> list[str]:
    """Why the window cannot be ranked (empty when it is valid).

    ``longest_late_run``: the window's longest run of consecutive missed deadlines (from the
    sample ring, ``JobSamples.longest_late_run``).
    """
    stats = report.stats
    reasons = context.miss_policy.violations(
        report.window_missed, stats.window_ticks, longest_late_run, context.rate_hz
    )
    if report.late_samples:
        reasons.append(f"{report.late_samples} late samples reported by the DAQ")
    if stats.nonfinite_ticks:
        reasons.append(f"{stats.nonfinite_ticks} ticks with a non-finite sensor value")
    if stats.saturated_ticks:
        reasons.append(f"{stats.saturated_ticks} ticks with a saturated sensor")
    if report.daq_errors:
        reasons.append(f"{report.daq_errors} DAQ read errors")
    if stats.window_ticks < job.window_ticks:
        reasons.append(f"window cut short: {stats.window_ticks} of {job.window_ticks} samples")
    reasons.extend(report.notes)
    return reasons


def build_result(
    job: Job,
    report: WindowReport,
    context: ResultContext,
    lateness: Histogram,
    compute: Histogram,
    *,
    trace_ref: str | None,
    unforced_cp: np.ndarray | None = None,
    longest_late_run: int = 0,
) -> tuple[EvaluationResult, ArrayPayload | None]:
    """The job's EvaluationResult and, for a baseline, its unforced Cp (N x 16 rows) as a 16 x N payload."""
    stats = report.stats
    reasons = invalid_reasons(job, report, context, longest_late_run)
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
        report.window_missed,
        report.late_samples,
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
        rest_s=max(report.rest_s, 0.0),
        duty_cycle=stats.duty_cycle,
        switch_count=stats.switch_count,
        nan_holds=stats.nan_holds,
        guard_deferrals=stats.guard_deferrals,
        timing=timing,
        valid=not reasons,
        invalid_reasons=reasons,
        q_pa=report.q_pa,
        calibration_hash=context.calibration_hash,
        started_utc=datetime.fromtimestamp(report.started_unix, UTC)
        if report.started_unix
        else datetime.now(UTC),
        first_sample_index=max(report.first_sample_index, 0),
        software_version=SOFTWARE_VERSION,
        daq=context.daq,
        seed=context.seed,
        trace_ref=trace_ref,
        diagnostics=context.diagnostics,
    )
    unforced = None
    if unforced_cp is not None and unforced_cp.shape[0]:
        data = np.ascontiguousarray(unforced_cp.T).astype("<f4")
        unforced = ArrayPayload(dtype="float32", shape=list(data.shape), data=data.tobytes())
    return result, unforced


def unforced_array(payload: ArrayPayload) -> np.ndarray:
    """The 16 x N float32 array of a baseline's ``unforced_cp``."""
    return np.frombuffer(payload.data, dtype="<f4").reshape(payload.shape)


__all__ = [
    "BaselineRef",
    "MissPolicy",
    "ResultContext",
    "WindowReport",
    "build_result",
    "invalid_reasons",
    "report_from_frame",
    "unforced_array",
]
