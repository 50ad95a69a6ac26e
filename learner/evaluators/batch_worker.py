"""Runs evaluation tasks on the simulated plant, unpaced (rt_loop.law.batch): the batch back ends' work.

The same function runs in-process, in pool workers and on Dask workers; it depends on the
task only (its seed included), so every back end gives the same result for the same task.
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import lru_cache
from typing import Any

from learner.evaluators.base import Completed, EvaluationTask
from learner.traces import TraceBlob, encode_trace


@lru_cache(maxsize=16)
def _plant_config(overrides_key: tuple[tuple[str, Any], ...]) -> Any:
    from sim_plant.config import PlantConfig

    return PlantConfig().with_overrides(**dict(overrides_key))


def _overrides_key(overrides: dict[str, Any]) -> tuple[tuple[str, Any], ...]:
    return tuple(sorted((k, tuple(v) if isinstance(v, list) else v) for k, v in overrides.items()))


def run_task(task: EvaluationTask) -> Completed:
    """One task through ``rt_loop.law.batch``; traces cut from the window and compressed here."""
    from rt_loop.law import batch

    config = _plant_config(_overrides_key(task.plant_overrides))
    record = task.short_trace_samples > 0 or task.full_trace
    partial = None if task.full_trace or not record else task.short_trace_samples
    if task.kind == "baseline":
        evaluation = batch.measure_baseline(
            task.seed, task.timeline, config, record_trace=record, trace_window_samples=partial
        )
    else:
        assert task.law is not None
        baseline = task.baseline
        evaluation = batch.evaluate_law(
            task.law,
            task.seed,
            task.timeline,
            baseline_mean_cp=None if baseline is None else baseline.mean_cp,
            plant_config=config,
            record_trace=record,
            baseline_id=None if baseline is None else baseline.baseline_id,
            trace_window_samples=partial,
        )
    short: TraceBlob | None = None
    full: TraceBlob | None = None
    trace = evaluation.trace
    if trace is not None:
        start, end = trace.window_start, trace.window_end
        if task.short_trace_samples > 0:
            stop = min(end, start + task.short_trace_samples)
            short = encode_trace(trace.cp[start:stop], trace.lines[start:stop], start, task.trace_compression)
        if task.full_trace:
            full = encode_trace(trace.cp[start:end], trace.lines[start:end], start, task.trace_compression)
    return Completed(task.index, evaluation.result, short, full, "batch")


def run_tasks(tasks: Sequence[EvaluationTask]) -> list[Completed]:
    """Several tasks in one call (one pool or Dask task carries many short evaluations)."""
    return [run_task(task) for task in tasks]


def warm_up() -> int:
    """Compile (or load from numba's cache) the batch kernels once per worker process."""
    import os

    from learner.evaluators.base import Timeline
    from rt_loop.law import batch
    from rt_loop.law.compile import OFF_SPEC

    timeline = Timeline(settle_s=0.0, window_s=0.001, rest_s=0.0, baseline_window_s=0.001)
    batch.measure_baseline(0, timeline, record_trace=True)
    batch.evaluate_law(OFF_SPEC, 0, timeline, baseline_mean_cp=-0.2)
    four = OFF_SPEC.model_copy(update={"n_outputs": 4})
    batch.evaluate_law(four, 0, timeline, baseline_mean_cp=-0.2)
    return os.getpid()
