"""NidaqmxDaq against a driverless fake (tests.fakes.daqmx_clock): autospecs of real nidaqmx classes."""

from __future__ import annotations

import ctypes
import warnings
from collections.abc import Iterator
from typing import Any

import nidaqmx
import nidaqmx.errors
import nidaqmx.stream_readers
import nidaqmx.stream_writers
import nidaqmx.system
import numpy as np
import pytest
from nidaqmx import _lib
from nidaqmx._lib import DaqLibImporter, TaskHandle, c_bool32
from nidaqmx.constants import (
    AcquisitionType,
    Level,
    LineGrouping,
    PowerUpStates,
    TerminalConfiguration,
)
from nidaqmx.error_codes import DAQmxErrors
from nidaqmx.system import DOExpirationState, DOPowerUpState

from hw_drivers.base import DaqBackend, DaqError, DaqNotFoundError, DaqReadError, DaqWriteError
from hw_drivers.nidaqmx_daq import MAX_WATCHDOG_TIMEOUT_S, NidaqmxDaq, drive_valves_off
from protocol.rig import RigConfig
from tests.fakes.daqmx_clock import AI_CLOCK, FakeDaqmx

OFF = (False, False, False, False)
LATE_WARNING = 209802


def _rig(**overrides: Any) -> RigConfig:
    return RigConfig.model_validate(overrides)


def _rig_with_pitot_and_aux() -> RigConfig:
    pitot = {"physical_channel": "Dev1/ai32", "gain_pa_per_v": 50.0, "min_v": -5, "max_v": 5}
    return _rig(
        q={"kind": "pitot", "pitot": pitot},
        auxiliary=[
            {"name": "p0", "physical_channel": "Dev1/ai33", "role": "reservoir_pressure"},
            {"name": "balance", "physical_channel": "Dev1/ai34", "min_v": -1, "max_v": 1},
        ],
    )


@pytest.fixture
def fake(monkeypatch: pytest.MonkeyPatch) -> FakeDaqmx:
    daqmx = FakeDaqmx()
    daqmx.install(monkeypatch)
    return daqmx


@pytest.fixture
def daq(fake: FakeDaqmx) -> Iterator[NidaqmxDaq]:
    backend = NidaqmxDaq(_rig())
    backend.start()
    yield backend
    backend.close()


def _tick(daq: NidaqmxDaq, volts: np.ndarray, lines: np.ndarray) -> None:
    daq.read_into(volts)
    daq.write(lines)


def test___conformance___nidaqmx_daq_is_a_daq_backend() -> None:
    backend: DaqBackend = NidaqmxDaq(_rig())
    assert isinstance(backend, DaqBackend)
    assert backend.hardware_timed
    assert backend.n_analog == 16
    assert backend.late_samples == 0


def test___started___ai_has_differential_channels_sensors_pitot_auxiliaries(
    fake: FakeDaqmx,
) -> None:
    rig = _rig_with_pitot_and_aux()
    daq = NidaqmxDaq(rig)
    daq.start()
    calls = fake.ai().ai_channels.add_ai_voltage_chan.call_args_list
    expected = [
        (s.physical_channel, f"tap{i + 1}", s.min_v, s.max_v) for i, s in enumerate(rig.sensors)
    ]
    expected += [("Dev1/ai32", "pitot", -5.0, 5.0), ("Dev1/ai33", "aux_p0", -10.0, 10.0)]
    expected += [("Dev1/ai34", "aux_balance", -1.0, 1.0)]
    got = [
        (c.args[0], c.kwargs["name_to_assign_to_channel"], c.kwargs["min_val"], c.kwargs["max_val"])
        for c in calls
    ]
    assert got == expected
    assert {c.kwargs["terminal_config"] for c in calls} == {TerminalConfiguration.DIFF}
    assert daq.n_analog == 19
    volts = np.zeros(19)
    assert daq.read_into(volts) == 1
    assert volts[18] == pytest.approx(1.18)
    daq.close()


def test___started___ai_is_hardware_timed_single_point_at_rig_rate_with_late_warnings(
    fake: FakeDaqmx,
) -> None:
    daq = NidaqmxDaq(_rig(sample_rate_hz=2500))
    daq.start()
    ai = fake.ai()
    ai.timing.cfg_samp_clk_timing.assert_called_once_with(
        2500.0, sample_mode=AcquisitionType.HW_TIMED_SINGLE_POINT
    )
    handle = ai._handle.value
    assert ("conv", handle, True) in fake.set_bool_calls
    assert ("report", handle, True) in fake.set_bool_calls
    ((reader, reader_task),) = fake.readers
    assert reader_task is ai
    assert reader.verify_array_shape is False
    daq.close()


def test___started___do_lines_per_channel_clocked_by_ai_sample_clock(fake: FakeDaqmx) -> None:
    rig = _rig()
    daq = NidaqmxDaq(rig)
    daq.start()
    do = fake.do()
    lines = [c.args[0] for c in do.do_channels.add_do_chan.call_args_list]
    assert lines == rig.valve_lines == [f"Dev1/port0/line{i}" for i in range(4)]
    groupings = {c.kwargs["line_grouping"] for c in do.do_channels.add_do_chan.call_args_list}
    assert groupings == {LineGrouping.CHAN_PER_LINE}
    do.timing.cfg_samp_clk_timing.assert_called_once_with(
        2000.0, source=AI_CLOCK, sample_mode=AcquisitionType.HW_TIMED_SINGLE_POINT
    )
    hw_writers = [(w, a) for w, i, a in fake.writers if fake.tasks[i] is do]
    assert hw_writers[0][1] is False
    starts = [e for e in fake.events if e[0] == "start"]
    assert starts == [("start", fake.index(do)), ("start", fake.index(fake.ai()))]
    daq.close()


def test___started___watchdog_on_device_expires_low_within_50_ms(fake: FakeDaqmx) -> None:
    rig = _rig()
    daq = NidaqmxDaq(rig, watchdog_timeout_s=0.02)
    daq.start()
    ((watchdog, device, timeout),) = fake.watchdogs
    assert device == "Dev1"
    assert timeout == 0.02 <= MAX_WATCHDOG_TIMEOUT_S
    watchdog.cfg_watchdog_do_expir_states.assert_called_once_with(
        [
            DOExpirationState(physical_channel=line, expiration_state=Level.LOW)
            for line in rig.valve_lines
        ]
    )
    watchdog.start.assert_called_once_with()
    assert daq.watchdog_timeout_s == 0.02
    assert NidaqmxDaq(rig).watchdog_timeout_s == MAX_WATCHDOG_TIMEOUT_S
    daq.close()


def test___power_up_states_high___set_low_before_any_task(fake: FakeDaqmx) -> None:
    rig = _rig()
    power_up = fake.system.set_digital_power_up_states
    power_up.side_effect = lambda *a: fake.events.append(("power_up",))
    daq = NidaqmxDaq(rig)
    daq.start()
    fake.system.set_digital_power_up_states.assert_called_once_with(
        "Dev1",
        [
            DOPowerUpState(physical_channel=line, power_up_state=PowerUpStates.LOW)
            for line in rig.valve_lines
        ],
    )
    first_hw_start = next(i for i, e in enumerate(fake.events) if e[0] == "start")
    assert fake.events.index(("power_up",)) < first_hw_start
    daq.close()


def test___power_up_states_already_low___flash_not_rewritten(fake: FakeDaqmx) -> None:
    fake.power_up = {f"DEV1/port0/line{i}": PowerUpStates.LOW for i in range(4)}
    daq = NidaqmxDaq(_rig())
    daq.start()
    fake.system.set_digital_power_up_states.assert_not_called()
    daq.close()


def test___started___lines_off_on_demand_first_and_through_do_task(fake: FakeDaqmx) -> None:
    daq = NidaqmxDaq(_rig())
    daq.start()
    assert fake.events[0][0] == "write"
    assert fake.kind(fake.tasks[fake.events[0][1]]) == "static"
    assert fake.writes("do") == [OFF]
    static_writers = [a for w, i, a in fake.writers if fake.kind(fake.tasks[i]) == "static"]
    assert static_writers == [True]
    daq.close()


def test___ticks___watchdog_kicked_after_every_write(daq: NidaqmxDaq, fake: FakeDaqmx) -> None:
    volts = np.zeros(16)
    before = sum(1 for e in fake.events if e == ("watchdog", "reset_timer"))
    lines = np.array([1, 0, 1, 0], dtype=np.uint8)
    for _ in range(25):
        _tick(daq, volts, lines)
    after = [e for e in fake.events if e[0] == "write" or e == ("watchdog", "reset_timer")]
    kicks = sum(1 for e in fake.events if e == ("watchdog", "reset_timer")) - before
    assert kicks == 25
    tail = after[-50:]
    assert tail[0::2] == [("write", fake.index(fake.do()), (True, False, True, False))] * 25
    assert tail[1::2] == [("watchdog", "reset_timer")] * 25


def test___kick_watchdog___resets_timer(daq: NidaqmxDaq, fake: FakeDaqmx) -> None:
    fake.watchdog().reset_timer.reset_mock()
    daq.kick_watchdog()
    fake.watchdog().reset_timer.assert_called_once_with()


def test___write___uint8_commands_become_line_states_in_valve_order(
    daq: NidaqmxDaq, fake: FakeDaqmx
) -> None:
    daq.write(np.array([0, 1, 0, 7], dtype=np.uint8))
    assert fake.writes("do")[-1] == (False, True, False, True)


def test___late_edges___counted_from_wait_for_next_sample_clock(
    daq: NidaqmxDaq, fake: FakeDaqmx
) -> None:
    late_ticks = {2, 3, 7}
    fake.wait_script = [(LATE_WARNING, True) if k in late_ticks else (0, False) for k in range(10)]
    volts = np.zeros(16)
    for _ in range(10):
        daq.read_into(volts)
    assert daq.late_samples == 3
    assert set(fake.waits) == {fake.ai()._handle.value}
    assert len(fake.waits) == 10


def test___c_symbols___declared_with_the_real_prototypes(daq: NidaqmxDaq, fake: FakeDaqmx) -> None:
    lib = fake.library
    assert tuple(lib.DAQmxWaitForNextSampleClock.argtypes) == (
        TaskHandle,
        ctypes.c_double,
        ctypes.POINTER(c_bool32),
    )
    assert tuple(lib.DAQmxSetRealTimeConvLateErrorsToWarnings.argtypes) == (TaskHandle, c_bool32)
    assert tuple(lib.DAQmxSetRealTimeReportMissedSamp.argtypes) == (TaskHandle, c_bool32)
    assert tuple(lib.DAQmxGetExtendedErrorInfo.argtypes) == (ctypes.c_char_p, ctypes.c_uint32)
    for c_func in vars(lib).values():
        assert c_func.restype is ctypes.c_int32


def test___wait_fails___daq_read_error_with_driver_text(daq: NidaqmxDaq, fake: FakeDaqmx) -> None:
    missed = DAQmxErrors.WAIT_FOR_NEXT_SAMP_CLK_DETECTED_3_OR_MORE_SAMP_CLKS.value
    fake.wait_script = [(missed, True)]
    with pytest.raises(DaqReadError, match="Fake DAQmx error description") as info:
        daq.read_into(np.zeros(16))
    assert info.value.samples_read == 0


def test___read_fails___daq_read_error_carries_samples_then_close_writes_off_before_stop(
    fake: FakeDaqmx,
) -> None:
    daq = NidaqmxDaq(_rig())
    daq.start()
    daq.write(np.ones(4, dtype=np.uint8))
    fake.read_error = nidaqmx.errors.DaqReadError("overrun", -200279, samps_per_chan_read=0)
    with pytest.raises(DaqReadError, match="overrun") as info:
        daq.read_into(np.zeros(16))
    assert info.value.samples_read == 0
    fake.read_error = nidaqmx.errors.DaqReadError("short", -200284, samps_per_chan_read=1)
    with pytest.raises(DaqReadError) as info:
        daq.read_into(np.zeros(16))
    assert info.value.samples_read == 1
    _assert_closed_off(daq, fake)


def _assert_closed_off(daq: NidaqmxDaq, fake: FakeDaqmx) -> None:
    daq.close()
    do, ai = fake.index(fake.do()), fake.index(fake.ai())
    events = fake.events
    last_do_write = max(i for i, e in enumerate(events) if e[0] == "write" and e[1] == do)
    assert events[last_do_write][2] == OFF
    assert last_do_write < events.index(("stop", do)) < events.index(("stop", ai))
    assert events.index(("stop", do)) < events.index(("close", do))
    assert ("watchdog", "close") in events
    assert events[-2][0] == "write"
    assert fake.kind(fake.tasks[events[-2][1]]) == "static"
    assert events[-2][2] == OFF
    assert events[-1] == ("close", events[-2][1])
    assert all(t.close.called for t in fake.tasks)


def test___normal_close___off_before_stop_then_on_demand_off_and_idempotent(
    fake: FakeDaqmx,
) -> None:
    daq = NidaqmxDaq(_rig())
    daq.start()
    for _ in range(3):
        _tick(daq, np.zeros(16), np.array([1, 1, 0, 0], dtype=np.uint8))
    waits_before = len(fake.waits)
    _assert_closed_off(daq, fake)
    assert len(fake.waits) == waits_before + 1
    n_events = len(fake.events)
    daq.close()
    assert len(fake.events) == n_events


@pytest.mark.parametrize(
    "failure",
    ["ai.add_chan", "do.timing", "watchdog.start", "do.start", "ai.start"],
)
def test___start_fails_halfway___daq_error_lines_off_everything_released(
    fake: FakeDaqmx, failure: str
) -> None:
    fake.fail[failure] = nidaqmx.errors.DaqError("Fake configuration failure.", -200077)
    daq = NidaqmxDaq(_rig())
    with pytest.raises(DaqError, match="Fake configuration failure"):
        daq.start()
    events = fake.events
    assert all(t.close.called for t in fake.tasks)
    if fake.watchdogs:
        assert ("watchdog", "close") in events
    assert events[-2][0] == "write" and events[-2][2] == OFF
    assert fake.kind(fake.tasks[events[-2][1]]) == "static"
    if failure in ("do.start", "ai.start"):
        do = fake.index(fake.do())
        hw_writes = [i for i, e in enumerate(events) if e[0] == "write" and e[1] == do]
        assert events[hw_writes[-1]][2] == OFF
        assert hw_writes[-1] < events.index(("stop", do))
    daq.close()
    daq.start()
    daq.close()


def test___start_interrupted___original_exception_propagates_after_teardown(
    fake: FakeDaqmx,
) -> None:
    fake.fail["ai.start"] = KeyboardInterrupt()
    daq = NidaqmxDaq(_rig())
    with pytest.raises(KeyboardInterrupt):
        daq.start()
    assert fake.writes("static")[-1] == OFF
    assert all(t.close.called for t in fake.tasks)


def test___device_missing___daq_not_found_error_with_sim_hint(fake: FakeDaqmx) -> None:
    fake.fail["ai.add_chan"] = nidaqmx.errors.DaqError(
        "Device identifier is invalid.", DAQmxErrors.INVALID_DEVICE_ID.value
    )
    with pytest.raises(DaqNotFoundError, match="device 'Dev1' was not found") as info:
        NidaqmxDaq(_rig()).start()
    assert "--daq sim" in str(info.value)


def test___driver_missing___start_raises_daq_not_found_error_saying_so(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    fresh = DaqLibImporter()
    monkeypatch.setattr(_lib, "find_library", lambda name: None)
    monkeypatch.setattr(_lib, "lib_importer", fresh)
    daq = NidaqmxDaq(_rig())
    with pytest.raises(DaqNotFoundError) as info:
        daq.start()
    message = str(info.value)
    assert "NI-DAQmx" in message and "could not be loaded" in message
    assert "`--daq sim`" in message
    daq.close()
    with pytest.raises(DaqNotFoundError, match="--daq sim"):
        drive_valves_off(_rig())


def test___start_twice___daq_error(daq: NidaqmxDaq) -> None:
    with pytest.raises(DaqError, match="called twice"):
        daq.start()


def test___not_started___read_write_kick_raise_safe_state_does_not(fake: FakeDaqmx) -> None:
    daq = NidaqmxDaq(_rig())
    with pytest.raises(DaqReadError, match="not started"):
        daq.read_into(np.zeros(16))
    with pytest.raises(DaqWriteError, match="not started"):
        daq.write(np.zeros(4, dtype=np.uint8))
    with pytest.raises(DaqWriteError, match="not started"):
        daq.kick_watchdog()
    daq.safe_state()
    daq.close()
    assert fake.events == []
    assert daq.watchdog_expired is False


def test___wrong_buffers___value_error(daq: NidaqmxDaq) -> None:
    with pytest.raises(ValueError, match=r"shape \(16,\)"):
        daq.read_into(np.zeros(15))
    with pytest.raises(ValueError, match="float64"):
        daq.read_into(np.zeros(16, dtype=np.float32))
    with pytest.raises(ValueError, match=r"\(4,\)"):
        daq.write(np.zeros(1, dtype=np.uint8))


def test___write_fails___daq_write_error_naming_expired_watchdog(
    daq: NidaqmxDaq, fake: FakeDaqmx
) -> None:
    fake.write_error = nidaqmx.errors.DaqWriteError("Fake write failure.", -201229, 0)
    with pytest.raises(DaqWriteError, match="Fake write failure") as info:
        daq.write(np.ones(4, dtype=np.uint8))
    assert "watchdog" not in str(info.value)
    fake.watchdog().expired = True
    with pytest.raises(DaqWriteError, match="watchdog expired"):
        daq.write(np.ones(4, dtype=np.uint8))
    assert daq.watchdog_expired


def test___safe_state___off_through_do_task_and_never_raises(
    daq: NidaqmxDaq, fake: FakeDaqmx
) -> None:
    daq.write(np.ones(4, dtype=np.uint8))
    daq.safe_state()
    assert fake.writes("do")[-2:] == [(True,) * 4, OFF]
    fake.write_error = nidaqmx.errors.DaqWriteError("gone", -200324, 0)
    daq.safe_state()


def test___close_cannot_write_off___daq_write_error_says_emergency_stop(fake: FakeDaqmx) -> None:
    daq = NidaqmxDaq(_rig())
    daq.start()
    fake.write_error = nidaqmx.errors.DaqWriteError("gone", -200324, 0)
    fake.fail["static.close"] = nidaqmx.errors.DaqError("gone", -200324)
    original = fake.writer_cls.side_effect

    def broken_static_writer(task_out_stream: Any, auto_start: Any = None) -> Any:
        writer = original(task_out_stream, auto_start)
        gone = nidaqmx.errors.DaqWriteError("gone", -200324, 0)
        writer.write_one_sample_one_line.side_effect = gone
        return writer

    fake.writer_cls.side_effect = broken_static_writer
    with pytest.raises(DaqWriteError, match="emergency stop"):
        daq.close()
    assert all(t.close.called for t in fake.tasks)
    daq.close()


def test___expired_watchdog_at_close___lines_count_as_off(fake: FakeDaqmx) -> None:
    daq = NidaqmxDaq(_rig())
    daq.start()
    fake.watchdog().expired = True
    fake.write_error = nidaqmx.errors.DaqWriteError("expired", -201229, 0)
    original = fake.writer_cls.side_effect

    def broken_static_writer(task_out_stream: Any, auto_start: Any = None) -> Any:
        writer = original(task_out_stream, auto_start)
        writer.write_one_sample_one_line.side_effect = nidaqmx.errors.DaqWriteError("x", -201229, 0)
        return writer

    fake.writer_cls.side_effect = broken_static_writer
    daq.close()


def test___late_daq_warnings___silenced_after_start_others_still_raise(daq: NidaqmxDaq) -> None:
    for code in (209800, 209801, 209802, 200033):
        warnings.warn(nidaqmx.errors.DaqWarning("late", code), stacklevel=1)
    with pytest.raises(nidaqmx.errors.DaqWarning):
        warnings.warn(nidaqmx.errors.DaqWarning("other", 200010), stacklevel=1)


def test___drive_valves_off___on_demand_off_then_released(fake: FakeDaqmx) -> None:
    drive_valves_off(_rig())
    assert fake.events == [("write", 0, OFF), ("close", 0)]
    assert fake.watchdogs == []
    fake.write_error = None
    original = fake.writer_cls.side_effect

    def broken(task_out_stream: Any, auto_start: Any = None) -> Any:
        writer = original(task_out_stream, auto_start)
        writer.write_one_sample_one_line.side_effect = nidaqmx.errors.DaqWriteError("x", -200077, 0)
        return writer

    fake.writer_cls.side_effect = broken
    with pytest.raises(DaqWriteError, match="emergency stop"):
        drive_valves_off(_rig())


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"watchdog_timeout_s": 0.051}, "watchdog_timeout_s"),
        ({"watchdog_timeout_s": 0.0}, "watchdog_timeout_s"),
        ({"io_timeout_s": 0.0004}, "io_timeout_s"),
    ],
)
def test___bad_arguments___value_error(kwargs: dict[str, float], message: str) -> None:
    with pytest.raises(ValueError, match=message):
        NidaqmxDaq(_rig(), **kwargs)


def test___valve_line_on_another_device___value_error() -> None:
    lines = ["Dev1/port0/line0", "Dev1/port0/line1", "Dev2/port0/line2", "Dev1/port0/line3"]
    with pytest.raises(ValueError, match="Dev2/port0/line2"):
        NidaqmxDaq(_rig(valve_lines=lines))
