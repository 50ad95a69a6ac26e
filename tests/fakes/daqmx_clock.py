"""A driverless nidaqmx that keeps time: a 2 kHz sample clock and a 50 ms watchdog on the real clock.

``FakeDaqmx`` replaces nidaqmx at its boundary (autospecs of the real classes, real ctypes symbols
for ``DAQmxWaitForNextSampleClock`` and friends) and logs every call. Untimed (the default), waits
return at once and follow ``wait_script``. With ``timed=True`` it behaves like the device in time:

- the AI sample clock starts with the AI task; edge n is at ``t0 + n / rate`` on ``now_ns``
  (``time.monotonic_ns``). ``DAQmxWaitForNextSampleClock`` sleeps until the edge after the last
  one it returned; called after that edge it returns at once with ``isLate`` set and, if later
  edges passed too, the missed-sample warning 209802 (error -209803 for 3 or more without
  ``ConvLateErrorsToWarnings``). ``late_waits`` and ``missed_samples`` count them;
- the watchdog expires ``timeout`` after its last ``reset_timer`` (NidaqmxDaq kicks it after
  every write), whether or not anyone looks. From then on the lines are OFF (``lines``), every
  DO write fails with -200678 and ``reset_timer`` with -200644, until the watchdog's expiration
  is cleared, which NidaqmxDaq does only in ``start`` (the DAQ closed and started again).
  ``watchdog_expiries`` counts them; each ``timers[i].expiries`` lists the gaps (ns);
- the objects a 2 kHz loop calls every tick (AI reader, DO writer, watchdog) are plain classes
  with nidaqmx's signatures instead of autospec mocks (which cost about 100 us a call).
"""

from __future__ import annotations

import ctypes
import time
import types
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any
from unittest import mock

import nidaqmx
import nidaqmx.errors
import nidaqmx.stream_readers
import nidaqmx.stream_writers
import nidaqmx.system
import numpy as np
import pytest
from nidaqmx import _lib
from nidaqmx._lib import DaqFunctionImporter, DaqLibImporter, TaskHandle, c_bool32
from nidaqmx.constants import PowerUpStates
from nidaqmx.error_codes import DAQmxErrors, DAQmxWarnings
from nidaqmx.stream_readers import AnalogMultiChannelReader
from nidaqmx.stream_writers import DigitalMultiChannelWriter
from nidaqmx.system import DOPowerUpState, System, WatchdogTask
from nidaqmx.task import Task
from nidaqmx.task._in_stream import InStream
from nidaqmx.task._out_stream import OutStream
from nidaqmx.task._timing import Timing
from nidaqmx.task.collections import AIChannelCollection, DOChannelCollection

# NIDAQmx.h prototypes, as the C side of the fake symbols.
WAIT_PROTO = ctypes.CFUNCTYPE(ctypes.c_int32, TaskHandle, ctypes.c_double, ctypes.POINTER(c_bool32))
SET_BOOL32_PROTO = ctypes.CFUNCTYPE(ctypes.c_int32, TaskHandle, c_bool32)
ERROR_INFO_PROTO = ctypes.CFUNCTYPE(ctypes.c_int32, ctypes.c_void_p, ctypes.c_uint32)

AI_CLOCK = "/Dev1/ai/SampleClock"


NowNs = Callable[[], int]
Sleep = Callable[[float], None]


class ManualClock:
    """A clock that moves only when slept on: deterministic time for tests of the fake's rules."""

    def __init__(self) -> None:
        self.t_ns = 1_000_000_000

    def now_ns(self) -> int:
        return self.t_ns

    def sleep(self, seconds: float) -> None:
        self.t_ns += max(0, round(seconds * 1e9))


class SampleClock:
    """The AI task's sample clock: edge n at ``t0 + n * period``; a wait returns the next unread edge."""

    def __init__(self, now_ns: NowNs, sleep: Sleep) -> None:
        self._now_ns = now_ns
        self._sleep = sleep
        self.period_ns = 0
        self.t0_ns: int | None = None
        self.last_edge = 0
        self.late_waits = 0
        self.missed_samples = 0
        self.conv_late_to_warnings = False

    @property
    def running(self) -> bool:
        return self.t0_ns is not None

    def start(self, rate_hz: float) -> None:
        self.period_ns = round(1e9 / rate_hz)
        self.t0_ns = self._now_ns()
        self.last_edge = 0

    def stop(self) -> None:
        self.t0_ns = None

    def wait(self, timeout_s: float) -> tuple[int, bool]:
        """DAQmxWaitForNextSampleClock: (status code, isLate)."""
        if self.t0_ns is None:
            return DAQmxErrors.CANT_GET_PROPERTY_TASK_NOT_RUNNING.value, False
        now = self._now_ns()
        current = (now - self.t0_ns) // self.period_ns
        target = self.last_edge + 1
        if current >= target:
            missed = current - target
            self.last_edge = current
            self.late_waits += 1
            self.missed_samples += missed
            if missed == 0:
                return 0, True
            if self.conv_late_to_warnings:
                return DAQmxWarnings.WAIT_FOR_NEXT_SAMP_CLK_DETECTED_MISSED_SAMP_CLK.value, True
            if missed >= 3:
                return DAQmxErrors.WAIT_FOR_NEXT_SAMP_CLK_DETECTED_3_OR_MORE_SAMP_CLKS.value, True
            return DAQmxErrors.WAIT_FOR_NEXT_SAMP_CLK_DETECTED_MISSED_SAMP_CLK.value, True
        edge_ns = self.t0_ns + target * self.period_ns
        if edge_ns - now > timeout_s * 1e9:
            self._sleep(timeout_s)
            return DAQmxErrors.OPERATION_TIMED_OUT.value, False
        self._sleep((edge_ns - now) * 1e-9)
        self.last_edge = target
        return 0, False


class WatchdogTimer:
    """The device's watchdog: expires ``timeout`` after the last kick, then locks the lines OFF."""

    def __init__(self, timeout_s: float, now_ns: NowNs) -> None:
        self._now_ns = now_ns
        self.timeout_ns = round(timeout_s * 1e9)
        self.running = False
        self.closed = False
        self.last_kick_ns = 0
        self.expired_at_ns: int | None = None
        self.expiries: list[int] = []
        """The gap since the last kick (ns) when each expiry was noticed."""

    def _check(self) -> bool:
        if self.expired_at_ns is None and self.running:
            now = self._now_ns()
            if now - self.last_kick_ns > self.timeout_ns:
                self.expired_at_ns = self.last_kick_ns + self.timeout_ns
                self.expiries.append(now - self.last_kick_ns)
        return self.expired_at_ns is not None

    @property
    def expired(self) -> bool:
        return self._check()

    @property
    def locks_lines(self) -> bool:
        """True while an expiry holds the lines OFF (a closed watchdog task releases them)."""
        return not self.closed and self._check()

    def start(self) -> None:
        self.running = True
        self.last_kick_ns = self._now_ns()

    def reset_timer(self) -> None:
        if self._check():
            raise nidaqmx.errors.DaqError(
                "The watchdog timer expired; it cannot be reset until its expiration is cleared.",
                DAQmxErrors.CANT_RESET_EXPIRED_WATCHDOG.value,
            )
        self.last_kick_ns = self._now_ns()

    def clear_expiration(self) -> None:
        self.expired_at_ns = None
        self.last_kick_ns = self._now_ns()

    def stop(self) -> None:
        self._check()
        self.running = False

    def close(self) -> None:
        self.stop()
        self.closed = True


class FakeDaqmx:
    """nidaqmx without a driver: objects are autospecs of the real classes, every call logged.

    ``timed=True`` adds the sample clock and the watchdog on ``now_ns`` (see the module docstring);
    ``sample_volts`` (if set) is what every analog channel reads; ``log_events = False`` stops
    the event log growing in long runs.
    """

    def __init__(
        self,
        *,
        timed: bool = False,
        now_ns: NowNs = time.monotonic_ns,
        sleep: Sleep = time.sleep,
        sample_volts: float | None = None,
    ) -> None:
        self.timed = timed
        self.now_ns = now_ns
        self.sample_volts = sample_volts
        self.clock = SampleClock(now_ns, sleep)
        self.timers: list[WatchdogTimer] = []
        self.events: list[tuple[Any, ...]] = []
        self.tasks: list[Any] = []
        self.writers: list[Any] = []
        self.readers: list[Any] = []
        self.watchdogs: list[Any] = []
        self.waits: list[int | None] = []
        self.wait_script: list[tuple[int, bool]] = []
        self.fail: dict[str, BaseException] = {}
        self.read_error: BaseException | None = None
        self.write_error: BaseException | None = None
        self.power_up = {f"Dev1/port0/line{i}": PowerUpStates.HIGH for i in range(8)}
        self.set_bool_calls: list[tuple[str, int | None, bool]] = []
        self.do_lines: tuple[bool, ...] = (False,) * 4
        self.log_events = True
        self._rates: dict[int, float] = {}
        self._samples = 0

        self.task_cls = mock.create_autospec(Task, side_effect=self._new_task)
        self.reader_cls = mock.create_autospec(AnalogMultiChannelReader, side_effect=self._new_reader)
        self.writer_cls = mock.create_autospec(DigitalMultiChannelWriter, side_effect=self._new_writer)
        self.watchdog_cls = mock.create_autospec(WatchdogTask, side_effect=self._new_watchdog)
        self.system = mock.create_autospec(System, instance=True)
        self.system.get_digital_power_up_states.side_effect = lambda device: [
            DOPowerUpState(physical_channel=name, power_up_state=state)
            for name, state in self.power_up.items()
        ]
        self.system_cls = mock.create_autospec(System)
        self.system_cls.local.return_value = self.system

        self._c_wait = WAIT_PROTO(self._wait)
        self._c_conv = SET_BOOL32_PROTO(lambda h, v: self._set_bool("conv", h, v))
        self._c_report = SET_BOOL32_PROTO(lambda h, v: self._set_bool("report", h, v))
        self._c_error_info = ERROR_INFO_PROTO(self._error_info)
        self.library = types.SimpleNamespace(
            DAQmxWaitForNextSampleClock=self._c_wait,
            DAQmxSetRealTimeConvLateErrorsToWarnings=self._c_conv,
            DAQmxSetRealTimeReportMissedSamp=self._c_report,
            DAQmxGetExtendedErrorInfo=self._c_error_info,
        )
        self.lib_importer = mock.create_autospec(DaqLibImporter, instance=True)
        self.lib_importer.windll = DaqFunctionImporter(self.library)
        self.lib_importer.cdll = self.lib_importer.windll
        self.lib_importer.encoding = "utf-8"

    def install(self, monkeypatch: pytest.MonkeyPatch) -> None:
        monkeypatch.setattr(nidaqmx, "Task", self.task_cls)
        monkeypatch.setattr(nidaqmx.stream_readers, "AnalogMultiChannelReader", self.reader_cls)
        monkeypatch.setattr(nidaqmx.stream_writers, "DigitalMultiChannelWriter", self.writer_cls)
        monkeypatch.setattr(nidaqmx.system, "WatchdogTask", self.watchdog_cls)
        monkeypatch.setattr(nidaqmx.system, "System", self.system_cls)
        monkeypatch.setattr(_lib, "lib_importer", self.lib_importer)

    # the device, as time sees it
    @property
    def watchdog_expiries(self) -> int:
        """Watchdog expiries over every watchdog task so far."""
        return sum(len(timer.expiries) for timer in self.timers)

    @property
    def lines(self) -> tuple[bool, ...]:
        """The valve lines' level now: OFF while an expired watchdog holds them."""
        if any(timer.locks_lines for timer in self.timers):
            return (False,) * len(self.do_lines)
        return self.do_lines

    def _log(self, event: tuple[Any, ...]) -> None:
        if self.log_events:
            self.events.append(event)

    def _maybe_fail(self, key: str) -> None:
        if key in self.fail:
            raise self.fail.pop(key)

    def _new_task(self, new_task_name: str = "", *, grpc_options: Any = None) -> Any:
        index = len(self.tasks)
        task = mock.create_autospec(Task, instance=True)
        task._handle = TaskHandle(0x1000 + index)
        task.ai_channels = mock.create_autospec(AIChannelCollection, instance=True)
        task.do_channels = mock.create_autospec(DOChannelCollection, instance=True)
        task.timing = mock.create_autospec(Timing, instance=True)
        task.timing.samp_clk_term = AI_CLOCK
        task.in_stream = mock.create_autospec(InStream, instance=True)
        task.out_stream = mock.create_autospec(OutStream, instance=True)
        task.in_stream._task = task
        task.out_stream._task = task

        def logged(action: str) -> Callable[[], None]:
            def run() -> None:
                self._log((action, index))
                kind = self.kind(task)
                self._maybe_fail(f"{kind}.{action}")
                if self.timed and kind == "ai" and action == "start":
                    self.clock.start(self._rates[index])
                elif self.timed and kind == "ai" and action in ("stop", "close"):
                    self.clock.stop()

            return run

        task.start.side_effect = logged("start")
        task.stop.side_effect = logged("stop")
        task.close.side_effect = logged("close")

        def timing(rate: float, *args: Any, **kwargs: Any) -> None:
            self._maybe_fail(f"{self.kind(task)}.timing")
            self._rates[index] = float(rate)

        task.timing.cfg_samp_clk_timing.side_effect = timing

        def add_ai(*args: Any, **kwargs: Any) -> None:
            self._maybe_fail("ai.add_chan")

        task.ai_channels.add_ai_voltage_chan.side_effect = add_ai
        self.tasks.append(task)
        return task

    def kind(self, task: Any) -> str:
        if task.ai_channels.add_ai_voltage_chan.called:
            return "ai"
        if task.timing.cfg_samp_clk_timing.called:
            return "do"
        return "static"

    def index(self, task: Any) -> int:
        return self.tasks.index(task)

    def _read(self, data: np.ndarray) -> None:
        if self.read_error is not None:
            raise self.read_error
        self._samples += 1
        if self.sample_volts is not None:
            data.fill(self.sample_volts)
        else:
            data[:] = np.arange(data.size) * 0.01 + self._samples

    def _write(self, index: int, data: np.ndarray) -> None:
        is_do = self.kind(self.tasks[index]) == "do"
        if self.write_error is not None and is_do:
            raise self.write_error
        if is_do and any(timer.locks_lines for timer in self.timers):
            raise nidaqmx.errors.DaqWriteError(
                "Write failed, because the watchdog timer expired.",
                DAQmxErrors.WRITE_FAILED_BECAUSE_WATCHDOG_EXPIRED.value,
                0,
            )
        assert data.dtype == np.bool_
        levels = tuple(bool(x) for x in data)
        self.do_lines = levels
        self._log(("write", index, levels))

    def _new_reader(self, task_in_stream: Any) -> Any:
        task = task_in_stream._task
        if self.timed:
            light = TimedReader(self)
            self.readers.append((light, task))
            return light
        reader = mock.create_autospec(AnalogMultiChannelReader, instance=True)

        def read_one_sample(data: np.ndarray, timeout: float = 10) -> None:
            self._read(data)

        reader.read_one_sample.side_effect = read_one_sample
        self.readers.append((reader, task))
        return reader

    def _new_writer(self, task_out_stream: Any, auto_start: Any = None) -> Any:
        index = self.index(task_out_stream._task)
        if self.timed and self.kind(self.tasks[index]) == "do":
            light = TimedWriter(self, index)
            self.writers.append((light, index, auto_start))
            return light
        writer = mock.create_autospec(DigitalMultiChannelWriter, instance=True)

        def write_one_sample_one_line(data: np.ndarray, timeout: float = 10) -> None:
            self._write(index, data)

        writer.write_one_sample_one_line.side_effect = write_one_sample_one_line
        self.writers.append((writer, index, auto_start))
        return writer

    def _new_watchdog(
        self, device_name: str, task_name: str = "", timeout: float = 10, grpc_options: Any = None
    ) -> Any:
        if self.timed:
            timer = WatchdogTimer(timeout, self.now_ns)
            self.timers.append(timer)
            light = TimedWatchdog(self, timer)
            self.watchdogs.append((light, device_name, timeout))
            return light
        watchdog = mock.create_autospec(WatchdogTask, instance=True)
        watchdog.expired = False
        for action in ("start", "stop", "close", "reset_timer", "clear_expiration"):
            getattr(watchdog, action).side_effect = self._watchdog_logger(action)
        self.watchdogs.append((watchdog, device_name, timeout))
        return watchdog

    def _watchdog_logger(self, action: str, then: Callable[[], None] | None = None) -> Callable[[], None]:
        def run() -> None:
            self._log(("watchdog", action))
            self._maybe_fail(f"watchdog.{action}")
            if then is not None:
                then()

        return run

    def _wait(self, handle: int | None, timeout: float, is_late: Any) -> int:
        if self.log_events:
            self.waits.append(handle)
        if self.timed:
            code, late = self.clock.wait(timeout)
        else:
            code, late = self.wait_script.pop(0) if self.wait_script else (0, False)
        is_late[0] = 1 if late else 0
        return code

    def _set_bool(self, name: str, handle: int | None, value: Any) -> int:
        flag = value.value if isinstance(value, ctypes.c_uint) else value
        self.set_bool_calls.append((name, handle, bool(flag)))
        if name == "conv":
            self.clock.conv_late_to_warnings = bool(flag)
        return 0

    def _error_info(self, buffer: int | None, size: int) -> int:
        text = b"Fake DAQmx error description."
        assert buffer is not None
        ctypes.memmove(buffer, text + b"\0", min(size, len(text) + 1))
        return 0

    # views
    def tasks_of(self, kind: str) -> list[Any]:
        return [t for t in self.tasks if self.kind(t) == kind]

    def ai(self) -> Any:
        (task,) = self.tasks_of("ai")
        return task

    def do(self) -> Any:
        (task,) = self.tasks_of("do")
        return task

    def watchdog(self) -> Any:
        (entry,) = self.watchdogs
        return entry[0]

    def writes(self, kind: str) -> list[tuple[bool, ...]]:
        writes = [e for e in self.events if e[0] == "write"]
        return [e[2] for e in writes if self.kind(self.tasks[e[1]]) == kind]


class TimedReader:
    """The AI stream reader of the timed fake: the real method's signature, no mock bookkeeping.

    A 2 kHz loop calls it every 0.5 ms; an autospec mock costs about 100 us a call and records
    every call, which would make the fake itself late. ``tests/unit/hw_drivers`` checks that the
    signatures match nidaqmx's.
    """

    def __init__(self, fake: FakeDaqmx) -> None:
        self._fake = fake
        self.verify_array_shape = True

    def read_one_sample(self, data: np.ndarray, timeout: float = 10) -> None:
        self._fake._read(data)


class TimedWriter:
    """The hardware-timed DO stream writer of the timed fake (see TimedReader)."""

    def __init__(self, fake: FakeDaqmx, index: int) -> None:
        self._fake = fake
        self._index = index
        self.verify_array_shape = True

    def write_one_sample_one_line(self, data: np.ndarray, timeout: float = 10) -> None:
        self._fake._write(self._index, data)


class TimedWatchdog:
    """The watchdog task of the timed fake, driven by its WatchdogTimer (see TimedReader)."""

    def __init__(self, fake: FakeDaqmx, timer: WatchdogTimer) -> None:
        self._fake = fake
        self.timer = timer
        self.expiration_states: list[Any] = []

    @property
    def expired(self) -> bool:
        return self.timer.expired

    def cfg_watchdog_do_expir_states(self, expiration_states: list[Any]) -> None:
        self.expiration_states = list(expiration_states)

    def _act(self, action: str, then: Callable[[], None]) -> None:
        self._fake._log(("watchdog", action))
        self._fake._maybe_fail(f"watchdog.{action}")
        then()

    def start(self) -> None:
        self._act("start", self.timer.start)

    def stop(self) -> None:
        self._act("stop", self.timer.stop)

    def close(self) -> None:
        self._act("close", self.timer.close)

    def reset_timer(self) -> None:
        self._act("reset_timer", self.timer.reset_timer)

    def clear_expiration(self) -> None:
        self._act("clear_expiration", self.timer.clear_expiration)


@contextmanager
def installed(fake: FakeDaqmx) -> Iterator[FakeDaqmx]:
    """``fake`` in place of nidaqmx for the duration of the block (outside pytest fixtures)."""
    with pytest.MonkeyPatch.context() as monkeypatch:
        fake.install(monkeypatch)
        yield fake


__all__ = [
    "AI_CLOCK",
    "FakeDaqmx",
    "ManualClock",
    "SampleClock",
    "TimedReader",
    "TimedWatchdog",
    "TimedWriter",
    "WatchdogTimer",
    "installed",
]
