"""The loop's states and the transitions allowed between them (valves OFF in all but the running ones)."""

from __future__ import annotations

from enum import Enum


class LoopState(Enum):
    """IDLE: valves OFF, nothing queued. REST: valves OFF before the next evaluation.
    BASELINE / EVALUATING: a job's settle and window run. FAULT: valves OFF until ``reset``."""

    IDLE = "IDLE"
    REST = "REST"
    BASELINE = "BASELINE"
    EVALUATING = "EVALUATING"
    FAULT = "FAULT"


TRANSITIONS: dict[LoopState, frozenset[LoopState]] = {
    LoopState.IDLE: frozenset({LoopState.REST, LoopState.FAULT}),
    LoopState.REST: frozenset({LoopState.BASELINE, LoopState.EVALUATING, LoopState.IDLE, LoopState.FAULT}),
    LoopState.BASELINE: frozenset({LoopState.REST, LoopState.IDLE, LoopState.FAULT}),
    LoopState.EVALUATING: frozenset({LoopState.REST, LoopState.IDLE, LoopState.FAULT}),
    LoopState.FAULT: frozenset({LoopState.IDLE}),
}
"""Allowed next states. A finished job goes to REST when another is queued, else IDLE."""

VALVES_MAY_OPEN: frozenset[LoopState] = frozenset({LoopState.EVALUATING})
"""The only state whose law may drive a valve ON (a baseline and a rest run the OFF law)."""


class TransitionError(RuntimeError):
    """A transition the table does not allow: a bug in the loop, never a client's fault."""


def check_transition(current: LoopState, target: LoopState) -> None:
    """Raise TransitionError unless ``current -> target`` is in the table."""
    if target not in TRANSITIONS[current]:
        raise TransitionError(f"transition {current.value} -> {target.value} is not allowed")


__all__ = ["TRANSITIONS", "VALVES_MAY_OPEN", "LoopState", "TransitionError", "check_transition"]
