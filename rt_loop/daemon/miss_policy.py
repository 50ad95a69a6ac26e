"""When missed deadlines void a measurement window: the ``[loop]`` keys' rule, in one place.

A window is valid while its missed deadlines stay at or below ``max_missed_per_1e4_ticks``
per 10^4 window ticks and its longest run of consecutive missed deadlines at or below
``max_late_run_ticks``. ``max_missed_per_window``, when set, replaces both by an absolute
count per window (the rule of earlier versions). docs/loop.md, "Missed deadlines".
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class MissPolicy:
    """When missed deadlines void a window: a rate and a longest late run, or (override) a count.

    ``max_missed_per_window``, when set, is the whole rule (the count of earlier versions):
    the rate and the late-run limits are then not checked.
    """

    max_missed_per_1e4_ticks: float
    max_late_run_ticks: int
    max_missed_per_window: int | None = None

    def allowed_missed(self, window_ticks: int) -> int:
        """The most missed deadlines a window of ``window_ticks`` may have and stay valid."""
        if self.max_missed_per_window is not None:
            return self.max_missed_per_window
        return math.floor(self.max_missed_per_1e4_ticks * window_ticks / 1e4 + 1e-9)

    def violations(self, missed: int, window_ticks: int, longest_late_run: int, rate_hz: int) -> list[str]:
        """Which limit a window exceeds and by how much (empty when it holds)."""
        if self.max_missed_per_window is not None:
            if missed <= self.max_missed_per_window:
                return []
            return [
                f"{missed} missed deadlines in the window, over max_missed_per_window = "
                f"{self.max_missed_per_window} by {missed - self.max_missed_per_window} (that key is set, "
                "so it replaces max_missed_per_1e4_ticks and max_late_run_ticks)"
            ]
        out: list[str] = []
        allowed = self.allowed_missed(window_ticks)
        if missed > allowed:
            rate = missed * 1e4 / max(window_ticks, 1)
            out.append(
                f"{missed} missed deadlines in {window_ticks} window ticks = {rate:.2f} per 10^4 ticks, over "
                f"max_missed_per_1e4_ticks = {self.max_missed_per_1e4_ticks:g} by "
                f"{rate - self.max_missed_per_1e4_ticks:.2f} (this window allows {allowed})"
            )
        limit = self.max_late_run_ticks
        if longest_late_run > limit:
            ms = longest_late_run * 1e3 / rate_hz
            out.append(
                f"{longest_late_run} missed deadlines in a row (a {ms:g} ms stall), over "
                f"max_late_run_ticks = {limit} by {longest_late_run - limit}"
            )
        return out


__all__ = ["MissPolicy"]
