"""Command sequences for ``lgpc rig replay FILE``: CSV or NPY, N x 4 (or N x 1 for all lines) of 0/1."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from learner.errors import ConfigError
from protocol.constants import N_VALVE_LINES


def read_commands(path: str | Path) -> NDArray[np.uint8]:
    """The N x 4 uint8 commands of ``path`` (.npy, else CSV; a header line is skipped)."""
    file = Path(path)
    if not file.is_file():
        raise ConfigError(f"replay file {str(file)!r} does not exist")
    try:
        data = np.load(file, allow_pickle=False) if file.suffix == ".npy" else _read_csv(file)
    except (OSError, ValueError) as exc:
        raise ConfigError(f"replay file {str(file)!r}: cannot read it ({exc})") from None
    return as_commands(np.asarray(data), str(file))


def _read_csv(file: Path) -> NDArray[np.float64]:
    lines = [line for line in file.read_text().splitlines() if line.strip() and not line.startswith("#")]
    if lines and not _numeric(lines[0]):
        lines = lines[1:]
    rows = [[float(cell) for cell in line.replace(";", ",").split(",")] for line in lines]
    widths = {len(row) for row in rows}
    if len(widths) > 1:
        raise ValueError(f"rows have {sorted(widths)} columns; give the same number on every row")
    return np.asarray(rows, dtype=np.float64)


def _numeric(line: str) -> bool:
    try:
        [float(cell) for cell in line.replace(";", ",").split(",")]
    except ValueError:
        return False
    return True


def as_commands(data: NDArray[np.generic], where: str) -> NDArray[np.uint8]:
    """Check shape and values; a single column drives all four lines."""
    if data.ndim == 1:
        data = data[:, None]
    if data.ndim != 2 or data.shape[1] not in (1, N_VALVE_LINES) or data.shape[0] == 0:
        raise ConfigError(
            f"replay file {where!r} has shape {data.shape}; give N rows of 4 columns "
            "(top, bottom, left, right) or of 1 column, each 0 (OFF) or 1 (ON)"
        )
    if not np.issubdtype(data.dtype, np.number) and data.dtype != np.bool_:
        raise ConfigError(f"replay file {where!r} holds {data.dtype} values; give 0 and 1")
    bad = np.argwhere((data != 0) & (data != 1))
    if bad.size:
        row, column = (int(v) for v in bad[0])
        raise ConfigError(
            f"replay file {where!r} row {row + 1} column {column + 1} is {data[row, column].item()!r}; "
            "a command is 0 (OFF) or 1 (ON)"
        )
    commands = np.ascontiguousarray(data, dtype=np.uint8)
    if commands.shape[1] == 1:
        commands = np.ascontiguousarray(np.repeat(commands, N_VALVE_LINES, axis=1))
    return commands
