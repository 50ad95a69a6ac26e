"""Loop evaluator: evaluation ids, argument checks, and exactly-once against a fake loop peer."""

from __future__ import annotations

import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from structlog.testing import capture_logs

from learner.engine import Campaign
from learner.errors import EvaluatorError
from learner.evaluators.base import Completed, EvaluationTask, Timeline
from learner.evaluators.loop import LoopEvaluator, eval_id, parse_eval_id, rebaseline_id
from learner.ledger import Outcome
from learner.store import CampaignStore
from protocol.law import LawSpec
from protocol.messages import Evaluate
from tests.unit.learner.campaign_fakes import small_config, snapshot
from tests.unit.learner.fake_loop import FakeRig


def test___eval_ids___name_the_campaign_index_and_attempt() -> None:
    campaign = "0123456789abcdef0123456789abcdef"
    name = eval_id(campaign, 1234, 2)
    assert parse_eval_id(name, campaign) == 1234
    assert parse_eval_id(name, "f" * 32) is None
    assert parse_eval_id(rebaseline_id(campaign, 3), campaign) is None
    assert parse_eval_id("eval-1", campaign) is None
    Evaluate(id=1, eval_id=name, replay=b"\x00" * 4)


def test___bad_endpoints___are_refused_before_connecting() -> None:
    with pytest.raises(EvaluatorError, match="ZeroMQ address"):
        LoopEvaluator(["localhost:5560"])
    with pytest.raises(EvaluatorError, match="at least one"):
        LoopEvaluator([])


# ----- exactly once, against a fake loop that keeps the protocol's rules ----------------------


class _KilledError(Exception):
    """The learner process dies here (kill -9: no bye, nothing flushed beyond the last commit)."""


@pytest.fixture(params=[True, False], ids=["loop_resends_spooled", "learner_claims_alone"])
def rig(request: pytest.FixtureRequest) -> Iterator[FakeRig]:
    loop = FakeRig(spooled_rule=request.param)
    loop.start()
    yield loop
    loop.stop()


CONFIG = small_config(refinements={"pre_evaluation": False}, stopping={"generations": 3})


class _DyingStore(CampaignStore):
    """A store whose learner dies (kill -9) at the start of commit ``kill_after + 1`` (or, with
    ``before_ack``, right after commit ``kill_after + 1``, before the loop is told)."""

    def __init__(self, path: Path, kill_after: int | None, before_ack: bool) -> None:
        super().__init__(path, durable=True)
        self.left = kill_after
        self.before_ack = before_ack

    def commit_evaluations(self, items: Any) -> None:
        if self.left is not None:
            if self.left == 0 and not self.before_ack:
                raise _KilledError
            self.left -= 1
        super().commit_evaluations(items)
        if self.left == -1 and self.before_ack:
            raise _KilledError


def _campaign(
    rig: FakeRig,
    path: Path,
    kill_after: int | None = None,
    restart_at: int | None = None,
    before_ack: bool = False,
) -> Any:
    """Run the campaign on ``rig``; with ``kill_after`` the learner dies after that many commits."""
    evaluator = LoopEvaluator([rig.endpoint], connect_timeout_s=5.0, request_timeout_s=2.0)
    store = _DyingStore(path, kill_after, before_ack)
    seen = [0]

    def outcome(item: Outcome) -> None:
        seen[0] += 1
        if restart_at is not None and seen[0] == restart_at:
            rig.restart()

    campaign = Campaign(CONFIG, 4, store, evaluator, on_outcome=outcome, render_expressions=False)
    try:
        return campaign.run()
    except _KilledError:
        for loop in evaluator.loops:
            if loop.client is not None:
                loop.client.close()
        return None
    finally:
        store.close()
        if kill_after is None:
            evaluator.close()


def _rows(path: Path) -> dict[str, list[tuple[Any, ...]]]:
    store = CampaignStore(path, create=False)
    try:
        return snapshot(store) | {
            "companions": [tuple(r) for r in store.query(
                "SELECT eval_idx, position, source, result_id FROM companion_results"
                " ORDER BY eval_idx, position"
            )],
        }
    finally:
        store.close()


def _reference(tmp_path: Path) -> dict[str, list[tuple[Any, ...]]]:
    reference = FakeRig()
    reference.start()
    try:
        assert _campaign(reference, tmp_path / "reference.sqlite") is not None
    finally:
        reference.stop()
    return _rows(tmp_path / "reference.sqlite")


@pytest.mark.parametrize("kills", [(1,), (3, 2, 5), (7, 0, 1, 4)])
def test___learner_killed___kept_results_claimed_not_rerun_and_the_store_is_the_uninterrupted_one(
    rig: FakeRig, tmp_path: Path, kills: tuple[int, ...]
) -> None:
    path = tmp_path / "c.sqlite"
    for kill_after in kills:
        assert _campaign(rig, path, kill_after=kill_after) is None
        assert rig.spool, "the dead learner left results on the loop (the case under test)"
    assert _campaign(rig, path) is not None
    assert max(rig.runs_per_index().values()) == 1, "an evaluation ran twice"
    assert rig.spool == {}, "results left on the loop after the campaign ended"
    assert _rows(path) == _reference(tmp_path)


def test___learner_killed_between_commit_and_ack___the_kept_result_is_acked_on_replay(
    rig: FakeRig, tmp_path: Path
) -> None:
    path = tmp_path / "c.sqlite"
    for kill_after in (2, 0, 3):
        assert _campaign(rig, path, kill_after=kill_after, before_ack=True) is None
    assert _campaign(rig, path) is not None
    assert max(rig.runs_per_index().values()) == 1
    assert rig.spool == {}
    assert _rows(path) == _reference(tmp_path)


def test___loop_restarted_mid_campaign___logged_as_a_restart_and_nothing_recorded_twice(
    rig: FakeRig, tmp_path: Path
) -> None:
    path = tmp_path / "c.sqlite"
    with capture_logs() as logs:
        assert _campaign(rig, path, restart_at=6) is not None
    events = [entry["event"] for entry in logs]
    assert "loop_restarted" in events
    assert not any("another client" in str(entry.get("reason")) for entry in logs)
    assert rig.spool == {}
    rows = _rows(path)
    ids = [row[3] for row in rows["companions"]]
    assert len(ids) == len(set(ids))
    reference = _reference(tmp_path)
    assert rows["evaluations"] == reference["evaluations"]


def test___already_delivered___is_sent_again_under_a_new_attempt(rig: FakeRig, tmp_path: Path) -> None:
    evaluator = LoopEvaluator([rig.endpoint], connect_timeout_s=5.0)
    campaign_id = "ab" * 16
    evaluator.bind(campaign_id, [], 8)
    timeline = Timeline(0.0, 0.1, 0.0, 0.1)
    evaluator.submit([EvaluationTask(index=0, kind="baseline", seed=0, timeline=timeline)])
    first = _collect(evaluator, 1)
    evaluator.acknowledge([first[0].index])
    rig.acked.add(eval_id(campaign_id, 1, 0))
    law = LawSpec(instructions=[(0, 0, 0, 1)], inputs=["h7"])
    evaluator.submit([EvaluationTask(index=1, kind="law", seed=1, timeline=timeline, law=law)])
    done = _collect(evaluator, 1)
    assert done[0].index == 1 and done[0].result_id == f"r-{rig.loop_id}-{eval_id(campaign_id, 1, 1)}"
    assert rig.rejections == ["already_delivered"]
    evaluator.close()


def test___loop_in_fault___the_wait_names_the_reason(rig: FakeRig) -> None:
    rig.fault_reason = "spool_unwritable"
    evaluator = LoopEvaluator([rig.endpoint], connect_timeout_s=5.0)
    evaluator.bind("cd" * 16, [], 8)
    timeline = Timeline(0.0, 0.1, 0.0, 0.1)
    with capture_logs() as logs:
        evaluator.submit([EvaluationTask(index=0, kind="baseline", seed=0, timeline=timeline)])
        assert evaluator.collect(0.3) == []
    down = [entry for entry in logs if entry["event"] == "loop_down"]
    waiting = [entry for entry in logs if entry["event"] == "no_loop_up"]
    assert down and down[0]["fault_reason"] == "spool_unwritable"
    assert waiting and waiting[0]["faults"] == {rig.endpoint: "spool_unwritable"}
    rig.fault_reason = None
    done = _collect(evaluator, 1, timeout_s=10.0)
    assert done[0].index == 0 and done[0].result.kind == "baseline"
    evaluator.close()


def test___results_kept_for_a_finished_campaign___are_forgotten(rig: FakeRig, tmp_path: Path) -> None:
    path = tmp_path / "c.sqlite"
    assert _campaign(rig, path) is not None
    store = CampaignStore(path, create=False)
    campaign_id = store.meta()["campaign_id"]
    store.close()
    rig.keep(eval_id(campaign_id, 10_000, 0))
    rig.keep("another-campaign-e1-a0")
    assert _campaign(rig, path) is not None
    assert list(rig.spool) == ["another-campaign-e1-a0"]


def _collect(evaluator: LoopEvaluator, n: int, timeout_s: float = 5.0) -> list[Completed]:
    done: list[Completed] = []
    deadline = time.monotonic() + timeout_s
    while len(done) < n and time.monotonic() < deadline:
        done += evaluator.collect(0.1)
    assert len(done) >= n, f"only {len(done)} of {n} results within {timeout_s} s"
    return done


def test___loop_restarted_between_two_submits___no_lease_is_a_lost_lease_not_the_end(tmp_path: Path) -> None:
    rig = FakeRig(lease_rule=True)
    rig.start()
    try:
        path = tmp_path / "c.sqlite"
        assert _campaign(rig, path, restart_at=6) is not None
        assert "no_lease" in rig.rejections, "the case under test: work sent to the restarted loop"
        assert rig.spool == {}
        assert max(rig.runs_per_index().values()) == 1
    finally:
        rig.stop()


def test___many_laws_submitted___four_are_pending_on_the_loop_at_once(rig: FakeRig) -> None:
    evaluator = LoopEvaluator([rig.endpoint], connect_timeout_s=5.0)
    evaluator.bind("ef" * 16, [], 8)
    timeline = Timeline(0.0, 0.1, 0.0, 0.1)
    evaluator.submit([EvaluationTask(index=0, kind="baseline", seed=0, timeline=timeline)])
    evaluator.acknowledge([c.index for c in _collect(evaluator, 1)])
    law = LawSpec(instructions=[(0, 0, 0, 1)], inputs=["h7"])
    laws = [EvaluationTask(index=i, kind="law", seed=i, timeline=timeline, law=law) for i in range(1, 7)]
    evaluator.submit(laws)
    assert len(evaluator.loops[0].outstanding) == 4, "depth 4 (the loop's queue_depth) pending, not 2"
    assert sorted(c.index for c in _collect(evaluator, 6)) == [1, 2, 3, 4, 5, 6]
    evaluator.close()
