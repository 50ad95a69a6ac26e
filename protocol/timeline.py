"""The timeline of one evaluation, shared by the loop, batch runs and open-loop runs.

An evaluation is rest (valves OFF) -> the law runs: settle (excluded from J) -> window (J
accumulated) -> stop (OFF through the guard). ARCHITECTURE.md, "Evaluations and the cost".
Durations travel in seconds; every runner turns them into whole samples with the same rule.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum


class Phase(StrEnum):
    """Where an evaluation is; valves are OFF in every phase but SETTLE and WINDOW."""

    REST = "rest"
    SETTLE = "settle"
    WINDOW = "window"
    STOP = "stop"


class Clock(StrEnum):
    """What paces the ticks: the DAQ's sample clock, the software clock, or nothing (as fast as it can)."""

    HARDWARE = "hardware"
    SOFTWARE = "software"
    UNPACED = "unpaced"


NEVER = 1 << 62
"""Ticks left in a phase that ends only when something else ends it (idle, FAULT)."""


@dataclass(slots=True)
class PhaseCountdown:
    """Where a running loop is in the timeline, and how many ticks its phase has left.

    ``phase`` is None while no evaluation is under way; ``left`` reaches 0 on the phase's last tick.
    The loop counts ticks here (one, or a block of them unpaced) and turns phases when it says so.
    """

    phase: Phase | None = None
    left: int = NEVER

    def enter(self, phase: Phase | None, ticks: int = NEVER) -> None:
        """Start ``phase`` with ``ticks`` ticks to go (None and NEVER: no evaluation)."""
        self.phase = phase
        self.left = ticks

    def advance(self, ticks: int = 1) -> bool:
        """Count ``ticks`` ticks; True once the phase has none left."""
        self.left -= ticks
        return self.left <= 0


def seconds_to_ticks(seconds: float, rate_hz: float, name: str = "duration") -> int:
    """Whole samples in ``seconds`` at ``rate_hz`` (rounded), refusing negative or non-finite input."""
    if not seconds >= 0 or seconds == float("inf"):
        raise ValueError(f"{name} = {seconds}; a duration cannot be negative or infinite (give >= 0 s)")
    return round(seconds * rate_hz)


@dataclass(frozen=True)
class PhaseTicks:
    """Sample counts of rest, settle and window, and where each phase starts in the evaluation's samples."""

    rest: int
    settle: int
    window: int

    def __post_init__(self) -> None:
        if min(self.rest, self.settle) < 0:
            raise ValueError(f"rest = {self.rest}, settle = {self.settle} samples; neither may be negative")
        if self.window <= 0:
            raise ValueError(f"window = {self.window} samples; the window needs at least one sample")

    @classmethod
    def from_seconds(cls, rest_s: float, settle_s: float, window_s: float, rate_hz: float) -> PhaseTicks:
        """The sample counts of a timeline given in seconds."""
        window = seconds_to_ticks(window_s, rate_hz, "window_s")
        if window <= 0:
            raise ValueError(f"window_s = {window_s}; the window needs at least one sample")
        return cls(
            rest=seconds_to_ticks(rest_s, rate_hz, "rest_s"),
            settle=seconds_to_ticks(settle_s, rate_hz, "settle_s"),
            window=window,
        )

    @property
    def law_start(self) -> int:
        """First sample the law runs on (its k = 0)."""
        return self.rest

    @property
    def window_start(self) -> int:
        """First sample of the window."""
        return self.rest + self.settle

    @property
    def window_end(self) -> int:
        """One past the last sample of the window; the stop phase starts here."""
        return self.rest + self.settle + self.window

    def phase_at(self, n: int) -> Phase:
        """The phase of sample ``n`` of the evaluation (0 is the first rest sample)."""
        if n < self.law_start:
            return Phase.REST
        if n < self.window_start:
            return Phase.SETTLE
        if n < self.window_end:
            return Phase.WINDOW
        return Phase.STOP
