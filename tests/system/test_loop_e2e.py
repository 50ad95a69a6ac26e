"""End to end: ``python -m rt_loop loop --daq sim`` in its own process, the LoopClient over ZeroMQ."""

from __future__ import annotations

from datetime import UTC, datetime, timedelta
from pathlib import Path

import h5py
import numpy as np
import pytest

from learner.client import LoopClient
from protocol.rig import RigConfig
from protocol.version import SOFTWARE_VERSION
from rt_loop.daemon.outcome import unforced_array
from tests.system.loop_process import FEEDBACK, GUARDED, NAN_HOLD, PERIODIC, loop_process

pytestmark = pytest.mark.system

WINDOW_S = 1.0
SETTLE_S = 0.2


def _run_lengths(column: np.ndarray) -> np.ndarray:
    edges = np.flatnonzero(np.diff(column)) + 1
    return np.diff(np.concatenate([[0], edges, [len(column)]]))[1:-1]


def test___unpaced_loop___baseline_periodic_forcing_feedback_and_replay(tmp_path: Path) -> None:
    with loop_process(tmp_path, "--unpaced") as loop, LoopClient("e2e", timeout_s=30) as client:
        client.connect(loop.endpoint)
        welcome = client.hello()
        assert welcome.rig.daq == "sim" and welcome.clock == "unpaced" and not welcome.realtime_granted
        assert welcome.rig.sample_rate_hz == 2000 and welcome.rig.n_sensors == 16
        assert welcome.rig.feedback_sensors == list(range(1, 13))
        assert welcome.limits.queue_depth >= 2 and welcome.limits.max_instructions >= 30
        assert welcome.rig.calibration_hash == RigConfig.model_validate({}).calibration_hash()

        base_id = client.baseline(window_s=1.0, settle_s=0.2)
        periodic_id = client.submit(PERIODIC, record_trace=True, window_s=WINDOW_S, settle_s=SETTLE_S)
        feedback_id = client.submit(FEEDBACK, window_s=WINDOW_S, settle_s=SETTLE_S)
        base = client.wait_result(base_id, 60)
        periodic = client.wait_result(periodic_id, 60)
        feedback = client.wait_result(feedback_id, 60)

        b = base.result
        assert b.kind == "baseline" and b.j is None and b.valid and b.duty_cycle == [0.0] * 4
        assert b.mean_cp < 0 and b.window_samples == 2000
        assert base.unforced_cp is not None
        cp = unforced_array(base.unforced_cp)
        assert cp.shape == (16, 2000)
        assert float(cp.mean()) == pytest.approx(b.mean_cp, rel=1e-4)

        p = periodic.result
        assert p.valid, p.invalid_reasons
        assert p.j is not None and p.j < 1.0
        assert p.j == pytest.approx(p.mean_cp / b.mean_cp)
        assert p.duty_cycle == [pytest.approx(1 / 3, abs=0.002)] * 4
        assert p.switch_count == [pytest.approx(666, abs=2)] * 4
        assert p.nan_holds == 0 and p.guard_deferrals == 0
        assert p.law_hash == PERIODIC.content_hash()
        assert p.baseline_id == base.result_id and p.baseline_mean_cp == b.mean_cp
        assert p.window_samples == 2000 and p.window_s == 1.0 and p.settle_s == pytest.approx(0.2)
        assert p.timing.clock == "unpaced" and p.timing.ticks == 2000 and p.timing.missed_deadlines == 0
        assert not p.timing.realtime_granted and p.timing.compute_p99_us > 0
        assert p.software_version == SOFTWARE_VERSION and p.daq == "sim" and p.seed == 0
        assert p.q_pa == pytest.approx(137.8) and p.calibration_hash == welcome.rig.calibration_hash
        assert p.first_sample_index > b.first_sample_index
        assert abs(datetime.now(UTC) - p.started_utc) < timedelta(minutes=5)
        assert p.diagnostics["c_mu"] > 0

        f = feedback.result
        assert f.valid, f.invalid_reasons
        assert f.law_hash == FEEDBACK.content_hash()
        assert f.j is not None and 0.3 < f.j < 1.0
        assert all(0.05 < d < 0.95 for d in f.duty_cycle) and min(f.switch_count) > 10

        assert p.trace_ref is not None
        with h5py.File(p.trace_ref) as trace:
            commands = trace["commands"][:]
            assert commands.shape == (4, 2400) and trace["cp"].shape == (16, 2400)
            assert commands[0, 400:].mean() == pytest.approx(p.duty_cycle[0])
        replay_id = client.submit(
            replay=np.ascontiguousarray(commands.T), window_s=WINDOW_S, settle_s=SETTLE_S
        )
        replayed = client.wait_result(replay_id, 60).result
        assert replayed.kind == "replay" and replayed.valid
        assert replayed.duty_cycle == [pytest.approx(1 / 3, abs=0.002)] * 4
        assert replayed.j == pytest.approx(p.j, abs=0.08)

        for message in (base, periodic, feedback):
            client.ack(message.result_id)
        status = client.status()
        assert status.state == "IDLE" and status.lease_holder == "e2e"
        assert len(status.unacked) == 1
        client.bye()
    assert loop.process.returncode == 0


def test___paced_loop___reports_software_clock_timing(tmp_path: Path) -> None:
    # a shared test machine misses deadlines (no SCHED_FIFO here); what matters is that they are reported
    # 50 per 10^4 ticks: a 0.5 s window of 1000 ticks allows 5 (the run limit is out of the way here)
    rate = ["--set", "max_missed_per_1e4_ticks=50", "--set", "max_late_run_ticks=1000000"]
    settings = ["--set", "fault_missed_per_window=1000000", *rate]
    with loop_process(tmp_path, *settings) as loop, LoopClient("paced", timeout_s=30) as client:
        client.connect(loop.endpoint)
        assert client.hello().clock == "software"
        base_id = client.baseline(window_s=0.5, settle_s=0.1)
        law_id = client.submit(PERIODIC, window_s=0.5, settle_s=0.1)
        for eval_id in (base_id, law_id):
            result = client.wait_result(eval_id, 30).result
            timing = result.timing
            assert timing.clock == "software" and timing.ticks == 1000 and not timing.realtime_granted
            assert timing.lateness_p50_us <= timing.lateness_p99_us <= timing.lateness_p999_us
            assert timing.lateness_p999_us <= max(timing.lateness_max_us, 1.0)
            assert 0 < timing.compute_p50_us <= timing.compute_p99_us <= max(timing.compute_max_us, 1.0)
            missed_reason = any("missed deadlines" in r for r in result.invalid_reasons)
            assert missed_reason == (timing.missed_deadlines > 5)
        assert result.duty_cycle == [pytest.approx(1 / 3, abs=0.002)] * 4
        status = client.status()
        assert status.run_timing is not None and status.run_timing.ticks >= 2400
        assert status.messages_handled >= 3


def test___nan_hold_and_guard___show_in_the_commands_sent_to_the_daq(tmp_path: Path) -> None:
    with loop_process(tmp_path, "--unpaced") as loop, LoopClient("guard", timeout_s=30) as client:
        client.connect(loop.endpoint)
        client.hello()
        client.baseline(window_s=0.5, settle_s=0.1)
        held_id = client.submit(NAN_HOLD, window_s=0.6, settle_s=0.1, record_trace=True)
        guarded_id = client.submit(GUARDED, window_s=0.6, settle_s=0.1, record_trace=True)
        held = client.wait_result(held_id, 60).result
        guarded = client.wait_result(guarded_id, 60).result
    assert held.nan_holds == pytest.approx(400, abs=1)
    assert held.duty_cycle == [pytest.approx(0.5, abs=0.002)] * 4
    with h5py.File(held.trace_ref) as trace:
        window = trace["commands"][:, trace.attrs["window_start"] :]
    assert set(_run_lengths(window[0])) == {3}
    assert guarded.guard_deferrals == pytest.approx(300, abs=1)
    with h5py.File(guarded.trace_ref) as trace:
        window = trace["commands"][:, trace.attrs["window_start"] :]
    for edge in range(4):
        assert set(_run_lengths(window[edge])) == {2}
