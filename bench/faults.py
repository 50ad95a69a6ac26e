"""Fault-injection counts: learner, loop and companion killed during a small campaign (docs/performance.md).

    python bench/faults.py [--kills 10] [--seed 1]

Runs the same SIMFF campaign (population 10, 3 generations, 0.1 s windows) through an unpaced
simulated loop three times, side by side, each on its own loop: uninterrupted, with the
learner killed (-9) ``--kills`` times and terminated once, and with the loop and its
companion killed (-9) 3 times each and terminated
once each. Prints each figure on its own line; every count but the kills should be 0.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from tests.faults import harness


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--kills", type=int, default=10, help="learner kill -9 points")
    parser.add_argument("--seed", type=int, default=1, help="seed of the kill points")
    args = parser.parse_args()
    started = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="lgpc-faults-") as scratch:
        suite = harness.run_suite(Path(scratch), args.kills, args.seed)
        reference, learner, loop = suite.reference, suite.learner, suite.loop
        differs = int(harness.snapshot(learner.store) != harness.snapshot(reference.store))
        runs = (learner, loop)
        print(f"fault_evaluations: {reference.evaluations}")
        print(f"fault_learner_kills: {learner.learner_kills}")
        print(f"fault_learner_terms: {learner.learner_terms}")
        print(f"fault_loop_kills: {loop.loop_kills}")
        print(f"fault_companion_kills: {loop.companion_kills}")
        print(f"fault_loop_terms: {loop.loop_terms + loop.companion_terms}")
        print(f"fault_store_differs: {differs}")
        print(f"fault_reruns: {sum(run.reruns for run in runs)}")
        print(f"fault_reruns_learner_faults: {learner.reruns}")
        print(f"fault_reruns_loop_faults: {loop.reruns}")
        print(f"fault_orphans: {sum(run.orphans for run in runs)}")
        print(f"fault_duplicate_rows: {sum(run.duplicate_rows for run in runs)}")
        print(f"fault_reference_wall_s: {reference.wall_s:.1f}")
        print(f"fault_learner_wall_s: {learner.wall_s:.1f}")
        print(f"fault_loop_wall_s: {loop.wall_s:.1f}")
        print(f"fault_total_wall_s: {time.perf_counter() - started:.1f}")


if __name__ == "__main__":
    main()
