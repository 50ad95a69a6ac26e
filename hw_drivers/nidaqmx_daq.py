"""NidaqmxDaq: the rig's NI-DAQmx back end, hardware-timed single point at the rig's sample rate.

The AI task (differential: sensors, then Pitot, then auxiliaries) is the timing master. The DO
task on the 4 valve lines is clocked by the AI sample clock, so a write lands on the next sample
edge. A DAQmx watchdog task drives the lines OFF if no ``write`` kicks it for
``watchdog_timeout_s`` (<= 50 ms). nidaqmx is imported inside the methods, so the rest of lgpc
runs without it; late samples come from ``DAQmxWaitForNextSampleClock`` (see ``_daqmx_clib``).
"""

from __future__ import annotations

import contextlib
import ctypes
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from hw_drivers import _daqmx_clib
from hw_drivers.base import DaqError, DaqNotFoundError, DaqReadError, DaqWriteError
from protocol.constants import N_VALVE_LINES
from protocol.rig import RigConfig

MAX_WATCHDOG_TIMEOUT_S: float = 0.050
"""The longest the valves may stay ON after the loop stops kicking the watchdog."""

VALVE_NAMES: tuple[str, ...] = ("top", "bottom", "left", "right")

_IO_TIMEOUT_PERIODS = 20
_LATE_WARNINGS = r"\s*Warning (209800|209801|209802|200033) occurred"
# Late read/write/wait (counted through DAQmxWaitForNextSampleClock) and "several writes between
# sample clocks" (safe_state after write): expected in a real-time loop, never printed per tick.


@dataclass(frozen=True)
class _Api:
    """The nidaqmx names this back end uses, looked up at start (tests replace them with fakes)."""

    Task: Any
    AnalogMultiChannelReader: Any
    DigitalMultiChannelWriter: Any
    WatchdogTask: Any
    System: Any
    DOExpirationState: Any
    DOPowerUpState: Any
    constants: Any
    errors: Any


def _load_api() -> _Api:
    """Import nidaqmx (which loads no C library yet); a missing package is a DaqNotFoundError."""
    try:
        import nidaqmx
        import nidaqmx.constants
        import nidaqmx.errors
        import nidaqmx.stream_readers
        import nidaqmx.stream_writers
        import nidaqmx.system
    except ImportError as exc:
        raise DaqNotFoundError(f"the nidaqmx Python package cannot be imported ({exc})") from exc
    return _Api(
        Task=nidaqmx.Task,
        AnalogMultiChannelReader=nidaqmx.stream_readers.AnalogMultiChannelReader,
        DigitalMultiChannelWriter=nidaqmx.stream_writers.DigitalMultiChannelWriter,
        WatchdogTask=nidaqmx.system.WatchdogTask,
        System=nidaqmx.system.System,
        DOExpirationState=nidaqmx.system.DOExpirationState,
        DOPowerUpState=nidaqmx.system.DOPowerUpState,
        constants=nidaqmx.constants,
        errors=nidaqmx.errors,
    )


def _translate(exc: BaseException, device: str) -> BaseException:
    """Map a nidaqmx exception to the hw_drivers error a user can act on; others pass through."""
    if isinstance(exc, DaqError):
        return exc
    try:
        from nidaqmx import errors
        from nidaqmx.error_codes import DAQmxErrors
    except ImportError:
        return exc
    if isinstance(exc, errors.DaqNotFoundError | errors.DaqNotSupportedError):
        return DaqNotFoundError(f"the NI-DAQmx C library could not be loaded ({exc})")
    if isinstance(exc, errors.DaqFunctionNotSupportedError):
        return DaqNotFoundError(f"the installed NI-DAQmx driver lacks a function lgpc uses ({exc})")
    if isinstance(exc, errors.DaqError):
        missing = {
            DAQmxErrors.INVALID_DEVICE_ID,
            DAQmxErrors.DEV_ABSENT_OR_UNAVAILABLE,
            DAQmxErrors.INVALID_DEVICE_ID_IN_LIST,
        }
        if exc.error_type in missing:
            return DaqNotFoundError(
                f"NI-DAQmx device {device!r} was not found ({exc}); check the rig file's `device` "
                "and channel names against `nidaqmx` / NI MAX"
            )
        return DaqError(f"configuring NI-DAQmx failed: {exc}")
    return exc


def _write_off_on_demand(api: _Api, lines: Sequence[str]) -> None:
    """Drive ``lines`` OFF through a one-shot, software-timed DO task, then release it."""
    task = api.Task()
    try:
        for line in lines:
            task.do_channels.add_do_chan(
                line, line_grouping=api.constants.LineGrouping.CHAN_PER_LINE
            )
        writer = api.DigitalMultiChannelWriter(task.out_stream, auto_start=True)
        writer.write_one_sample_one_line(np.zeros(len(lines), dtype=np.bool_), timeout=1.0)
    finally:
        task.close()


def drive_valves_off(rig: RigConfig) -> None:
    """All valve lines OFF now, through an on-demand DO task (``lgpc valves-off``, ExecStopPost).

    Raises DaqNotFoundError without the driver or device, DaqWriteError if the write fails.
    """
    api = _load_api()
    try:
        _write_off_on_demand(api, rig.valve_lines)
    except Exception as exc:
        translated = _translate(exc, rig.device)
        if isinstance(translated, DaqNotFoundError):
            raise translated from exc
        raise DaqWriteError(
            f"driving the valve lines {rig.valve_lines} OFF failed: {exc}; they may still be ON, "
            "cut the valves' air or power with the emergency stop"
        ) from exc


def _analog_channels(rig: RigConfig) -> list[tuple[str, str, float, float]]:
    """(name, physical channel, min V, max V) in read order: sensors, Pitot, auxiliaries."""
    channels = [
        (f"tap{i + 1}", s.physical_channel, s.min_v, s.max_v) for i, s in enumerate(rig.sensors)
    ]
    if rig.q.pitot is not None:
        pitot = rig.q.pitot
        channels.append(("pitot", pitot.physical_channel, pitot.min_v, pitot.max_v))
    channels.extend((f"aux_{a.name}", a.physical_channel, a.min_v, a.max_v) for a in rig.auxiliary)
    return channels


class NidaqmxDaq:
    """The DaqBackend of the real rig: build it (no hardware touched), then ``start``.

    ``read_into`` waits for the next AI sample clock edge (counting late edges) and reads one
    sample of every channel; ``write`` sets the valve lines for the next edge and kicks the
    watchdog, so the loop must call ``write`` every tick (OFF when idle) or ``kick_watchdog``.
    """

    def __init__(
        self,
        rig: RigConfig,
        *,
        watchdog_timeout_s: float = MAX_WATCHDOG_TIMEOUT_S,
        io_timeout_s: float | None = None,
    ) -> None:
        period_s = 1.0 / rig.sample_rate_hz
        if not 0.0 < watchdog_timeout_s <= MAX_WATCHDOG_TIMEOUT_S:
            raise ValueError(
                f"watchdog_timeout_s = {watchdog_timeout_s!r}; give a value in "
                f"(0, {MAX_WATCHDOG_TIMEOUT_S}] s so the valves go OFF within 50 ms of a stall"
            )
        if io_timeout_s is None:
            io_timeout_s = _IO_TIMEOUT_PERIODS * period_s
        if not io_timeout_s > period_s:
            raise ValueError(
                f"io_timeout_s = {io_timeout_s!r}; it must exceed one sample period ({period_s} s)"
            )
        prefix = f"{rig.device}/".lower()
        strays = [line for line in rig.valve_lines if not line.lower().startswith(prefix)]
        if strays:
            raise ValueError(
                f"valve lines {strays} are not on device {rig.device!r}; the watchdog and the DO "
                "sample clock are per device, so put all four lines on the rig's `device`"
            )
        self._rig = rig
        self._channels = _analog_channels(rig)
        self._watchdog_timeout_s = float(watchdog_timeout_s)
        self._io_timeout_s = float(io_timeout_s)
        self._shape = (rig.n_analog,)
        self._lines = np.zeros(N_VALVE_LINES, dtype=np.bool_)
        self._off = np.zeros(N_VALVE_LINES, dtype=np.bool_)
        self._late = 0
        self._reset()

    def _reset(self) -> None:
        """Forget every task and binding (after a teardown, or before the first start)."""
        self._api: _Api | None = None
        self._clib: _daqmx_clib.DaqmxRealTimeFunctions | None = None
        self._ai_task: Any = None
        self._do_task: Any = None
        self._watchdog: Any = None
        self._reader: Any = None
        self._writer: Any = None
        self._ai_handle: Any = None
        self._ai_started = False
        self._wait: Any = None
        self._is_late: Any = None
        self._is_late_ref: Any = None
        self._nidaqmx_error: type[Exception] = Exception
        self._nidaqmx_read_error: type[Exception] = Exception

    @property
    def hardware_timed(self) -> bool:
        """True: the AI sample clock paces the loop."""
        return True

    @property
    def n_analog(self) -> int:
        """Analog channels per sample: sensors, Pitot (if any), auxiliaries."""
        return self._rig.n_analog

    @property
    def late_samples(self) -> int:
        """Sample clock edges DAQmxWaitForNextSampleClock reported late since ``start``."""
        return self._late

    @property
    def watchdog_timeout_s(self) -> float:
        """The DAQmx watchdog's expiration time; the lines go OFF this long after the last kick."""
        return self._watchdog_timeout_s

    @property
    def watchdog_expired(self) -> bool:
        """True if the device's watchdog expired (it then holds the lines OFF until restarted)."""
        if self._watchdog is None:
            return False
        try:
            return bool(self._watchdog.expired)
        except self._nidaqmx_error:
            return False

    def start(self) -> None:
        """Lines OFF, power-up states OFF, then open and start AI, DO and watchdog tasks."""
        if self._api is not None:
            raise DaqError("NidaqmxDaq.start() called twice; close() it first")
        api = _load_api()
        self._api = api
        self._nidaqmx_error = api.errors.DaqError
        self._nidaqmx_read_error = api.errors.DaqReadError
        self._late = 0
        warnings.filterwarnings("ignore", message=_LATE_WARNINGS, category=api.errors.DaqWarning)
        try:
            self._clib = _daqmx_clib.bind_realtime_functions()
            _write_off_on_demand(api, self._rig.valve_lines)
            self._power_up_states_off()
            self._open_tasks()
        except BaseException as exc:
            self._teardown()
            translated = _translate(exc, self._rig.device)
            if translated is exc:
                raise
            raise translated from exc

    def _power_up_states_off(self) -> None:
        """Store LOW as the valve lines' power-up state (only if it differs: it is flash memory)."""
        api = self._api
        assert api is not None
        low = api.constants.PowerUpStates.LOW
        system = api.System.local()
        try:
            current = {
                str(s.physical_channel).lower(): s.power_up_state
                for s in system.get_digital_power_up_states(self._rig.device)
            }
        except api.errors.DaqError:
            current = {}
        if all(current.get(line.lower()) == low for line in self._rig.valve_lines):
            return
        system.set_digital_power_up_states(
            self._rig.device,
            [
                api.DOPowerUpState(physical_channel=line, power_up_state=low)
                for line in self._rig.valve_lines
            ],
        )

    def _setup_call(self, c_func: Any, handle: Any, what: str) -> None:
        """Call a bool32 setter of the C library with TRUE on ``handle``; failure is a DaqError."""
        clib = self._clib
        assert clib is not None
        code = int(c_func(handle, clib.bool32(True)))
        if code < 0:
            raise DaqError(f"{what} failed: {clib.error_text(code)}")

    def _open_tasks(self) -> None:
        """Configure AI (master clock), DO (on the AI clock) and the watchdog, then start them."""
        api, clib, rig = self._api, self._clib, self._rig
        assert api is not None and clib is not None
        constants = api.constants
        rate = float(rig.sample_rate_hz)
        hwtsp = constants.AcquisitionType.HW_TIMED_SINGLE_POINT

        ai = self._ai_task = api.Task()
        for name, physical, min_v, max_v in self._channels:
            ai.ai_channels.add_ai_voltage_chan(
                physical,
                name_to_assign_to_channel=name,
                terminal_config=constants.TerminalConfiguration.DIFF,
                min_val=min_v,
                max_val=max_v,
            )
        ai.timing.cfg_samp_clk_timing(rate, sample_mode=hwtsp)
        # nidaqmx's own stream readers pass ``task._handle`` to the C library the same way.
        self._ai_handle = ai._handle
        handle = self._ai_handle
        self._setup_call(clib.set_conv_late_errors_to_warnings, handle, "late errors to warnings")
        self._setup_call(clib.set_report_missed_samp, handle, "report missed samples")
        self._wait = clib.wait_for_next_sample_clock
        self._is_late = clib.bool32(False)
        self._is_late_ref = ctypes.byref(self._is_late)
        clock = str(ai.timing.samp_clk_term)

        do = self._do_task = api.Task()
        for name, line in zip(VALVE_NAMES, rig.valve_lines, strict=True):
            do.do_channels.add_do_chan(
                line,
                name_to_assign_to_lines=f"valve_{name}",
                line_grouping=constants.LineGrouping.CHAN_PER_LINE,
            )
        do.timing.cfg_samp_clk_timing(rate, source=clock, sample_mode=hwtsp)

        reader = self._reader = api.AnalogMultiChannelReader(ai.in_stream)
        reader.verify_array_shape = False
        writer = self._writer = api.DigitalMultiChannelWriter(do.out_stream, auto_start=False)
        writer.verify_array_shape = False

        watchdog = self._watchdog = api.WatchdogTask(rig.device, timeout=self._watchdog_timeout_s)
        watchdog.cfg_watchdog_do_expir_states(
            [
                api.DOExpirationState(physical_channel=line, expiration_state=constants.Level.LOW)
                for line in rig.valve_lines
            ]
        )
        watchdog.start()
        watchdog.reset_timer()
        do.start()
        watchdog.reset_timer()
        ai.start()
        self._ai_started = True
        if watchdog.expired:
            watchdog.clear_expiration()
        watchdog.reset_timer()
        writer.write_one_sample_one_line(self._off, timeout=self._io_timeout_s)

    def read_into(self, volts: NDArray[np.float64]) -> int:
        """Wait for the next sample clock edge, then read one sample of every channel into volts."""
        reader = self._reader
        if reader is None:
            raise DaqReadError("NidaqmxDaq is not started; call start() first", 0)
        if volts.shape != self._shape or volts.dtype != np.float64:
            raise ValueError(
                f"volts has shape {volts.shape} and dtype {volts.dtype}; "
                f"read_into needs a float64 array of shape {self._shape}"
            )
        code = self._wait(self._ai_handle, self._io_timeout_s, self._is_late_ref)
        if code < 0:
            assert self._clib is not None
            detail = self._clib.error_text(code)
            raise DaqReadError(f"waiting for the sample clock failed: {detail}", 0)
        if self._is_late.value:
            self._late += 1
        try:
            reader.read_one_sample(volts, timeout=self._io_timeout_s)
        except self._nidaqmx_read_error as exc:
            read = int(getattr(exc, "samps_per_chan_read", 0) or 0)
            raise DaqReadError(f"reading the analog inputs failed: {exc}", read) from exc
        except self._nidaqmx_error as exc:
            raise DaqReadError(f"reading the analog inputs failed: {exc}", 0) from exc
        return 1

    def write(self, lines: NDArray[np.uint8]) -> None:
        """Set the valve lines (nonzero = ON) for the next sample edge and kick the watchdog."""
        writer = self._writer
        if writer is None:
            raise DaqWriteError("NidaqmxDaq is not started; call start() first")
        if lines.shape != self._lines.shape:
            raise ValueError(f"lines has shape {lines.shape}; write needs ({N_VALVE_LINES},)")
        np.not_equal(lines, 0, out=self._lines)
        try:
            writer.write_one_sample_one_line(self._lines, timeout=self._io_timeout_s)
        except self._nidaqmx_error as exc:
            raise DaqWriteError(self._write_failure(exc)) from exc
        self.kick_watchdog()

    def _write_failure(self, exc: BaseException) -> str:
        """The message of a failed valve write, saying whether the watchdog expired."""
        if self.watchdog_expired:
            return (
                f"writing the valve lines failed: {exc}; the DAQmx watchdog expired (no write for "
                f"{self._watchdog_timeout_s * 1e3:.0f} ms), the device holds the lines OFF until "
                "the DAQ is closed and started again"
            )
        return f"writing the valve lines failed: {exc}"

    def kick_watchdog(self) -> None:
        """Reset the DAQmx watchdog timer (``write`` does; call it on ticks that write nothing)."""
        watchdog = self._watchdog
        if watchdog is None:
            raise DaqWriteError("NidaqmxDaq is not started; call start() first")
        try:
            watchdog.reset_timer()
        except self._nidaqmx_error as exc:
            raise DaqWriteError(f"kicking the DAQmx watchdog failed: {exc}") from exc

    def safe_state(self) -> None:
        """All valve lines OFF at the next sample edge (or now, if the tasks are not running)."""
        with contextlib.suppress(Exception):
            if self._writer is not None:
                self._writer.write_one_sample_one_line(self._off, timeout=self._io_timeout_s)
            elif self._api is not None and self._clib is not None:
                _write_off_on_demand(self._api, self._rig.valve_lines)

    def close(self) -> None:
        """Lines OFF, stop and release every task. Idempotent.

        Raises DaqWriteError, after releasing everything, only if no OFF write succeeded.
        """
        if self._api is None:
            return
        if not self._teardown():
            raise DaqWriteError(
                f"the valve lines {self._rig.valve_lines} could not be driven OFF while closing "
                "the DAQ; they may still be ON: cut the valves' air or power (emergency stop)"
            )

    def _teardown(self) -> bool:
        """OFF via the DO task, wait an edge, stop, close, OFF on demand; True if OFF went out."""
        off = self.watchdog_expired  # an expired watchdog already holds every line OFF
        if self._writer is not None:
            with contextlib.suppress(Exception):
                self._writer.write_one_sample_one_line(self._off, timeout=self._io_timeout_s)
                off = True
                if self._ai_started:
                    self._wait(self._ai_handle, self._io_timeout_s, self._is_late_ref)
        releases: list[Any] = [t.stop for t in (self._do_task, self._ai_task) if t is not None]
        if self._watchdog is not None:
            releases += [self._watchdog.stop, self._watchdog.close]
        releases += [t.close for t in (self._do_task, self._ai_task) if t is not None]
        for release in releases:
            with contextlib.suppress(Exception):
                release()
        if self._api is not None and self._clib is not None:
            with contextlib.suppress(Exception):
                _write_off_on_demand(self._api, self._rig.valve_lines)
                off = True
        self._reset()
        return off
