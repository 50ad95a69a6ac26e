"""Wind-off zeros (``lgpc rig zero``): the voltages that make each tap read Cp 0, written into the rig file.

The loop maps volts to Cp linearly (protocol.rig.RigConfig.cp_calibration), so a wind-off
mean Cp_i measured at dynamic pressure q moves that tap's zero by Cp_i q / gain_i volts.
The rig file is edited in place, its comments kept, after a timestamped backup.
"""

from __future__ import annotations

import shutil
import tomllib
from collections.abc import Sequence
from datetime import UTC, datetime
from pathlib import Path

from learner.errors import ConfigError
from protocol.rig import RigConfig


def new_zeros(rig: RigConfig, mean_cp: Sequence[float], q_pa: float) -> list[float]:
    """Each sensor's ``wind_off_zero_v`` that turns its wind-off mean Cp into 0."""
    if len(mean_cp) != len(rig.sensors):
        raise ConfigError(f"{len(mean_cp)} tap means for a rig of {len(rig.sensors)} sensors")
    return [
        sensor.wind_off_zero_v + cp * q_pa / sensor.gain_pa_per_v
        for sensor, cp in zip(rig.sensors, mean_cp, strict=True)
    ]


def write_zeros(path: str | Path, zeros: Sequence[float]) -> Path:
    """Set ``wind_off_zero_v`` of every ``[[sensors]]`` table of ``path``; return the backup's path."""
    file = Path(path)
    text = file.read_text()
    lines = text.splitlines(keepends=True)
    headers = [i for i, line in enumerate(lines) if line.strip().startswith("[")]
    blocks = [i for i in headers if line_is(lines[i], "[[sensors]]")]
    if len(blocks) != len(zeros):
        raise ConfigError(
            f"rig file {str(file)!r} has {len(blocks)} [[sensors]] tables, not {len(zeros)}; "
            "write each sensor as its own [[sensors]] table to let `lgpc rig zero --write` edit it"
        )
    for start, zero in sorted(zip(blocks, zeros, strict=True), reverse=True):
        end = next((i for i in headers if i > start), len(lines))
        assignment = f"wind_off_zero_v = {zero!r}\n"
        existing = [i for i in range(start + 1, end) if lines[i].split("=")[0].strip() == "wind_off_zero_v"]
        if existing:
            lines[existing[0]] = assignment
        else:
            last = max([i for i in range(start, end) if lines[i].strip()], default=start)
            lines.insert(last + 1, assignment)
    updated = "".join(lines)
    check = RigConfig.model_validate(tomllib.loads(updated))
    if [s.wind_off_zero_v for s in check.sensors] != list(zeros):
        raise ConfigError(f"rig file {str(file)!r}: the zeros did not read back; edit it by hand")
    stamp = datetime.now(UTC).strftime("%Y%m%dT%H%M%SZ")
    backup = file.with_name(f"{file.name}.{stamp}.bak")
    shutil.copy2(file, backup)
    temporary = file.with_name(f".{file.name}.tmp")
    temporary.write_text(updated)
    temporary.replace(file)
    return backup


def line_is(line: str, header: str) -> bool:
    """True when ``line`` is the table header ``header`` (spaces and a trailing comment allowed)."""
    return line.split("#")[0].replace(" ", "").strip() == header
