"""Loop evaluator pieces that need no loop: evaluation ids and argument checks."""

from __future__ import annotations

import pytest

from learner.errors import EvaluatorError
from learner.evaluators.loop import LoopEvaluator, eval_id, parse_eval_id, rebaseline_id
from protocol.messages import Evaluate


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
