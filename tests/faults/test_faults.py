"""Fault injection: learner, loop and companion killed (-9) and terminated during a small campaign.

Through an unpaced simulated loop (SIMFF, population 10, 3 generations, 0.1 s windows), with
seeded kill points. Whatever is killed, no evaluation the loop kept is run again, no result
is left in the spool, no result is recorded twice; after learner faults the store is the one
an uninterrupted run of the same seed writes (with a loop whose unpaced time is deterministic).
"""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.faults import harness

pytestmark = [pytest.mark.system, pytest.mark.timeout(900)]


@pytest.fixture(scope="module")
def suite(tmp_path_factory: pytest.TempPathFactory) -> harness.Suite:
    return harness.run_suite(tmp_path_factory.mktemp("faults"), kills=10, seed=1)


@pytest.fixture(scope="module")
def reference(suite: harness.Suite) -> harness.Outcome:
    return suite.reference


@pytest.fixture(scope="module")
def learner_run(suite: harness.Suite) -> harness.Outcome:
    return suite.learner


@pytest.fixture(scope="module")
def loop_run(suite: harness.Suite) -> harness.Outcome:
    return suite.loop


def test___uninterrupted_run___is_clean(reference: harness.Outcome) -> None:
    assert reference.evaluations >= 12
    assert (reference.reruns, reference.orphans, reference.duplicate_rows) == (0, 0, 0)


def test___learner_killed_10_times_and_terminated___nothing_rerun_left_or_recorded_twice(
    learner_run: harness.Outcome,
) -> None:
    assert learner_run.learner_kills >= 10 and learner_run.learner_terms >= 1, learner_run.faults
    assert learner_run.reruns == 0, learner_run.faults
    assert learner_run.orphans == 0, learner_run.faults
    assert learner_run.duplicate_rows == 0


def test___learner_killed___the_store_is_the_uninterrupted_one(
    learner_run: harness.Outcome, reference: harness.Outcome
) -> None:
    assert harness.snapshot(learner_run.store) == harness.snapshot(reference.store)


def test___learner_killed___the_first_generation_is_the_uninterrupted_one(
    learner_run: harness.Outcome, reference: harness.Outcome
) -> None:
    """Laws and seeds of generation 1's first evaluations (they depend on the campaign seed only)."""

    def plan(store: Path) -> list[tuple[object, ...]]:
        rows = harness.snapshot(store)["evaluations"]
        return [row[:5] + row[6:7] for row in rows if row[3] <= 1 and row[2] in ("baseline", "first")]

    assert plan(learner_run.store) == plan(reference.store)
    indices = [row[0] for row in harness.snapshot(learner_run.store)["evaluations"]]
    assert indices == list(range(len(indices)))


def test___loop_and_companion_killed_and_terminated___every_case_ran(loop_run: harness.Outcome) -> None:
    assert loop_run.loop_kills >= 3 and loop_run.companion_kills >= 3, loop_run.faults
    assert loop_run.loop_terms >= 1 and loop_run.companion_terms >= 1, loop_run.faults


def test___loop_and_companion_faults___no_orphan_and_no_row_twice(loop_run: harness.Outcome) -> None:
    assert loop_run.orphans == 0, loop_run.faults
    assert loop_run.duplicate_rows == 0, loop_run.faults


def test___loop_and_companion_faults___no_kept_result_rerun(loop_run: harness.Outcome) -> None:
    assert loop_run.reruns == 0, loop_run.faults
