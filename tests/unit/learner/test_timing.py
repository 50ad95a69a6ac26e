"""Per-law tick timing from stored results: what ``lgpc status`` and the report show."""

from __future__ import annotations

import re
from pathlib import Path

from learner.store import CampaignStore
from learner.timing import campaign_timing, law_timings
from tests.unit.learner.test_report import campaign_store, report  # noqa: F401  (module fixtures)


def test___law_timings___count_windows_rejections_and_worst_lateness(campaign_store: Path) -> None:  # noqa: F811
    store = CampaignStore(campaign_store, create=False)
    try:
        overall = campaign_timing(store)
        rows = store.query(
            "SELECT law_hash, COUNT(*) AS n, SUM(valid = 0) AS bad FROM evaluations"
            " WHERE kind = 'law' GROUP BY law_hash"
        )
        timings = law_timings(store, [row["law_hash"] for row in rows])
    finally:
        store.close()
    assert overall is not None and overall.windows >= sum(row["n"] for row in rows)
    for row in rows:
        timing = timings[row["law_hash"]]
        assert timing.windows == row["n"] and timing.rejected == (row["bad"] or 0)
        assert timing.lateness_p999_max_us >= 0 and timing.missed_deadlines >= 0
    assert re.match(r"\d+ windows \(\w+ clock\), lateness p99.9 <= \d+ us", overall.line())


def test___report___has_the_timing_table(report: Path) -> None:  # noqa: F811
    html = report.read_text() if report.is_file() else (report / "index.html").read_text()
    assert "Timing of the evaluation windows" in html and "every window" in html and "windows" in html


def test___no_laws___no_timings(campaign_store: Path) -> None:  # noqa: F811
    store = CampaignStore(campaign_store, create=False)
    try:
        assert law_timings(store, []) == {}
    finally:
        store.close()
