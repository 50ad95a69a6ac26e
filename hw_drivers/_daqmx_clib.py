"""NI-DAQmx C functions the nidaqmx Python API lacks, bound through the library nidaqmx loads.

nidaqmx 1.7.0 (pinned) loads the C library in ``nidaqmx._lib.lib_importer`` and declares each
function lazily under its ``arg_lock``; we declare ours the same way, with the prototypes of
``NIDAQmx.h`` (``TaskHandle`` is ``void*``, ``bool32`` is ``uInt32``, every function returns int32).
"""

from __future__ import annotations

import ctypes
from dataclasses import dataclass
from typing import Any

LATE_WARNING_CODES: frozenset[int] = frozenset({209800, 209801, 209802})
"""DAQmx late-sample warnings (read, write, wait not complete before the sample clock)."""


def _declare(library: Any, name: str, argtypes: list[Any]) -> Any:
    """Fetch ``name`` from nidaqmx's function importer and set its C prototype."""
    c_func = getattr(library, name)
    with c_func.arg_lock:
        c_func.argtypes = argtypes
        c_func.restype = ctypes.c_int32
    return c_func


@dataclass(frozen=True)
class DaqmxRealTimeFunctions:
    """The hardware-timed single-point functions of the C library, prototyped and bound."""

    wait_for_next_sample_clock: Any
    """int32 DAQmxWaitForNextSampleClock(TaskHandle, float64 timeout, bool32 *isLate)"""
    set_conv_late_errors_to_warnings: Any
    """int32 DAQmxSetRealTimeConvLateErrorsToWarnings(TaskHandle, bool32 data)"""
    set_report_missed_samp: Any
    """int32 DAQmxSetRealTimeReportMissedSamp(TaskHandle, bool32 data)"""
    get_extended_error_info: Any
    """int32 DAQmxGetExtendedErrorInfo(char errorString[], uInt32 bufferSize)"""
    bool32: type[ctypes.c_uint]
    encoding: str

    def error_text(self, code: int) -> str:
        """The driver's description of the last error, for a message (never raises)."""
        try:
            buffer = ctypes.create_string_buffer(2048)
            if self.get_extended_error_info(buffer, len(buffer)) < 0:
                return f"DAQmx status {code}"
            text = buffer.value.decode(self.encoding, errors="replace").strip()
        except (OSError, ValueError, ctypes.ArgumentError):
            return f"DAQmx status {code}"
        return f"{text} (DAQmx status {code})" if text else f"DAQmx status {code}"


def bind_realtime_functions() -> DaqmxRealTimeFunctions:
    """Load the NI-DAQmx library (nidaqmx raises its DaqNotFoundError if absent) and bind."""
    from nidaqmx import _lib

    library = _lib.lib_importer.windll
    handle = _lib.TaskHandle
    bool32 = _lib.c_bool32
    return DaqmxRealTimeFunctions(
        wait_for_next_sample_clock=_declare(
            library,
            "DAQmxWaitForNextSampleClock",
            [handle, ctypes.c_double, ctypes.POINTER(bool32)],
        ),
        set_conv_late_errors_to_warnings=_declare(
            library, "DAQmxSetRealTimeConvLateErrorsToWarnings", [handle, bool32]
        ),
        set_report_missed_samp=_declare(
            library, "DAQmxSetRealTimeReportMissedSamp", [handle, bool32]
        ),
        get_extended_error_info=_declare(
            library, "DAQmxGetExtendedErrorInfo", [ctypes.c_char_p, ctypes.c_uint32]
        ),
        bool32=bool32,
        encoding=str(_lib.lib_importer.encoding),
    )
