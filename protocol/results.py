"""What one evaluation reports; the loop and the batch evaluator both produce exactly this."""

from __future__ import annotations

from datetime import datetime
from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field

from protocol.constants import N_VALVE_LINES

NonNegative = Annotated[float, Field(ge=0)]


class TimingStats(BaseModel):
    """Tick timing of the window: wake lateness and compute time, missed deadlines."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    clock: Literal["hardware", "software", "unpaced"]
    ticks: int = Field(ge=0)
    lateness_p50_us: NonNegative = 0.0
    lateness_p99_us: NonNegative = 0.0
    lateness_p999_us: NonNegative = 0.0
    lateness_max_us: NonNegative = 0.0
    compute_p50_us: NonNegative = 0.0
    compute_p99_us: NonNegative = 0.0
    compute_max_us: NonNegative = 0.0
    missed_deadlines: int = Field(0, ge=0)
    late_samples: int = Field(0, ge=0)
    realtime_granted: bool = False


class EvaluationResult(BaseModel):
    """One evaluation of a law (or of valves OFF, for a baseline) over its window."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    kind: Literal["law", "baseline", "replay"] = "law"
    law_hash: str
    j: float | None = Field(description="mean Cp with the law / mean Cp of the baseline; None for a baseline")
    mean_cp: float
    mean_cp_per_tap: list[float] = Field(default_factory=list)
    baseline_mean_cp: float | None = None
    baseline_id: str | None = None
    window_s: float = Field(gt=0)
    window_samples: int = Field(gt=0)
    settle_s: float = Field(ge=0)
    rest_s: float = Field(ge=0)
    duty_cycle: list[float] = Field(min_length=N_VALVE_LINES, max_length=N_VALVE_LINES)
    switch_count: list[int] = Field(min_length=N_VALVE_LINES, max_length=N_VALVE_LINES)
    nan_holds: int = Field(ge=0)
    guard_deferrals: int = Field(ge=0)
    timing: TimingStats
    valid: bool = True
    invalid_reasons: list[str] = Field(default_factory=list)
    q_pa: float
    calibration_hash: str
    started_utc: datetime
    first_sample_index: int = Field(ge=0)
    software_version: str
    daq: str = Field(description="sim, nidaqmx or batch")
    seed: int | None = None
    trace_ref: str | None = None
    diagnostics: dict[str, float] = Field(
        default_factory=dict, description="plant energetics in simulation: c_mu, drag_coefficient, ..."
    )
