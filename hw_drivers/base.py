"""The DAQ boundary: the few capabilities the loop needs, and the errors back ends raise."""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray


@runtime_checkable
class DaqBackend(Protocol):
    """A data-acquisition back end: analog inputs in, 4 digital valve lines out.

    ``read_into`` fills a caller-owned float64 array with one sample of every analog
    channel (sensors, then Pitot, then auxiliaries, in volts) and returns the number of
    samples read. On a hardware clock it blocks until the next sample clock edge.
    ``write`` sets the 4 lines (uint8 0/1); the hardware latches them at the next sample.
    ``safe_state`` drives every line OFF at once and must never raise.
    """

    @property
    def hardware_timed(self) -> bool:
        """True when a DAQ sample clock paces the loop; False for a software clock."""
        ...

    @property
    def n_analog(self) -> int:
        """Analog channels per sample (the length ``read_into`` fills)."""
        ...

    @property
    def late_samples(self) -> int:
        """Samples the back end reports as missed or late since ``start`` (0 if it cannot tell)."""
        ...

    def start(self) -> None:
        """Open and start the tasks; valves OFF."""
        ...

    def read_into(self, volts: NDArray[np.float64]) -> int:
        """Read one sample of every analog channel into ``volts``."""
        ...

    def write(self, lines: NDArray[np.uint8]) -> None:
        """Drive the 4 valve lines (top, bottom, left, right)."""
        ...

    def safe_state(self) -> None:
        """All valve lines OFF now. Never raises."""
        ...

    def close(self) -> None:
        """Lines OFF, stop and release the tasks. Idempotent."""
        ...


class DaqError(Exception):
    """Base of every DAQ back-end error."""


class DaqNotFoundError(DaqError):
    """The driver or device is missing; the message says how to run without it."""

    def __init__(self, detail: str) -> None:
        super().__init__(
            f"{detail}. NI-DAQmx is not available on this machine: install the NI-DAQmx "
            "driver (and run `python -m nidaqmx installdriver`) to drive the rig, or use "
            "`--daq sim` to run on the simulated plant."
        )
        self.detail = detail


class DaqReadError(DaqError):
    """A read failed or returned short; carries how many samples were read."""

    def __init__(self, message: str, samples_read: int) -> None:
        super().__init__(f"{message} (samples read: {samples_read})")
        self.samples_read = samples_read


class DaqWriteError(DaqError):
    """Writing the valve lines failed."""
