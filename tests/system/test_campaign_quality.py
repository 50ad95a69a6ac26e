"""The issue's quality check: SIMFF's best law after 5 generations is within 0.01 of J* (slow)."""

from __future__ import annotations

import numpy as np
import pytest

from learner.reference import quality_check

pytestmark = pytest.mark.slow


def test___simff_best_law___matches_the_best_periodic_forcing_in_4_of_5_campaigns() -> None:
    report = quality_check("SIMFF")
    print(f"J* = {np.mean(report.j_star_fresh):.4f} at {report.reference.label}")
    for row in report.rows:
        print(
            f"campaign {row.campaign_seed}: best {row.best_cost:.4f}, fresh {row.fresh_mean_j:.4f}, "
            f"J - J* = {row.margin:+.4f}"
        )
    assert report.passed >= 4
