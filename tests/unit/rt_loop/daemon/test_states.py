"""The loop's transition table."""

from __future__ import annotations

import pytest

from rt_loop.daemon.states import TRANSITIONS, VALVES_MAY_OPEN, LoopState, TransitionError, check_transition


def test___every_state___has_a_row_and_is_reachable() -> None:
    assert set(TRANSITIONS) == set(LoopState)
    reachable = {LoopState.IDLE}
    frontier = [LoopState.IDLE]
    while frontier:
        for target in TRANSITIONS[frontier.pop()]:
            if target not in reachable:
                reachable.add(target)
                frontier.append(target)
    assert reachable == set(LoopState)


def test___fault___is_left_only_for_idle_and_every_state_can_fault() -> None:
    assert TRANSITIONS[LoopState.FAULT] == {LoopState.IDLE}
    assert all(LoopState.FAULT in TRANSITIONS[s] for s in LoopState if s is not LoopState.FAULT)


def test___only_evaluating___may_open_valves() -> None:
    assert {LoopState.EVALUATING} == VALVES_MAY_OPEN


@pytest.mark.parametrize(
    ("current", "target"),
    [
        (LoopState.IDLE, LoopState.EVALUATING),
        (LoopState.FAULT, LoopState.REST),
        (LoopState.IDLE, LoopState.BASELINE),
    ],
)
def test___transition_outside_the_table___raises(current: LoopState, target: LoopState) -> None:
    with pytest.raises(TransitionError, match=f"{current.value} -> {target.value}"):
        check_transition(current, target)


def test___transition_in_the_table___passes() -> None:
    check_transition(LoopState.REST, LoopState.EVALUATING)
