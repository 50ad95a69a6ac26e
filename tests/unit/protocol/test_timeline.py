"""The shared evaluation timeline: one seconds-to-samples rule, phase boundaries, clear refusals."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from protocol.timeline import Clock, Phase, PhaseTicks, seconds_to_ticks


def test___loop_defaults___samples_at_2_khz() -> None:
    phases = PhaseTicks.from_seconds(rest_s=1.0, settle_s=0.5, window_s=10.0, rate_hz=2000)
    assert (phases.rest, phases.settle, phases.window) == (2000, 1000, 20000)
    assert (phases.law_start, phases.window_start, phases.window_end) == (2000, 3000, 23000)


@given(
    rest=st.integers(0, 5000),
    settle=st.integers(0, 5000),
    window=st.integers(1, 5000),
    n=st.integers(0, 20000),
)
def test___any_sample___is_in_the_phase_its_index_says(rest: int, settle: int, window: int, n: int) -> None:
    phases = PhaseTicks(rest, settle, window)
    expected = (
        Phase.REST
        if n < rest
        else Phase.SETTLE
        if n < rest + settle
        else Phase.WINDOW
        if n < rest + settle + window
        else Phase.STOP
    )
    assert phases.phase_at(n) is expected


@pytest.mark.parametrize("seconds", [-0.001, float("nan"), float("inf")])
def test___negative_or_non_finite_duration___refused_with_its_name(seconds: float) -> None:
    with pytest.raises(ValueError, match="settle_s"):
        PhaseTicks.from_seconds(rest_s=0.0, settle_s=seconds, window_s=1.0, rate_hz=2000)


def test___window_shorter_than_a_sample___refused() -> None:
    with pytest.raises(ValueError, match="at least one sample"):
        PhaseTicks.from_seconds(rest_s=0.0, settle_s=0.0, window_s=1e-5, rate_hz=2000)


def test___rounding___is_to_the_nearest_sample() -> None:
    assert seconds_to_ticks(0.00074, 2000) == 1
    assert seconds_to_ticks(0.00076, 2000) == 2
    assert Clock("unpaced") is Clock.UNPACED
