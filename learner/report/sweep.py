"""``lgpc sweep`` results (the CSV of sim_plant.sweep.write_csv) as the report reads them."""

from __future__ import annotations

import csv
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from learner.errors import StoreError

if TYPE_CHECKING:
    from sim_plant.config import PlantConfig
    from sim_plant.sweep import SweepRow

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


def cases_from_rows(rows: Sequence[SweepRow], config: PlantConfig) -> list[SweepCase]:
    """The report's cases from fresh sweep rows (as if their CSV had been read back)."""
    from sim_plant.energetics import energetics

    cases = []
    for row in rows:
        e = energetics(config, row.j_mean, row.c_mu_mean / config.jet_area_ratio, float(np.mean(row.v3)))
        cases.append(
            SweepCase(
                row.case.period,
                row.case.n_on,
                row.st_h,
                row.case.duty,
                row.j_mean,
                row.j_std,
                row.c_mu_mean,
                row.c_mu_std,
                e.get("drag_coefficient"),
                e.get("actuation_efficiency"),
                e.get("power_saving"),
            )
        )
    return cases
