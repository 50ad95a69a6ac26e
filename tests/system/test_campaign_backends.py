"""The same campaign and seed give the same result in-process, through the pool and through Dask."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from learner.engine import Campaign
from learner.evaluators.inprocess import InProcessEvaluator
from learner.store import CampaignStore
from tests.unit.learner.campaign_fakes import small_config, snapshot

pytestmark = pytest.mark.system


def run(path: Path, evaluator: Any) -> dict[str, list[tuple[Any, ...]]]:
    config = small_config(evolution={"population": 16, "tournament": 5}, stopping={"generations": 3})
    store = CampaignStore(path)
    try:
        Campaign(config, 99, store, evaluator, render_expressions=False).run()
        return snapshot(store)
    finally:
        store.close()
        evaluator.close()


def test___pool_and_dask___give_the_in_process_campaign(tmp_path: Path) -> None:
    from learner.evaluators.dask_cluster import DaskEvaluator
    from learner.evaluators.pool import PoolEvaluator

    reference = run(tmp_path / "inprocess.sqlite", InProcessEvaluator())
    assert len(reference["evaluations"]) > 30
    assert run(tmp_path / "pool.sqlite", PoolEvaluator(2, max_chunk=3)) == reference
    assert run(tmp_path / "dask.sqlite", DaskEvaluator("local", workers=2, max_chunk=3)) == reference


def test___dask_scheduler_that_is_not_there___is_a_clear_error() -> None:
    from learner.errors import EvaluatorError
    from learner.evaluators.dask_cluster import DaskEvaluator

    with pytest.raises(EvaluatorError, match="cannot reach the Dask scheduler"):
        DaskEvaluator("tcp://127.0.0.1:9", connect_timeout_s=1.0)
