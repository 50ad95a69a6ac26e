"""`status` tells how old the baseline is and how the last finished window was timed (lgpc rig status)."""

from __future__ import annotations

import time
from pathlib import Path

from tests.unit.rt_loop.daemon.daemon_fakes import ALWAYS_ON, evaluate, hello_and_baseline, make_daemon


def test___status___baseline_age_and_last_window_timing(tmp_path: Path) -> None:
    daemon = make_daemon(tmp_path, window_s=0.06)
    try:
        before = daemon.status()
        assert before.baseline_age_s is None and before.last_window_timing is None
        assert before.last_window_eval_id is None
        base = hello_and_baseline(daemon)
        after_baseline = daemon.status()
        assert after_baseline.baseline_id == base.result_id
        assert after_baseline.baseline_age_s is not None and after_baseline.baseline_age_s >= 0
        assert after_baseline.last_window_eval_id == "base"
        assert after_baseline.last_window_timing == base.result.timing
        time.sleep(0.05)
        law = evaluate(daemon, ALWAYS_ON, window_s=0.06)
        status = daemon.status()
        assert status.last_window_eval_id == "e1" and status.last_window_timing == law.result.timing
        assert status.last_window_timing is not None and status.last_window_timing.ticks == 120
        assert status.baseline_id == base.result_id, "a law does not replace the baseline"
        assert status.baseline_age_s is not None
        assert status.baseline_age_s >= after_baseline.baseline_age_s + 0.05
    finally:
        daemon.shutdown()
