"""Tick timing of a campaign's evaluations, per law, from the stored results (``lgpc status``, the report).

Each result carries the loop's timing of its window (``timing.lateness_p999_us``,
``timing.missed_deadlines``); an invalid result is a window the campaign rejected and re-ran.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from learner.store import CampaignStore


@dataclass(frozen=True)
class LawTiming:
    """Over every window of one law (or of the campaign): counts and the worst figures."""

    windows: int
    rejected: int
    lateness_p999_max_us: float
    lateness_max_us: float
    missed_deadlines: int
    clock: str

    def line(self) -> str:
        """``6 windows (software clock), lateness p99.9 <= 53 us, 0 missed, 0 rejected``."""
        return (
            f"{self.windows} windows ({self.clock} clock), "
            f"lateness p99.9 <= {self.lateness_p999_max_us:.0f} us (max {self.lateness_max_us:.0f} us), "
            f"{self.missed_deadlines} missed deadlines, {self.rejected} windows rejected"
        )


_SELECT = (
    "SELECT {key} COUNT(*) AS windows, SUM(valid = 0) AS rejected,"
    " MAX(COALESCE(json_extract(result_json, '$.timing.lateness_p999_us'), 0)) AS p999,"
    " MAX(COALESCE(json_extract(result_json, '$.timing.lateness_max_us'), 0)) AS late_max,"
    " SUM(COALESCE(json_extract(result_json, '$.timing.missed_deadlines'), 0)) AS missed,"
    " GROUP_CONCAT(DISTINCT json_extract(result_json, '$.timing.clock')) AS clocks"
    " FROM evaluations WHERE {where}"
)


def _timing(row: Any) -> LawTiming:
    return LawTiming(
        windows=int(row["windows"] or 0),
        rejected=int(row["rejected"] or 0),
        lateness_p999_max_us=float(row["p999"] or 0.0),
        lateness_max_us=float(row["late_max"] or 0.0),
        missed_deadlines=int(row["missed"] or 0),
        clock=str(row["clocks"] or "-").replace(",", "/"),
    )


def law_timings(store: CampaignStore, hashes: Sequence[str]) -> dict[str, LawTiming]:
    """Timing of every evaluation of each law in ``hashes`` (laws never evaluated are left out)."""
    if not hashes:
        return {}
    marks = ", ".join("?" for _ in hashes)
    sql = _SELECT.format(key="law_hash,", where=f"kind = 'law' AND law_hash IN ({marks}) GROUP BY law_hash")
    return {str(row["law_hash"]): _timing(row) for row in store.query(sql, tuple(hashes))}


def campaign_timing(store: CampaignStore) -> LawTiming | None:
    """Timing over every window of the campaign, baselines included; None before the first."""
    rows = store.query(_SELECT.format(key="", where="1"))
    timing = _timing(rows[0]) if rows else None
    return timing if timing is not None and timing.windows else None
