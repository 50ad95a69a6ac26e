"""Stopping criteria after each generation."""

from __future__ import annotations

from learner.config import StoppingConfig
from learner.stopping import should_stop


def test___generations___stop_at_the_count() -> None:
    stopping = StoppingConfig(generations=3)
    assert not should_stop(stopping, 2, [0.8, 0.7], 100, 50, 0.0).stop
    decision = should_stop(stopping, 3, [0.8, 0.7, 0.7], 150, 50, 0.0)
    assert decision.stop and "3 generations" in decision.reason


def test___target_j___stops_once_reached() -> None:
    stopping = StoppingConfig(generations=0, target_j=0.66, max_evaluations=10_000)
    assert not should_stop(stopping, 1, [0.67], 50, 50, 0.0).stop
    assert should_stop(stopping, 2, [0.67, 0.659], 100, 50, 0.0).stop


def test___no_improvement___over_k_generations() -> None:
    stopping = StoppingConfig(generations=0, no_improvement_generations=2, min_improvement=0.005)
    assert not should_stop(stopping, 2, [0.8, 0.7], 0, 0, 0.0).stop
    assert not should_stop(stopping, 3, [0.8, 0.7, 0.69], 0, 0, 0.0).stop
    assert should_stop(stopping, 4, [0.8, 0.7, 0.69, 0.698], 0, 0, 0.0).stop


def test___evaluation_budget___stops_before_a_generation_would_pass_it() -> None:
    stopping = StoppingConfig(generations=0, max_evaluations=200)
    assert not should_stop(stopping, 2, [0.8, 0.7], 140, 60, 0.0).stop
    assert should_stop(stopping, 3, [0.8, 0.7, 0.7], 150, 60, 0.0).stop


def test___wall_time___counts_only_when_the_next_generation_is_not_recorded() -> None:
    stopping = StoppingConfig(generations=0, max_wall_time_s=10.0)
    assert should_stop(stopping, 2, [0.8, 0.7], 0, 0, 11.0).stop
    assert not should_stop(stopping, 2, [0.8, 0.7], 0, 0, 11.0, next_generation_recorded=True).stop
    assert not should_stop(stopping, 2, [0.8, 0.7], 0, 0, 9.0).stop
