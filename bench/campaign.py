"""Campaign benchmark: a 5-generation SIMFF campaign of 50 with the paper's re-evaluations.

In-process, through a 2-worker pool and through a loop process (simulated DAQ, unpaced),
JIT cache warm and start-up times excluded (printed apart). Learner overhead per
generation = generation wall time minus time waiting on the evaluator, expression
rendering excluded (the campaigns run with rendering off; its cost is printed apart).

    python bench/campaign.py [--generations 5] [--population 50] [--seed 1] [--skip-loop] [--skip-demo]

Also the README's first command, ``lgpc demo``, run twice (the first warms numba's cache): the
second run's wall time is ``demo_wall_s``. The loop campaign's ratio to the in-process one is
``campaign_loop_over_inprocess_ratio`` (same run). CPU seconds (Linux ``/proc``), which a loaded
machine inflates less than wall times: the in-process campaign's, and the loop campaign's per
process (the loop's tick thread, its companion, the learner).
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any


def _config(population: int, generations: int) -> Any:
    from learner.config import merge_tables, validate_config
    from learner.presets import preset_data

    data = merge_tables(preset_data("SIMFF"), {"evolution": {"population": population},
                                               "stopping": {"generations": generations}})
    return validate_config(data)


def _campaign(config: Any, seed: int, path: Path, evaluator: Any) -> tuple[float, Any, Any]:
    from learner.engine import Campaign
    from learner.store import CampaignStore

    store = CampaignStore(path, durable=evaluator.durable)
    campaign = Campaign(config, seed, store, evaluator, render_expressions=False)
    started = time.perf_counter()
    result = campaign.run()
    wall = time.perf_counter() - started
    store.close()
    return wall, result, campaign


def _own_cpu_s() -> float:
    """CPU seconds (user + system) of this process so far."""
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime


def _task_cpu_s(pid: int, tid: int) -> float:
    """CPU seconds (user + system) of one thread, from /proc."""
    fields = Path(f"/proc/{pid}/task/{tid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _loop_cpu_s(pid: int) -> tuple[float, float]:
    """CPU seconds so far of the loop's tick thread (its main thread) and of its companion process(es)."""
    tick = _task_cpu_s(pid, pid)
    children = Path(f"/proc/{pid}/task/{pid}/children").read_text().split()
    companion = sum(
        _task_cpu_s(int(child), int(tid)) for child in children for tid in os.listdir(f"/proc/{child}/task")
    )
    return tick, companion


def _evaluation_ms(repeats: int) -> tuple[float, float]:
    """One SIMFF law evaluation (10 s window) as the campaign runs it, and bare."""
    from learner.evaluators.base import BaselineRef, EvaluationTask, Timeline
    from learner.evaluators.batch_worker import run_task, warm_up
    from learner.lgp import law_from_expression, literals_in_expression
    from rt_loop.law import batch

    warm_up()
    expression = "h5/h8 - 0.622"
    harmonics = [f"h{j}" for j in range(1, 10)]
    law = law_from_expression(expression, harmonics, 1, literals_in_expression(expression))
    timeline = Timeline(0.5, 10.0, 1.0, 10.0)
    task = EvaluationTask(index=0, kind="law", seed=1, timeline=timeline, law=law,
                          baseline=BaselineRef(-0.2, "bench"), short_trace_samples=2000)
    run_task(task)
    batch.evaluate_law(law, 1, timeline, baseline_mean_cp=-0.2)
    with_trace, bare = [], []
    for seed in range(repeats):
        started = time.perf_counter()
        run_task(EvaluationTask(index=seed, kind="law", seed=seed, timeline=timeline, law=law,
                                baseline=BaselineRef(-0.2, "bench"), short_trace_samples=2000))
        with_trace.append(time.perf_counter() - started)
        started = time.perf_counter()
        batch.evaluate_law(law, seed, timeline, baseline_mean_cp=-0.2)
        bare.append(time.perf_counter() - started)
    return 1e3 * statistics.median(with_trace), 1e3 * statistics.median(bare)


def _render_s(path: Path) -> tuple[float, int]:
    from learner.engine import render_pending_expressions
    from learner.store import CampaignStore

    store = CampaignStore(path)
    started = time.perf_counter()
    count = render_pending_expressions(store)
    store.close()
    return time.perf_counter() - started, count


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--generations", type=int, default=5)
    parser.add_argument("--population", type=int, default=50)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--skip-loop", action="store_true")
    parser.add_argument("--skip-demo", action="store_true")
    args = parser.parse_args()

    from learner.evaluators.inprocess import InProcessEvaluator
    from learner.evaluators.pool import PoolEvaluator

    config = _config(args.population, args.generations)
    with_trace_ms, bare_ms = _evaluation_ms(20)
    print(f"evaluation_inprocess_ms: {with_trace_ms:.2f}")
    print(f"evaluation_inprocess_bare_ms: {bare_ms:.2f}")
    with tempfile.TemporaryDirectory(prefix="lgpc-bench-") as folder:
        root = Path(folder)
        cpu_before = _own_cpu_s()
        wall, result, campaign = _campaign(config, args.seed, root / "inprocess.sqlite", InProcessEvaluator())
        inprocess_cpu = _own_cpu_s() - cpu_before
        inprocess_wall, inprocess_evaluations = wall, result.evaluations
        overheads = [report.overhead_s for report in campaign.reports]
        print(f"campaign_simff_5gen_inprocess_s: {wall:.2f}")
        print(f"campaign_inprocess_evaluations: {result.evaluations}")
        print(f"campaign_inprocess_evaluations_per_s: {result.evaluations / wall:.1f}")
        print(f"campaign_inprocess_cpu_s: {inprocess_cpu:.2f}")
        print(f"campaign_inprocess_best_j: {result.best_cost:.4f}")
        alone = result.evaluations * with_trace_ms / 1e3
        print(f"campaign_inprocess_vs_evaluations_alone: {wall / alone:.2f}")
        print(f"learner_overhead_ms_per_generation: {1e3 * statistics.mean(overheads):.1f}")
        print(f"learner_overhead_ms_max_generation: {1e3 * max(overheads):.1f}")
        print(f"store_commit_ms_per_generation: {1e3 * campaign.ledger.stats.commit_s / len(overheads):.1f}")
        render, rendered = _render_s(root / "inprocess.sqlite")
        print(f"expression_rendering_s: {render:.2f} ({rendered} laws, outside the figures above)")

        started = time.perf_counter()
        pool = PoolEvaluator(args.workers)
        print(f"pool_startup_s: {time.perf_counter() - started:.2f}")
        try:
            wall, result, _ = _campaign(config, args.seed, root / "pool.sqlite", pool)
        finally:
            pool.close()
        print(f"campaign_simff_5gen_pool_s: {wall:.2f}")
        print(f"campaign_pool_evaluations_per_s: {result.evaluations / wall:.1f}")

        if not args.skip_loop:
            from learner.evaluators.loop import LoopEvaluator
            from learner.loop_process import LoopProcess

            started = time.perf_counter()
            loop = LoopProcess(root / "loop", extra=["--rest-s", str(config.timeline.rest_s)])
            print(f"loop_startup_s: {time.perf_counter() - started:.2f}")
            evaluator = LoopEvaluator([loop.endpoint])
            try:
                tick_before, companion_before = _loop_cpu_s(loop.process.pid)
                cpu_before = _own_cpu_s()
                wall, result, campaign = _campaign(config, args.seed, root / "loop.sqlite", evaluator)
                learner_cpu = _own_cpu_s() - cpu_before
                tick_after, companion_after = _loop_cpu_s(loop.process.pid)
            finally:
                evaluator.close()
                status = loop.stop()
            print(f"campaign_simff_5gen_loop_s: {wall:.2f}")
            print(f"campaign_loop_over_inprocess_ratio: {wall / inprocess_wall:.2f}")
            print(f"campaign_loop_evaluations: {result.evaluations}")
            print(f"campaign_loop_evaluations_per_s: {result.evaluations / wall:.1f}")
            per_evaluation = (wall / result.evaluations) / (inprocess_wall / inprocess_evaluations)
            print(f"campaign_loop_over_inprocess_per_evaluation_ratio: {per_evaluation:.2f}")
            print(f"campaign_loop_tick_thread_cpu_s: {tick_after - tick_before:.2f}")
            print(f"campaign_loop_companion_cpu_s: {companion_after - companion_before:.2f}")
            print(f"campaign_loop_learner_cpu_s: {learner_cpu:.2f}")
            print(f"campaign_loop_learner_overhead_ms_per_generation: "
                  f"{1e3 * statistics.mean(r.overhead_s for r in campaign.reports):.1f}")
            print(f"loop_exit_status: {status}")
    if not args.skip_demo:
        print(f"demo_wall_s: {_demo_wall_s():.2f}")


def _demo_wall_s() -> float:
    """``lgpc demo`` end to end, the second of two runs (numba's cache warm), in seconds."""
    lgpc = Path(sys.executable).with_name("lgpc")
    command = [str(lgpc)] if lgpc.exists() else [sys.executable, "-m", "learner.cli"]
    wall = 0.0
    for _ in range(2):
        started = time.perf_counter()
        subprocess.run(
            [*command, "demo", "--no-progress"],
            check=True,
            stdout=subprocess.DEVNULL,
            env=dict(os.environ, PYTHONUNBUFFERED="1"),
        )
        wall = time.perf_counter() - started
    return wall


if __name__ == "__main__":
    main()
