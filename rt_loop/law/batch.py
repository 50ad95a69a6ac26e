"""Unpaced evaluation: the tick kernel and the simulated plant in one numba loop, no Python per tick.

Timeline (protocol.timeline; ARCHITECTURE.md, "Evaluations and the cost"), from the plant's initial state:
rest (valves OFF, the OFF law ticking so the moving averages fill) -> the law runs, k = 0
at its first sample -> settle (excluded from J) -> window (J accumulated) -> the law stops:
OFF through the guard (the OFF law runs until every line is OFF). The command the kernel
computes from sample k is handed to the plant at step k + 1 (the DAQ's output latch); the
plant adds its 2-sample valve delay. The kernel's calibration is the identity, so it reads
the plant's recorded Cp directly. A baseline is the same timeline with the OFF law.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from datetime import UTC, datetime
from typing import Literal, Protocol

import numpy as np
from numpy.typing import NDArray

from protocol.law import LawSpec
from protocol.results import EvaluationResult, TimingStats
from protocol.timeline import PhaseTicks, seconds_to_ticks
from protocol.version import SOFTWARE_VERSION
from rt_loop.law._jit import kernel_jit, kernel_jit_inline
from rt_loop.law.compile import OFF_LAW, CompiledLaw, compile_law
from rt_loop.law.kernel import WindowStats, new_state, tick, window_stats
from sim_plant import keep_alive
from sim_plant import layout as PL
from sim_plant.config import N_EDGES, N_TAPS, PlantConfig
from sim_plant.energetics import energetics
from sim_plant.model import plant_step
from sim_plant.plant import Plant, new_plant_state
from sim_plant.state import PlantState

BATCH_CALIBRATION_HASH = "identity-cp"
"""Batch mode feeds the plant's Cp to the kernel unchanged (scale 1, bias 0)."""
DEFAULT_Q_PA = 137.8
"""0.5 rho U^2 at 15 m/s: the dynamic pressure a batch result reports (no volts involved)."""
MAX_STOP_TICKS = 16

# Plant-side window accumulators of ``_evaluate``.
B_SUM_M = 0
B_SUM_V3 = 1
B_SUM_P0 = 2
B_STOP_TICKS = 3
N_BACC = 4


class TimelineLike(Protocol):
    """Anything with the four durations (learner.evaluators.base.Timeline fits)."""

    @property
    def rest_s(self) -> float: ...
    @property
    def settle_s(self) -> float: ...
    @property
    def window_s(self) -> float: ...
    @property
    def baseline_window_s(self) -> float: ...


@dataclass(frozen=True)
class Timeline:
    """Durations of one evaluation in simulated seconds (defaults: the simulation's policy)."""

    rest_s: float = 1.0
    settle_s: float = 0.5
    window_s: float = 10.0
    baseline_window_s: float = 10.0

    def __post_init__(self) -> None:
        for name in ("rest_s", "settle_s"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"{name} = {getattr(self, name)}; it must be >= 0 s")
        for name in ("window_s", "baseline_window_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} = {getattr(self, name)}; it must be > 0 s")


@dataclass(frozen=True)
class BatchTrace:
    """Every sample of one evaluation: recorded Cp, the lines the kernel output, plant diagnostics.

    ``lines[n]`` is what the kernel computed from sample n (handed to the plant at n + 1).
    Phases: ``[0, law_start)`` rest, ``[law_start, window_start)`` settle,
    ``[window_start, window_end)`` window, ``[window_end, n)`` stop (OFF through the guard).
    """

    cp: NDArray[np.float64]
    lines: NDArray[np.uint8]
    diag: NDArray[np.float64]
    law_start: int
    window_start: int
    window_end: int

    def column(self, name: str) -> NDArray[np.float64]:
        """One plant diagnostic by name (sim_plant.layout.DIAG_NAMES)."""
        return self.diag[:, PL.DIAG_NAMES.index(name)]


@dataclass(frozen=True)
class BatchEvaluation:
    """The result of one unpaced evaluation and, on request, its trace."""

    result: EvaluationResult
    trace: BatchTrace | None = None


@kernel_jit_inline
def _record(
    row: int,
    y: NDArray[np.float64],
    u_out: NDArray[np.uint8],
    diag: NDArray[np.float64],
    cp_trace: NDArray[np.float64],
    line_trace: NDArray[np.uint8],
    diag_trace: NDArray[np.float64],
) -> None:
    """Copy one sample into the trace arrays if ``row`` falls inside them."""
    if 0 <= row < cp_trace.shape[0]:
        for i in range(16):
            cp_trace[row, i] = y[i]
        for e in range(4):
            line_trace[row, e] = u_out[e]
        for j in range(PL.N_DIAG):
            diag_trace[row, j] = diag[j]


@kernel_jit
def _evaluate(
    plant: PlantState,
    law_i: NDArray[np.int32],
    law_f: NDArray[np.float64],
    off_i: NDArray[np.int32],
    off_f: NDArray[np.float64],
    kf: NDArray[np.float64],
    ki: NDArray[np.int64],
    n_rest: int,
    n_settle: int,
    n_window: int,
    bacc: NDArray[np.float64],
    cp_trace: NDArray[np.float64],
    line_trace: NDArray[np.uint8],
    diag_trace: NDArray[np.float64],
    trace_first: int,
) -> None:
    """Rest -> law (settle, window) -> stop, plant step then kernel tick per sample.

    Sample n is recorded at row n - trace_first of the trace arrays when that row exists.
    """
    latch = plant.latch
    y = plant.cp
    diag = plant.diag
    u_out = np.zeros(4, dtype=np.uint8)
    n = 0
    for k in range(n_rest):
        plant_step(plant)
        tick(off_i, off_f, kf, ki, y, k, False, u_out)
        for e in range(4):
            latch[e] = u_out[e]
        _record(n - trace_first, y, u_out, diag, cp_trace, line_trace, diag_trace)
        n += 1
    for k in range(n_settle + n_window):
        plant_step(plant)
        in_window = k >= n_settle
        tick(law_i, law_f, kf, ki, y, k, in_window, u_out)
        for e in range(4):
            latch[e] = u_out[e]
        if in_window:
            bacc[B_SUM_M] += diag[PL.D_M]
            bacc[B_SUM_V3] += diag[PL.D_V3]
            bacc[B_SUM_P0] += diag[PL.D_P0]
        _record(n - trace_first, y, u_out, diag, cp_trace, line_trace, diag_trace)
        n += 1
    k = n_settle + n_window
    stops = 0
    while stops < MAX_STOP_TICKS:
        if latch[0] == 0 and latch[1] == 0 and latch[2] == 0 and latch[3] == 0:
            break
        plant_step(plant)
        tick(off_i, off_f, kf, ki, y, k, False, u_out)
        for e in range(4):
            latch[e] = u_out[e]
        _record(n - trace_first, y, u_out, diag, cp_trace, line_trace, diag_trace)
        n += 1
        k += 1
        stops += 1
    bacc[B_STOP_TICKS] = stops
    keep_alive(
        plant,
        law_i,
        law_f,
        off_i,
        off_f,
        kf,
        ki,
        bacc,
        cp_trace,
        line_trace,
        diag_trace,
        latch,
        u_out,
        y,
        diag,
    )


def _run(
    law: CompiledLaw,
    seed: int,
    rest_s: float,
    settle_s: float,
    window_s: float,
    config: PlantConfig,
    record_trace: bool,
    trace_window_samples: int | None = None,
) -> tuple[NDArray[np.float64], WindowStats, BatchTrace | None, int, int, float]:
    phases = PhaseTicks.from_seconds(rest_s, settle_s, window_s, config.sample_rate_hz)
    n_rest, n_settle, n_window = phases.rest, phases.settle, phases.window
    plant = new_plant_state(config, seed, law.n_outputs == N_EDGES)
    state = new_state()
    bacc = np.zeros(N_BACC, dtype=np.float64)
    n_total = n_rest + n_settle + n_window + MAX_STOP_TICKS if record_trace else 0
    trace_first = 0
    partial = record_trace and trace_window_samples is not None
    if partial:
        assert trace_window_samples is not None
        if trace_window_samples <= 0:
            raise ValueError(f"trace_window_samples = {trace_window_samples}; give a positive number")
        trace_first = phases.window_start
        n_total = min(trace_window_samples, n_window)
    cp_trace = np.zeros((n_total, N_TAPS), dtype=np.float64)
    line_trace = np.zeros((n_total, N_EDGES), dtype=np.uint8)
    diag_trace = np.zeros((n_total, PL.N_DIAG), dtype=np.float64)
    started = time.perf_counter()
    _evaluate(
        plant,
        law.law_i,
        law.law_f,
        OFF_LAW.law_i,
        OFF_LAW.law_f,
        state.f,
        state.i,
        n_rest,
        n_settle,
        n_window,
        bacc,
        cp_trace,
        line_trace,
        diag_trace,
        trace_first,
    )
    wall_s = time.perf_counter() - started
    trace = None
    if partial:
        trace = BatchTrace(
            cp=cp_trace, lines=line_trace, diag=diag_trace, law_start=0, window_start=0, window_end=n_total
        )
    elif record_trace:
        used = phases.window_end + int(bacc[B_STOP_TICKS])
        trace = BatchTrace(
            cp=cp_trace[:used],
            lines=line_trace[:used],
            diag=diag_trace[:used],
            law_start=phases.law_start,
            window_start=phases.window_start,
            window_end=phases.window_end,
        )
    return bacc, window_stats(state), trace, phases.window_start, n_window, wall_s


def _result(
    kind: Literal["law", "baseline"],
    law: CompiledLaw,
    seed: int,
    rest_s: float,
    settle_s: float,
    window_s: float,
    config: PlantConfig,
    record_trace: bool,
    baseline_mean_cp: float | None,
    baseline_id: str | None,
    q_pa: float,
    trace_window_samples: int | None = None,
) -> BatchEvaluation:
    started_utc = datetime.now(UTC)
    bacc, stats, trace, first_window_sample, n_window, wall_s = _run(
        law, seed, rest_s, settle_s, window_s, config, record_trace, trace_window_samples
    )
    ticks = stats.window_ticks
    mean_cp = stats.mean_cp
    j = None if baseline_mean_cp is None else mean_cp / baseline_mean_cp
    m = float(bacc[B_SUM_M]) / ticks
    v3 = float(bacc[B_SUM_V3]) / ticks
    diagnostics = energetics(config, j if j is not None else 1.0, m, v3)
    diagnostics["mean_p0_bar"] = float(bacc[B_SUM_P0]) / ticks
    diagnostics["wall_time_ms"] = wall_s * 1e3
    diagnostics["stop_ticks"] = float(bacc[B_STOP_TICKS])
    reasons = []
    if stats.nonfinite_ticks:
        reasons.append(f"non-finite Cp in {stats.nonfinite_ticks} window ticks")
    if stats.saturated_ticks:
        reasons.append(f"saturated sensor in {stats.saturated_ticks} window ticks")
    result = EvaluationResult(
        kind=kind,
        law_hash=law.law_hash,
        j=j,
        mean_cp=mean_cp,
        mean_cp_per_tap=stats.mean_cp_per_tap,
        baseline_mean_cp=baseline_mean_cp,
        baseline_id=baseline_id,
        window_s=n_window * config.dt_s,
        window_samples=ticks,
        settle_s=settle_s,
        rest_s=rest_s,
        duty_cycle=stats.duty_cycle,
        switch_count=stats.switch_count,
        nan_holds=stats.nan_holds,
        guard_deferrals=stats.guard_deferrals,
        timing=TimingStats(clock="unpaced", ticks=ticks),
        valid=not reasons,
        invalid_reasons=reasons,
        q_pa=q_pa,
        calibration_hash=BATCH_CALIBRATION_HASH,
        started_utc=started_utc,
        first_sample_index=first_window_sample,
        software_version=SOFTWARE_VERSION,
        daq="batch",
        seed=seed,
        diagnostics=diagnostics,
    )
    return BatchEvaluation(result=result, trace=trace)


def evaluate_law(
    spec: LawSpec | CompiledLaw,
    seed: int,
    timeline: TimelineLike | None = None,
    baseline_mean_cp: float | None = None,
    plant_config: PlantConfig | None = None,
    record_trace: bool = False,
    baseline_id: str | None = None,
    q_pa: float = DEFAULT_Q_PA,
    trace_window_samples: int | None = None,
) -> BatchEvaluation:
    """One unpaced evaluation of a law on a fresh plant seeded with ``seed``.

    J = window mean Cp / ``baseline_mean_cp`` (None leaves J unset). A 4-output law runs
    the plant in multiple-input mode, a 1-output law in the single-input fast path.
    With ``trace_window_samples`` the trace holds only the first that many window samples
    (cheaper than the whole timeline when only a short trace is kept).
    """
    law = spec if isinstance(spec, CompiledLaw) else compile_law(spec)
    t = timeline if timeline is not None else Timeline()
    config = plant_config if plant_config is not None else PlantConfig()
    if baseline_mean_cp is not None and not (np.isfinite(baseline_mean_cp) and baseline_mean_cp != 0.0):
        raise ValueError(f"baseline_mean_cp = {baseline_mean_cp!r}; J needs a finite, non-zero baseline")
    return _result(
        "law",
        law,
        seed,
        t.rest_s,
        t.settle_s,
        t.window_s,
        config,
        record_trace,
        baseline_mean_cp,
        baseline_id,
        q_pa,
        trace_window_samples,
    )


def measure_baseline(
    seed: int,
    timeline: TimelineLike | None = None,
    plant_config: PlantConfig | None = None,
    record_trace: bool = False,
    q_pa: float = DEFAULT_Q_PA,
    trace_window_samples: int | None = None,
) -> BatchEvaluation:
    """The unforced reference: the same timeline with valves OFF, window ``baseline_window_s``."""
    t = timeline if timeline is not None else Timeline()
    config = plant_config if plant_config is not None else PlantConfig()
    return _result(
        "baseline",
        OFF_LAW,
        seed,
        t.rest_s,
        t.settle_s,
        t.baseline_window_s,
        config,
        record_trace,
        None,
        None,
        q_pa,
        trace_window_samples,
    )


def unforced_trace(
    seed: int, n_samples: int, plant_config: PlantConfig | None = None, warmup_s: float = 1.0
) -> NDArray[np.float64]:
    """Recorded Cp (n_samples x 16) with valves OFF, after ``warmup_s`` discarded (pre-evaluation)."""
    if n_samples < 0:
        raise ValueError(f"n_samples = {n_samples}; give a non-negative number of samples")
    config = plant_config if plant_config is not None else PlantConfig()
    plant = Plant(config, seed=seed)
    plant.run_unforced(seconds_to_ticks(warmup_s, config.sample_rate_hz, "warmup_s"))
    return plant.run_unforced(n_samples).cp
