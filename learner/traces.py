"""Sensor traces as compressed blobs: Cp as float32 (N x 16), commands as uint8 (N x 4), zlib."""

from __future__ import annotations

import zlib
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from protocol.constants import N_VALVE_LINES


@dataclass(frozen=True)
class TraceBlob:
    """A trace ready for the store: ``cp`` and ``commands`` are zlib-compressed C-order arrays."""

    start_sample: int
    n_samples: int
    n_channels: int
    cp: bytes
    commands: bytes | None = None

    def cp_array(self) -> NDArray[np.float32]:
        """Cp, shape (n_samples, n_channels), float32."""
        return decode_cp(self.cp, self.n_samples, self.n_channels)

    def commands_array(self) -> NDArray[np.uint8] | None:
        """Valve lines applied, shape (n_samples, 4), or None when not recorded."""
        if self.commands is None:
            return None
        return decode_commands(self.commands, self.n_samples)


def encode_trace(
    cp: NDArray[np.floating],
    commands: NDArray[np.integer] | None = None,
    start_sample: int = 0,
    level: int = 1,
) -> TraceBlob:
    """Compress a (N x channels) Cp array (to float32) and optional (N x 4) commands."""
    array = np.ascontiguousarray(cp, dtype=np.float32)
    if array.ndim != 2:
        raise ValueError(f"a trace is N x channels; got shape {array.shape}")
    packed_commands = None
    if commands is not None:
        lines = np.ascontiguousarray(commands, dtype=np.uint8)
        if lines.shape != (array.shape[0], N_VALVE_LINES):
            raise ValueError(f"commands must be {array.shape[0]} x {N_VALVE_LINES}; got {lines.shape}")
        packed_commands = zlib.compress(lines.tobytes(), level)
    return TraceBlob(
        start_sample=int(start_sample),
        n_samples=int(array.shape[0]),
        n_channels=int(array.shape[1]),
        cp=zlib.compress(array.tobytes(), level),
        commands=packed_commands,
    )


def decode_cp(blob: bytes, n_samples: int, n_channels: int) -> NDArray[np.float32]:
    """Inverse of the Cp part of ``encode_trace``."""
    return np.frombuffer(zlib.decompress(blob), dtype=np.float32).reshape(n_samples, n_channels)


def decode_commands(blob: bytes, n_samples: int) -> NDArray[np.uint8]:
    """Inverse of the commands part of ``encode_trace``."""
    return np.frombuffer(zlib.decompress(blob), dtype=np.uint8).reshape(n_samples, N_VALVE_LINES)
