"""The timed DAQmx fake itself: its watchdog and sample clock behave like the device, in time."""

from __future__ import annotations

import inspect
import time
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest
from nidaqmx.error_codes import DAQmxErrors, DAQmxWarnings
from nidaqmx.stream_readers import AnalogMultiChannelReader
from nidaqmx.stream_writers import DigitalMultiChannelWriter
from nidaqmx.system import WatchdogTask

from hw_drivers.base import DaqWriteError
from hw_drivers.nidaqmx_daq import NidaqmxDaq
from protocol.rig import RigConfig
from tests.fakes.daqmx_clock import (
    FakeDaqmx,
    ManualClock,
    SampleClock,
    TimedReader,
    TimedWatchdog,
    TimedWriter,
    WatchdogTimer,
)

RIG = RigConfig.model_validate({})
ON = np.ones(4, dtype=np.uint8)
OFF = np.zeros(4, dtype=np.uint8)


@pytest.fixture
def manual() -> ManualClock:
    return ManualClock()


@pytest.fixture
def fake(manual: ManualClock, monkeypatch: pytest.MonkeyPatch) -> FakeDaqmx:
    daqmx = FakeDaqmx(timed=True, now_ns=manual.now_ns, sleep=manual.sleep, sample_volts=0.5)
    daqmx.install(monkeypatch)
    return daqmx


@pytest.fixture
def daq(fake: FakeDaqmx) -> Iterator[NidaqmxDaq]:
    backend = NidaqmxDaq(RIG)
    backend.start()
    yield backend
    backend.close()


def _ticks(daq: NidaqmxDaq, n: int, lines: np.ndarray = ON) -> None:
    volts = np.zeros(daq.n_analog)
    for _ in range(n):
        daq.read_into(volts)
        daq.write(lines)


def test___ticks_every_period___never_late_never_expired(
    daq: NidaqmxDaq, fake: FakeDaqmx, manual: ManualClock
) -> None:
    start = manual.t_ns
    _ticks(daq, 4000)
    assert manual.t_ns - start == 4000 * 500_000
    assert fake.clock.last_edge == 4000
    assert daq.late_samples == 0 and fake.clock.missed_samples == 0
    assert fake.watchdog_expiries == 0 and not daq.watchdog_expired
    assert fake.lines == (True,) * 4


def test___stall_of_60_ms___watchdog_expires_lines_off_writes_fail_until_restarted(
    daq: NidaqmxDaq, fake: FakeDaqmx, manual: ManualClock
) -> None:
    _ticks(daq, 10)
    manual.sleep(0.060)
    assert fake.lines == (False,) * 4
    assert daq.watchdog_expired
    assert fake.watchdog_expiries == 1
    assert fake.timers[0].expiries == [60_000_000]
    with pytest.raises(DaqWriteError, match="watchdog expired") as info:
        _ticks(daq, 1)
    assert str(DAQmxErrors.WRITE_FAILED_BECAUSE_WATCHDOG_EXPIRED.value) in str(info.value)
    with pytest.raises(DaqWriteError, match="kicking the DAQmx watchdog failed"):
        daq.kick_watchdog()
    for _ in range(3):
        with pytest.raises(DaqWriteError):
            daq.write(OFF)
    assert fake.watchdog_expiries == 1
    daq.close()
    daq.start()
    _ticks(daq, 10)
    assert fake.lines == (True,) * 4
    assert fake.watchdog_expiries == 1


def test___stall_of_49_ms___kick_in_time_keeps_it_alive(
    daq: NidaqmxDaq, fake: FakeDaqmx, manual: ManualClock
) -> None:
    for _ in range(5):
        _ticks(daq, 1)
        manual.sleep(0.049)
    assert fake.watchdog_expiries == 0
    assert fake.lines == (True,) * 4


def test___stall_of_5_ms___next_wait_late_with_nine_missed_samples(
    daq: NidaqmxDaq, fake: FakeDaqmx, manual: ManualClock
) -> None:
    _ticks(daq, 10)
    manual.sleep(0.005)
    _ticks(daq, 10)
    assert daq.late_samples == 1
    assert fake.clock.late_waits == 1
    assert fake.clock.missed_samples == 9
    assert fake.watchdog_expiries == 0


def test___wait_after_the_edge___late_without_missed_samples(manual: ManualClock) -> None:
    clock = SampleClock(manual.now_ns, manual.sleep)
    clock.start(2000.0)
    assert clock.wait(0.01) == (0, False)
    manual.sleep(0.0006)
    assert clock.wait(0.01) == (0, True)
    assert clock.missed_samples == 0
    assert clock.wait(0.01) == (0, False)


def test___missed_samples_without_warnings___errors_like_daqmx(manual: ManualClock) -> None:
    clock = SampleClock(manual.now_ns, manual.sleep)
    clock.start(2000.0)
    manual.sleep(0.0015)
    assert clock.wait(0.01) == (DAQmxErrors.WAIT_FOR_NEXT_SAMP_CLK_DETECTED_MISSED_SAMP_CLK.value, True)
    manual.sleep(0.0025)
    code, late = clock.wait(0.01)
    assert late and code == DAQmxErrors.WAIT_FOR_NEXT_SAMP_CLK_DETECTED_3_OR_MORE_SAMP_CLKS.value
    clock.conv_late_to_warnings = True
    manual.sleep(0.0025)
    assert clock.wait(0.01) == (DAQmxWarnings.WAIT_FOR_NEXT_SAMP_CLK_DETECTED_MISSED_SAMP_CLK.value, True)


def test___clock_not_started_or_edge_beyond_timeout___error_codes(manual: ManualClock) -> None:
    clock = SampleClock(manual.now_ns, manual.sleep)
    assert clock.wait(0.01)[0] == DAQmxErrors.CANT_GET_PROPERTY_TASK_NOT_RUNNING.value
    clock.start(10.0)
    assert clock.wait(0.01) == (DAQmxErrors.OPERATION_TIMED_OUT.value, False)


def test___watchdog_not_started___never_expires(manual: ManualClock) -> None:
    timer = WatchdogTimer(0.05, manual.now_ns)
    manual.sleep(1.0)
    assert not timer.expired
    timer.start()
    manual.sleep(0.05)
    assert not timer.expired
    manual.sleep(0.001)
    assert timer.expired and timer.locks_lines
    timer.close()
    assert not timer.locks_lines


def test___real_clock_stall_of_60_ms___watchdog_expires(monkeypatch: pytest.MonkeyPatch) -> None:
    fake = FakeDaqmx(timed=True, sample_volts=0.5)
    fake.install(monkeypatch)
    daq = NidaqmxDaq(RIG)
    daq.start()
    _ticks(daq, 5)
    time.sleep(0.060)
    assert daq.watchdog_expired
    assert fake.lines == (False,) * 4
    with pytest.raises(DaqWriteError, match="watchdog expired"):
        daq.write(ON)
    daq.close()
    assert fake.watchdog_expiries == 1


def test___real_clock_stall_of_5_ms___late_samples_reported(monkeypatch: pytest.MonkeyPatch) -> None:
    fake = FakeDaqmx(timed=True, sample_volts=0.5)
    fake.install(monkeypatch)
    daq = NidaqmxDaq(RIG)
    daq.start()
    _ticks(daq, 5)
    late_before, missed_before = daq.late_samples, fake.clock.missed_samples
    time.sleep(0.005)
    _ticks(daq, 1)
    assert daq.late_samples == late_before + 1
    assert fake.clock.missed_samples >= missed_before + 9
    daq.close()


def test___real_clock_kicks_every_tick___alive_unless_a_gap_exceeded_50_ms(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    fake = FakeDaqmx(timed=True, sample_volts=0.5)
    fake.install(monkeypatch)
    daq = NidaqmxDaq(RIG)
    daq.start()
    volts = np.zeros(daq.n_analog)
    last = time.monotonic_ns()
    longest_gap = 0
    start = last
    for _ in range(400):
        daq.read_into(volts)
        daq.write(ON)
        now = time.monotonic_ns()
        longest_gap, last = max(longest_gap, now - last), now
    assert time.monotonic_ns() - start >= 399 * 500_000
    assert fake.clock.last_edge >= 400
    assert daq.watchdog_expired == (longest_gap > 50_000_000)
    if not daq.watchdog_expired:
        assert fake.lines == (True,) * 4
    daq.close()


def _parameters(function: Any) -> list[tuple[str, Any, Any]]:
    return [(p.name, p.kind, p.default) for p in inspect.signature(function).parameters.values()]


@pytest.mark.parametrize(
    ("light", "real", "method"),
    [
        (TimedReader, AnalogMultiChannelReader, "read_one_sample"),
        (TimedWriter, DigitalMultiChannelWriter, "write_one_sample_one_line"),
        *[
            (TimedWatchdog, WatchdogTask, name)
            for name in ("start", "stop", "close", "reset_timer", "clear_expiration")
        ],
        (TimedWatchdog, WatchdogTask, "cfg_watchdog_do_expir_states"),
    ],
)
def test___timed_hot_path_objects___have_nidaqmx_signatures(light: type, real: type, method: str) -> None:
    assert _parameters(getattr(light, method)) == _parameters(getattr(real, method))


def test___timed_watchdog___expired_is_a_property_like_nidaqmx() -> None:
    assert isinstance(WatchdogTask.__dict__["expired"], property)
    assert isinstance(TimedWatchdog.__dict__["expired"], property)
