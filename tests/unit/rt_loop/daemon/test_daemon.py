"""The loop daemon in-process against fake DAQs: timeline, results, refusals, faults, safety, spool."""

from __future__ import annotations

from pathlib import Path
from unittest.mock import create_autospec

import h5py
import numpy as np
import pytest
from structlog.testing import capture_logs

from hw_drivers.base import DaqBackend
from protocol import codec
from protocol.constants import GUARD_MIN_TICKS
from protocol.errors import ErrorCode
from protocol.law import LawSpec
from protocol.messages import (
    Abort,
    Ack,
    Baseline,
    Evaluate,
    Hello,
    Ok,
    Rejected,
    Reset,
    StatusRequest,
    Welcome,
)
from rt_loop.daemon.loop import LoopDaemon
from rt_loop.daemon.outcome import unforced_array
from rt_loop.daemon.states import LoopState
from tests.unit.rt_loop.daemon.daemon_fakes import (
    ALWAYS_ON,
    CP_OFF,
    RIG,
    RecordingDaq,
    evaluate,
    hello_and_baseline,
    loop_config,
    make_daemon,
    results,
    run_until,
    send,
    volts_for,
)

H7 = LawSpec(instructions=[(0, 0, 0, 1)], inputs=["h7"])
"""output = 2 h7: ON for 2 of every 6 samples (St_H 6.6 at 33 % duty)."""


def test___start___drives_lines_off_before_anything_else(tmp_path: Path) -> None:
    daq = create_autospec(DaqBackend, instance=True)
    daq.hardware_timed = False
    daq.n_analog = 16
    daq.late_samples = 0
    daemon = LoopDaemon(loop_config(tmp_path), RIG, daq, front="manual")
    daemon.start()
    names = [c[0] for c in daq.mock_calls]
    assert names[:3] == ["start", "write", "safe_state"]
    assert not daq.write.call_args.args[0].any()


def test___baseline_then_law___gives_j_duty_and_metadata(tmp_path: Path) -> None:
    daemon = make_daemon(tmp_path)
    base = hello_and_baseline(daemon)
    assert base.result.kind == "baseline" and base.result.j is None and base.result.valid
    assert base.result.mean_cp == pytest.approx(CP_OFF)
    law = evaluate(daemon, ALWAYS_ON)
    result = law.result
    assert result.valid, result.invalid_reasons
    assert result.j == pytest.approx(0.5)
    assert result.duty_cycle == [1.0] * 4
    assert result.law_hash == ALWAYS_ON.content_hash()
    assert result.baseline_id == base.result_id
    assert result.baseline_mean_cp == pytest.approx(CP_OFF)
    assert result.window_samples == 100 and result.window_s == pytest.approx(0.05)
    assert result.settle_s == pytest.approx(0.01)
    assert result.timing.clock == "unpaced" and result.timing.ticks == 100
    assert result.calibration_hash == RIG.calibration_hash()
    assert result.q_pa == pytest.approx(137.8)
    assert result.daq == "sim" and result.first_sample_index > base.result.first_sample_index
    assert len(daemon.spool) == 2


def test___periodic_law___switches_with_a_third_duty(tmp_path: Path) -> None:
    daemon = make_daemon(tmp_path, window_s=0.06)
    hello_and_baseline(daemon)
    result = evaluate(daemon, H7).result
    assert result.duty_cycle == [pytest.approx(1 / 3)] * 4
    assert result.switch_count == [40] * 4
    assert result.guard_deferrals == 0 and result.nan_holds == 0


def test___transitions___follow_the_timeline_and_are_logged(tmp_path: Path) -> None:
    daemon = make_daemon(tmp_path)
    with capture_logs() as logs:
        hello_and_baseline(daemon)
        evaluate(daemon, ALWAYS_ON)
        daemon.run(max_ticks=200)
    moves = [(e["from_state"], e["to_state"]) for e in logs if e["event"] == "transition"]
    assert moves == [
        ("IDLE", "REST"),
        ("REST", "BASELINE"),
        ("BASELINE", "IDLE"),
        ("IDLE", "REST"),
        ("REST", "EVALUATING"),
        ("EVALUATING", "IDLE"),
    ]


def test___valves___are_off_in_every_state_but_evaluating(tmp_path: Path) -> None:
    daq = RecordingDaq()
    daemon = make_daemon(tmp_path, daq)
    hello_and_baseline(daemon)
    evaluate(daemon, ALWAYS_ON)
    evaluate(daemon, H7, eval_id="e2")
    daemon.run(max_ticks=100)
    states = {state for state, _ in daq.writes}
    assert {"IDLE", "REST", "BASELINE", "EVALUATING"} <= states
    on_outside = [(s, lines) for s, lines in daq.writes if s != "EVALUATING" and any(lines)]
    # only the guard's last ON ticks right after a window ends (state already REST/IDLE)
    assert len(on_outside) <= 2 * GUARD_MIN_TICKS
    assert not any(daq.writes[-1][1])  # unpaced and idle the loop stops ticking once the lines are OFF


def test___window_end___turns_lines_off_through_the_guard(tmp_path: Path) -> None:
    daq = RecordingDaq()
    daemon = make_daemon(tmp_path, daq)
    hello_and_baseline(daemon)
    evaluate(daemon, ALWAYS_ON)
    last_on = max(i for i, (_, lines) in enumerate(daq.writes) if any(lines))
    last_eval = max(i for i, (s, _) in enumerate(daq.writes) if s == "EVALUATING")
    assert last_on - last_eval < GUARD_MIN_TICKS


def test___evaluate_before_any_baseline___is_rejected(tmp_path: Path) -> None:
    daemon = make_daemon(tmp_path)
    send(daemon, Hello(id=1, client_id="t"))
    reply = send(daemon, Evaluate(id=2, eval_id="e", law=ALWAYS_ON))
    assert isinstance(reply, Rejected) and reply.code is ErrorCode.NO_BASELINE and reply.id == 2


def test___evaluate_behind_a_queued_baseline___is_accepted(tmp_path: Path) -> None:
    daemon = make_daemon(tmp_path)
    send(daemon, Hello(id=1, client_id="t"))
    send(daemon, Baseline(id=2, eval_id="b"))
    reply = send(daemon, Evaluate(id=3, eval_id="e", law=ALWAYS_ON))
    assert reply.type == "accepted" and reply.queue_position == 1  # type: ignore[union-attr]
    run_until(daemon, lambda: len(results(daemon)) == 2)
    assert results(daemon)[1].result.j == pytest.approx(0.5)


@pytest.mark.parametrize(
    ("message", "code"),
    [
        (Evaluate(id=5, eval_id="b", law=ALWAYS_ON), ErrorCode.DUPLICATE_EVAL_ID),
        (
            Evaluate(id=5, eval_id="x", law=LawSpec(instructions=[(0, 0, 6, 1)], inputs=["s'13"])),
            ErrorCode.INPUT_UNAVAILABLE,
        ),
        (Evaluate(id=5, eval_id="x", law=ALWAYS_ON, window_s=700.0), ErrorCode.OUT_OF_RANGE),
        (Evaluate(id=5, eval_id="x", replay=b"\x01" * 4 * 1_300_000), ErrorCode.INVALID_REPLAY),
        (Baseline(id=5, eval_id="x", window_s=0.01), ErrorCode.OUT_OF_RANGE),
        (Baseline(id=5, eval_id="x", window_s=0.05, trace_s=0.5), ErrorCode.OUT_OF_RANGE),
        (Reset(id=5), ErrorCode.BAD_STATE),
    ],
    ids=["duplicate", "input", "window", "replay", "baseline", "trace", "reset"],
)
def test___bad_requests___are_rejected_with_their_code(
    tmp_path: Path, message: object, code: ErrorCode
) -> None:
    daemon = make_daemon(tmp_path, max_message_bytes=1 << 23)
    send(daemon, Hello(id=1, client_id="t"))
    send(daemon, Baseline(id=2, eval_id="b"))
    reply = send(daemon, message)  # type: ignore[arg-type]
    assert isinstance(reply, Rejected), reply
    assert reply.code is code and reply.id == 5
    assert reply.message


def test___queue___holds_queue_depth_jobs(tmp_path: Path) -> None:
    daemon = make_daemon(tmp_path, queue_depth=2)
    send(daemon, Hello(id=1, client_id="t"))
    send(daemon, Baseline(id=2, eval_id="b"))
    assert send(daemon, Evaluate(id=3, eval_id="e1", law=ALWAYS_ON)).type == "accepted"  # type: ignore[union-attr]
    reply = send(daemon, Evaluate(id=4, eval_id="e2", law=ALWAYS_ON))
    assert isinstance(reply, Rejected) and reply.code is ErrorCode.QUEUE_FULL


def test___replay___drives_the_recorded_commands(tmp_path: Path) -> None:
    daq = RecordingDaq()
    daemon = make_daemon(tmp_path, daq, window_s=0.06)
    hello_and_baseline(daemon)
    commands = np.array([[1, 0, 1, 0]] * 3 + [[0, 0, 1, 1]] * 3, dtype=np.uint8)
    send(daemon, Evaluate(id=3, eval_id="r", replay=commands.tobytes()))
    run_until(daemon, lambda: len(results(daemon)) == 2)
    result = results(daemon)[1].result
    assert result.kind == "replay" and result.valid
    assert result.duty_cycle == [pytest.approx(0.5), 0.0, 1.0, pytest.approx(0.5)]
    written = np.array([lines for state, lines in daq.writes if state == "EVALUATING"])
    assert (written[:12] == np.vstack([commands, commands])).all()


def test___abort___drops_running_and_queued_without_results(tmp_path: Path) -> None:
    daq = RecordingDaq()
    daemon = make_daemon(tmp_path, daq, window_s=1.0)
    hello_and_baseline(daemon, window_s=0.05)
    send(daemon, Evaluate(id=3, eval_id="e1", law=ALWAYS_ON))
    send(daemon, Evaluate(id=4, eval_id="e2", law=ALWAYS_ON))
    run_until(daemon, lambda: daemon.state is LoopState.EVALUATING)
    daemon.run(max_ticks=30)
    reply = send(daemon, Abort(id=5))
    assert isinstance(reply, Ok) and reply.aborted == ["e1", "e2"]
    daemon.run(max_ticks=200)
    assert daemon.state is LoopState.IDLE and len(results(daemon)) == 1
    assert daq.writes[-1][1] == (0, 0, 0, 0)


def test___daq_read_errors___invalidate_the_result_then_fault(tmp_path: Path) -> None:
    daq = RecordingDaq()
    daemon = make_daemon(tmp_path, daq, fault_daq_errors=5)
    hello_and_baseline(daemon)
    start = daq.reads
    daq.read_fails = lambda n: start + 40 <= n < start + 43
    result = evaluate(daemon, ALWAYS_ON).result
    assert not result.valid and any("DAQ read errors" in r for r in result.invalid_reasons)
    assert daemon.state is not LoopState.FAULT
    start = daq.reads
    daq.read_fails = lambda n: n >= start + 40
    send(daemon, Evaluate(id=3, eval_id="e2", law=ALWAYS_ON))
    run_until(daemon, lambda: daemon.state is LoopState.FAULT)
    assert daq.latch.sum() == 0 and daq.safe_states >= 2
    daq.read_fails = lambda n: False
    refused = send(daemon, Evaluate(id=4, eval_id="e3", law=ALWAYS_ON))
    assert isinstance(refused, Rejected) and refused.code is ErrorCode.FAULT
    assert isinstance(send(daemon, Reset(id=5)), Ok)
    assert daemon.state is LoopState.IDLE


def test___daq_write_error___faults_at_once_with_valves_off(tmp_path: Path) -> None:
    daq = RecordingDaq()
    daemon = make_daemon(tmp_path, daq)
    hello_and_baseline(daemon)
    send(daemon, Evaluate(id=3, eval_id="e", law=ALWAYS_ON))
    run_until(daemon, lambda: daemon.state is LoopState.EVALUATING)
    daemon.run(max_ticks=40)
    failing = len(daq.writes) + 1
    daq.write_fails = lambda n: n == failing
    daemon.run(max_ticks=5)
    assert daemon.state is LoopState.FAULT
    assert "write failed" in (daemon.fault_reason or "")
    assert daq.latch.sum() == 0
    assert all(lines == (0, 0, 0, 0) for _, lines in daq.writes[failing:])


def test___non_finite_sensor___invalidates_the_result(tmp_path: Path) -> None:
    daq = RecordingDaq()
    daemon = make_daemon(tmp_path, daq)
    hello_and_baseline(daemon)

    def nan_on_tap_3(n: int, volts: np.ndarray) -> None:
        if n % 10 == 0:
            volts[2] = np.nan

    daq.override = nan_on_tap_3
    result = evaluate(daemon, ALWAYS_ON).result
    assert not result.valid
    assert any("non-finite" in reason for reason in result.invalid_reasons)


def test___saturated_sensor___invalidates_and_repeated_invalid_results_fault(tmp_path: Path) -> None:
    daq = RecordingDaq()
    daemon = make_daemon(tmp_path, daq, fault_invalid_in_row=2)
    hello_and_baseline(daemon)
    daq.override = lambda n, volts: volts.__setitem__(5, 12.0)
    first = evaluate(daemon, ALWAYS_ON).result
    assert any("saturated" in reason for reason in first.invalid_reasons)
    assert daemon.state is not LoopState.FAULT
    evaluate(daemon, ALWAYS_ON, eval_id="e2")
    daemon.run(max_ticks=10)
    assert daemon.state.value == "FAULT" and "in a row with bad sensor" in (daemon.fault_reason or "")


def test___missed_deadlines___invalidate_and_past_the_limit_fault(tmp_path: Path) -> None:
    import time

    daq = RecordingDaq()
    daemon = make_daemon(tmp_path, daq, paced=True, freeze_gc=False, fault_missed_per_window=60)
    send(daemon, Hello(id=1, client_id="t"))
    send(daemon, Baseline(id=2, eval_id="b"))
    send(daemon, Evaluate(id=3, eval_id="e", law=ALWAYS_ON))
    original = daq.read_into
    stalls: list[int] = []

    def stalling(volts: np.ndarray) -> int:
        if daemon.state is LoopState.EVALUATING and daemon.phase == "window" and not stalls:
            stalls.append(daq.reads)
            time.sleep(0.050)  # 100 periods: far beyond what this machine's noise stalls
        return original(volts)

    daq.read_into = stalling  # type: ignore[method-assign]
    daemon.run(max_ticks=600)
    result = next(r for r in results(daemon) if r.eval_id == "e").result
    assert result.timing.clock == "software"
    assert result.timing.missed_deadlines >= 90
    assert result.timing.lateness_max_us >= 49_000
    assert not result.valid and "missed deadlines" in result.invalid_reasons[0]
    assert "over max_missed_per_1e4_ticks" in result.invalid_reasons[0]
    # the stall is one run of late ticks; the companion measures it from the ring's per-tick flags
    run = next(r for r in result.invalid_reasons if "in a row" in r)
    assert int(run.split()[0]) >= 90 and "over max_late_run_ticks" in run
    assert daemon.state is LoopState.FAULT and "missed deadlines" in (daemon.fault_reason or "")


def test___stop___ends_the_run_and_shutdown_goes_off_then_closes(tmp_path: Path) -> None:
    daq = RecordingDaq()
    daemon = make_daemon(tmp_path, daq)
    daemon.request_stop()
    daemon.run()
    daemon.shutdown()
    assert daq.calls[-2:] == ["safe_state", "close"]
    assert daemon.shutting_down


def test___exception_in_the_tick___drives_valves_off_and_propagates(tmp_path: Path) -> None:
    daq = RecordingDaq()
    daemon = make_daemon(tmp_path, daq)
    hello_and_baseline(daemon)
    send(daemon, Evaluate(id=3, eval_id="e", law=ALWAYS_ON))
    run_until(daemon, lambda: daemon.state is LoopState.EVALUATING)
    daemon.run(max_ticks=20)
    assert daq.latch.any()

    def broken(lines: np.ndarray) -> None:
        raise RuntimeError("bug")

    daq.write = broken  # type: ignore[method-assign]
    before = daq.safe_states
    with pytest.raises(RuntimeError, match="bug"):
        daemon.run(max_ticks=5)
    assert daq.safe_states == before + 1 and not daq.latch.any()


def test___unacked_results___survive_a_restart_and_ack_removes_them(tmp_path: Path) -> None:
    daemon = make_daemon(tmp_path)
    base = hello_and_baseline(daemon)
    daemon.shutdown()
    (tmp_path / "spool" / "0000000099.broken.msgpack").write_bytes(b"not msgpack")
    again = make_daemon(tmp_path)
    welcome = send(again, Hello(id=1, client_id="test"))
    assert isinstance(welcome, Welcome) and welcome.unacked == [base.result_id]
    assert (tmp_path / "spool" / "bad" / "0000000099.broken.msgpack").exists()
    again.run(max_ticks=100)
    resent = results(again)
    assert [r.result_id for r in resent] == [base.result_id]
    assert isinstance(send(again, Ack(id=2, result_id=base.result_id)), Ok)
    assert len(again.spool) == 0
    status = send(again, StatusRequest(id=3))
    assert status.unacked == []  # type: ignore[union-attr]


def test___trace___is_written_to_hdf5_with_settle_and_window(tmp_path: Path) -> None:
    daemon = make_daemon(tmp_path, window_s=0.06)
    hello_and_baseline(daemon)
    result = evaluate(daemon, H7, record_trace=True).result
    assert result.trace_ref is not None
    with h5py.File(result.trace_ref) as trace:
        n = 20 + 120
        assert trace["cp"].shape == (16, n) and trace["cp"].dtype == np.float32
        assert trace["commands"].shape == (4, n) and trace["commands"].dtype == np.uint8
        assert trace["lateness_us"].shape == (n,)
        assert trace.attrs["window_start"] == 20
        window = trace["commands"][0, 20:]
        assert window.mean() == pytest.approx(result.duty_cycle[0])
        assert trace.attrs["law_hash"] == H7.content_hash()


def test___baseline___carries_its_unforced_cp_inline(tmp_path: Path) -> None:
    daemon = make_daemon(tmp_path, min_baseline_window_s=0.1)
    send(daemon, Hello(id=1, client_id="t"))
    send(daemon, Baseline(id=2, eval_id="b", window_s=0.1, trace_s=0.02))
    run_until(daemon, lambda: len(results(daemon)) == 1)
    payload = results(daemon)[0].unforced_cp
    assert payload is not None and payload.shape == [16, 40]
    cp = unforced_array(payload)
    assert cp == pytest.approx(np.full((16, 40), CP_OFF), abs=1e-6)


def test___bad_bytes___get_an_error_reply_and_the_loop_goes_on(tmp_path: Path) -> None:
    daemon = make_daemon(tmp_path)
    for garbage in (b"\xff\xfe", codec.encode_map({"v": 3, "type": "status", "id": 4})):
        daemon.handle_payload(b"c", garbage)
    codes = [item.code for _, item in daemon.outbox]  # type: ignore[union-attr]
    assert codes == [ErrorCode.BAD_ENCODING, ErrorCode.UNSUPPORTED_VERSION]
    hello_and_baseline(daemon)


def test___volts_helper___inverts_the_calibration() -> None:
    scale, bias = RIG.cp_calibration(137.8)
    assert scale[0] * volts_for(-0.2) + bias[0] == pytest.approx(-0.2)


def test___systemd_notifications___ready_watchdog_while_healthy_stopping(tmp_path: Path) -> None:
    sent: list[str] = []
    daq = RecordingDaq()
    # paced (an idle unpaced loop does not tick); missed deadlines of a loaded machine must not mute it here
    config = loop_config(tmp_path, paced=True, freeze_gc=False, watchdog_missed_per_s=1_000_000)
    daemon = LoopDaemon(config, RIG, daq, front="manual", notify=sent.append, watchdog_s=0.02)
    daq.state_of = lambda: daemon.state.value
    daemon.start()
    assert sent == ["READY=1"]
    daemon.run(max_ticks=300)
    assert "WATCHDOG=1" in sent
    daq.write_fails = lambda n: True
    daemon.run(max_ticks=5)
    assert daemon.state is LoopState.FAULT
    sent.clear()
    import time

    deadline = time.monotonic() + 0.2
    while time.monotonic() < deadline:
        daemon.run(max_ticks=100)
    assert "WATCHDOG=1" not in sent
    daemon.shutdown()
    assert sent[-1] == "STOPPING=1"


def test___malformed_or_unknown_link_frames___are_logged_and_the_loop_goes_on(tmp_path: Path) -> None:
    daemon = make_daemon(tmp_path)
    link = daemon.companion.to_loop
    with capture_logs() as logs:
        link.send_body(b"\x01" + bytes(60))
        link.send("no_such_frame")
        daemon.run(max_ticks=10)
        daemon.pump()
    unknown = [e for e in logs if e["event"] == "link_frame_unknown"]
    assert len(unknown) == 2
    assert any("does not match its lengths" in e["frame_kind"] for e in unknown)
    assert daemon.state is LoopState.IDLE and not daemon.u.any()
    hello_and_baseline(daemon)
    assert evaluate(daemon, ALWAYS_ON).result.valid
