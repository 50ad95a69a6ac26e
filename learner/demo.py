"""``lgpc demo``: a short SIMFF campaign through a real loop process (simulated DAQ, unpaced).

Starts ``lgpc loop --daq sim --unpaced`` on a free loopback port, computes J* with a small
in-process sweep of the paper's periodic cases meanwhile, runs the campaign over ZeroMQ,
prints the best laws against J*, and stops the loop cleanly (valves OFF).
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

from learner.logs import get_logger


def run_demo(
    population: int = 30,
    generations: int = 5,
    seed: int = 1,
    store: str | None = None,
    sweep_seeds: int = 3,
    progress: bool = True,
) -> int:
    """Run the demo; return 0 when the loop stopped cleanly."""
    from learner.cli.common import print_best
    from learner.config import merge_tables, validate_config
    from learner.engine import Campaign
    from learner.errors import ConfigError
    from learner.evaluators.base import Timeline
    from learner.evaluators.loop import LoopEvaluator
    from learner.export import best_laws
    from learner.loop_process import LoopProcess
    from learner.presets import preset_data
    from learner.progress import CampaignProgress
    from learner.reference import best_periodic_forcing
    from learner.store import CampaignStore

    if population < 8:
        raise ConfigError(f"--population {population}: the demo needs at least 8 (tournaments of 7)")
    log = get_logger("lgpc.demo")
    config = validate_config(
        merge_tables(
            preset_data("SIMFF"),
            {
                "description": "lgpc demo: a short SIMFF campaign through the simulated loop",
                "evolution": {"population": population, "tournament": min(7, population)},
                "stopping": {"generations": generations},
            },
        ),
        "the demo configuration",
    )
    timeline = Timeline(
        config.timeline.settle_s,
        config.timeline.window_s,
        config.timeline.rest_s,
        config.timeline.baseline_window_s,
    )
    started = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="lgpc-demo-") as folder:
        loop = LoopProcess(Path(folder) / "loop", extra=["--rest-s", str(config.timeline.rest_s)])
        print(f"loop process {loop.process.pid} listening on {loop.endpoint} (simulated DAQ, unpaced)")
        evaluator = None
        try:
            path = Path(store) if store is not None else Path(folder) / "demo.sqlite"
            sweep_csv = path.with_name(path.stem + "-sweep.csv")
            reference = best_periodic_forcing(timeline, seeds=list(range(sweep_seeds)), csv_path=sweep_csv)
            print(
                f"J* (best periodic forcing, {sweep_seeds} seeds): {reference.mean_j:.4f} +- "
                f"{reference.std_j:.4f} at {reference.label}"
            )
            evaluator = LoopEvaluator([loop.endpoint])
            campaign_store = CampaignStore(path, durable=True)
            campaign_store.set_meta("sweep_csv", sweep_csv.name)
            try:
                with CampaignProgress(config, enabled=None if progress else False) as display:
                    result = Campaign(
                        config,
                        seed,
                        campaign_store,
                        evaluator,
                        command="lgpc demo",
                        on_outcome=display.outcome,
                        on_generation=display.generation_done,
                        on_generation_start=display.generation_started,
                    ).run()
                print(
                    f"campaign: {result.generations} generations, {result.evaluations} evaluations "
                    f"through the loop in {time.monotonic() - started:.0f} s ({result.stop_reason})"
                )
                print_best(best_laws(campaign_store, 5), reference.mean_j)
                print(
                    f"J* = {reference.mean_j:.4f}: best law J - J* = "
                    f"{result.best_cost - reference.mean_j:+.4f}"
                )
            finally:
                campaign_store.close()
        finally:
            if evaluator is not None:
                evaluator.close()
            status = loop.stop()
            log.info("loop_stopped", exit_status=status)
        print(f"loop stopped (exit status {status}); valves OFF")
        if store is not None:
            print(f"campaign store: {store}")
        return 0 if status == 0 else 1
