"""Per-evaluation traces: buffers the companion fills from the sample ring, written to HDF5.

A trace file holds ``cp`` (16 x N float32), ``commands`` (4 x N uint8, the lines applied
at the next sample), ``lateness_us`` (N float32) and ``aux`` (n_aux x N float32, in each
channel's unit), covering settle and window; attributes say where the window starts.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from protocol.constants import N_SENSORS, N_VALVE_LINES


class TraceBuffer:
    """Rows for ``n_ticks`` samples; ``record`` copies one tick into the next row (no allocation)."""

    __slots__ = ("aux_volts", "commands", "cp", "lateness_us", "n")

    def __init__(self, n_ticks: int, n_aux: int) -> None:
        self.cp: NDArray[np.float32] = np.zeros((n_ticks, N_SENSORS), dtype=np.float32)
        self.commands: NDArray[np.uint8] = np.zeros((n_ticks, N_VALVE_LINES), dtype=np.uint8)
        self.lateness_us: NDArray[np.float32] = np.zeros(n_ticks, dtype=np.float32)
        self.aux_volts: NDArray[np.float32] = np.zeros((n_ticks, n_aux), dtype=np.float32)
        self.n = 0

    @property
    def capacity(self) -> int:
        """Rows the buffer holds."""
        return int(self.cp.shape[0])

    @property
    def full(self) -> bool:
        """True once every row is written."""
        return self.n >= self.capacity

    def record(
        self,
        cp: NDArray[np.float64],
        commands: NDArray[np.uint8],
        lateness_us: float,
        aux_volts: NDArray[np.float64],
    ) -> None:
        """Copy one tick's Cp, commands, lateness and auxiliary volts; ignored once full."""
        n = self.n
        if n >= self.cp.shape[0]:
            return
        self.cp[n] = cp
        self.commands[n] = commands
        self.lateness_us[n] = lateness_us
        if self.aux_volts.shape[1]:
            self.aux_volts[n] = aux_volts
        self.n = n + 1

    def extend(
        self,
        cp: NDArray[np.float32],
        commands: NDArray[np.uint8],
        lateness_us: NDArray[np.float32],
        aux_volts: NDArray[np.float32],
    ) -> None:
        """Copy many ticks at once (rows of the sample ring); what does not fit is ignored."""
        n = self.n
        take = min(cp.shape[0], self.capacity - n)
        if take <= 0:
            return
        self.cp[n : n + take] = cp[:take]
        self.commands[n : n + take] = commands[:take]
        self.lateness_us[n : n + take] = lateness_us[:take]
        if self.aux_volts.shape[1]:
            self.aux_volts[n : n + take] = aux_volts[:take]
        self.n = n + take

    def cp_channels_first(self) -> NDArray[np.float32]:
        """The recorded Cp as a C-ordered 16 x N array."""
        return np.ascontiguousarray(self.cp[: self.n].T)


def write_trace(
    path: Path,
    buffer: TraceBuffer,
    *,
    aux_names: list[str],
    aux_gain: list[float],
    aux_offset_v: list[float],
    aux_units: list[str],
    attrs: Mapping[str, str | int | float],
) -> Path:
    """Write the buffer as HDF5 (atomically: a temporary name, then rename); return the path."""
    import h5py

    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".tmp-{path.name}")
    n = buffer.n
    gain = np.asarray(aux_gain, dtype=np.float64).reshape(-1, 1)
    offset = np.asarray(aux_offset_v, dtype=np.float64).reshape(-1, 1)
    aux = (gain * (buffer.aux_volts[:n].T.astype(np.float64) - offset)).astype(np.float32)
    with h5py.File(tmp, "w") as handle:
        handle.create_dataset("cp", data=buffer.cp_channels_first())
        handle.create_dataset("commands", data=np.ascontiguousarray(buffer.commands[:n].T))
        handle.create_dataset("lateness_us", data=buffer.lateness_us[:n])
        dataset = handle.create_dataset("aux", data=aux)
        dataset.attrs["names"] = np.array(aux_names, dtype=h5py.string_dtype())
        dataset.attrs["units"] = np.array(aux_units, dtype=h5py.string_dtype())
        for key, value in attrs.items():
            handle.attrs[key] = value
        handle.attrs["samples"] = n
    os.replace(tmp, path)
    return path


__all__ = ["TraceBuffer", "write_trace"]
