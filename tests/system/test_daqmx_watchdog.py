"""The paced loop on NidaqmxDaq over the timed DAQmx fake: no evaluation trips the 50 ms watchdog."""

from __future__ import annotations

from pathlib import Path

import pytest

from bench.daqmx_watchdog import paced_run

pytestmark = pytest.mark.system


def test___50_paced_traced_evaluations_on_timed_daqmx___watchdog_never_expires(tmp_path: Path) -> None:
    run = paced_run(tmp_path, evaluations=50, window_s=0.05, settle_s=0.01, stop_at_first_expiry=True)
    assert run.watchdog_expiries == 0, (
        f"the DAQmx watchdog expired {run.watchdog_expiries} times (gaps {run.expiry_gaps_ms} ms) "
        f"within {run.evaluations} evaluations: {run.fault_reasons}"
    )
    assert run.evaluations == 50
    assert run.traces == 50
    assert run.loop_starts == 1
    assert run.fault_reasons == []
