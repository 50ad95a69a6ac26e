"""``lgpc sweep`` results (the CSV of sim_plant.sweep.write_csv) as the report reads them."""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from learner.errors import StoreError

REQUIRED_COLUMNS = (
    "period_samples",
    "on_samples",
    "st_h",
    "duty",
    "j_mean",
    "j_std",
    "c_mu_mean",
    "c_mu_std",
)


@dataclass(frozen=True)
class SweepCase:
    """One periodic forcing of the sweep: n_on samples ON every period, mean J and C_mu over seeds."""

    period: int
    on_samples: int
    st_h: float
    duty: float
    j_mean: float
    j_std: float
    c_mu_mean: float
    c_mu_std: float
    drag_coefficient: float | None
    actuation_efficiency: float | None
    power_saving: float | None

    def pattern(self, n_samples: int) -> NDArray[np.float64]:
        """The command: ``on_samples`` ON then OFF, repeated, over ``n_samples``."""
        one = np.zeros(self.period)
        one[: self.on_samples] = 1.0
        return np.resize(one, n_samples)

    @property
    def label(self) -> str:
        """St_H and duty, as the paper names a periodic forcing."""
        return f"periodic St_H {self.st_h:.2f}, DC {100 * self.duty:.0f} %"


def _optional(row: dict[str, str], name: str) -> float | None:
    text = (row.get(name) or "").strip()
    if not text:
        return None
    value = float(text)
    return value if math.isfinite(value) else None


def read_sweep(path: str | Path) -> list[SweepCase]:
    """Parse a sweep CSV; StoreError naming the file and what is wrong."""
    file = Path(path)
    try:
        with file.open(newline="") as handle:
            reader = csv.DictReader(handle)
            missing = [c for c in REQUIRED_COLUMNS if c not in (reader.fieldnames or [])]
            if missing:
                raise StoreError(
                    f"sweep CSV {str(file)!r} lacks columns {missing}; write it with `lgpc sweep --csv`"
                )
            cases = [
                SweepCase(
                    int(row["period_samples"]),
                    int(row["on_samples"]),
                    float(row["st_h"]),
                    float(row["duty"]),
                    float(row["j_mean"]),
                    float(row["j_std"]),
                    float(row["c_mu_mean"]),
                    float(row["c_mu_std"]),
                    _optional(row, "drag_coefficient"),
                    _optional(row, "actuation_efficiency"),
                    _optional(row, "power_saving"),
                )
                for row in reader
            ]
    except OSError as exc:
        raise StoreError(f"cannot read the sweep CSV {str(file)!r}: {exc.strerror}") from None
    except ValueError as exc:
        raise StoreError(f"sweep CSV {str(file)!r} has a bad value: {exc}") from None
    if not cases:
        raise StoreError(f"sweep CSV {str(file)!r} has no cases")
    return cases


def best_case(cases: list[SweepCase]) -> SweepCase:
    """The periodic forcing of lowest mean J: the reference J*."""
    return min(cases, key=lambda c: c.j_mean)
