"""The periodic-forcing reference (SIPF) on the simulated plant (``lgpc sweep`` runs it).

Every case is an exact command sequence (``PeriodicCase``: period N samples, n ON), with
at least 2 samples ON and 2 OFF so that the loop's 1 ms guard passes it unchanged. Each
case runs on several seeds; per seed, J = window mean Cp / the mean Cp of a baseline
measured on the same seed with the same timeline (valves OFF), as in batch mode.
``--protocol reference`` instead runs the note's reference protocol (2 s unforced, 10 s
forced, J = mean Cp / -C_b0), the one the reference table of sim_plant_model.md uses.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from multiprocessing import get_context
from pathlib import Path

import numpy as np

from sim_plant.config import PlantConfig
from sim_plant.energetics import energetics
from sim_plant.openloop import GUARD_MIN_SAMPLES, OFF_PATTERN, PeriodicCase, evaluate_pattern

PAPER_CASES: tuple[tuple[int, tuple[int, ...]], ...] = (
    (200, (50, 60, 66, 80, 100)),
    (100, (25, 30, 33, 40, 50)),
    (40, (10, 12, 16, 20)),
    (20, (5, 6, 8, 10)),
    (10, (3, 4, 5)),
    (8, (2, 4)),
    (6, (2, 3)),
    (5, (2,)),
    (4, (2,)),
)
"""(period, ON samples) of the paper's periodic forcing grid (sim_plant_model.md section 4)."""


def paper_cases() -> list[PeriodicCase]:
    """The 27 cases of the paper's grid (duties 25, 30, 33, 40, 50 % where feasible)."""
    return [PeriodicCase(period, n_on) for period, ons in PAPER_CASES for n_on in ons]


def all_cases(
    st_min: float,
    st_max: float,
    duties: Sequence[float] | None = None,
    duty_tolerance: float = 0.005,
    config: PlantConfig | None = None,
) -> list[PeriodicCase]:
    """Every whole-sample (period, n_on) with >= 2 ON and OFF and St_H in [st_min, st_max].

    With ``duties``, only the pairs within ``duty_tolerance`` of one of them.
    """
    if not 0 < st_min <= st_max:
        raise ValueError(f"St_H range [{st_min}, {st_max}] is empty; give 0 < st_min <= st_max")
    cfg = config if config is not None else PlantConfig()
    st_of_one_sample = cfg.strouhal(cfg.sample_rate_hz)
    shortest = max(2 * GUARD_MIN_SAMPLES, math.ceil(st_of_one_sample / st_max - 1e-9))
    longest = math.floor(st_of_one_sample / st_min + 1e-9)
    cases = []
    for period in range(shortest, longest + 1):
        for n_on in range(GUARD_MIN_SAMPLES, period - GUARD_MIN_SAMPLES + 1):
            duty = n_on / period
            if duties is None or any(abs(duty - d) <= duty_tolerance for d in duties):
                cases.append(PeriodicCase(period, n_on))
    return cases


@dataclass(frozen=True)
class SweepSettings:
    """How each case is evaluated."""

    seeds: tuple[int, ...] = (0, 1, 2, 3)
    protocol: str = "timeline"
    rest_s: float = 1.0
    settle_s: float = 0.5
    window_s: float = 10.0
    baseline_window_s: float = 10.0

    def __post_init__(self) -> None:
        if self.protocol not in ("timeline", "reference"):
            raise ValueError(f"protocol {self.protocol!r}: use 'timeline' or 'reference'")
        if not self.seeds:
            raise ValueError("give at least one seed")


@dataclass(frozen=True)
class SweepRow:
    """One case over every seed."""

    case: PeriodicCase
    st_h: float
    frequency_hz: float
    j: tuple[float, ...]
    c_mu: tuple[float, ...]
    v3: tuple[float, ...]
    baseline_mean_cp: tuple[float, ...]

    @property
    def j_mean(self) -> float:
        """Mean J over the seeds."""
        return float(np.mean(self.j))

    @property
    def j_std(self) -> float:
        """Seed-to-seed standard deviation of J (0 for one seed)."""
        return float(np.std(self.j, ddof=1)) if len(self.j) > 1 else 0.0

    @property
    def c_mu_mean(self) -> float:
        """Mean C_mu over the seeds."""
        return float(np.mean(self.c_mu))

    @property
    def c_mu_std(self) -> float:
        """Seed-to-seed standard deviation of C_mu."""
        return float(np.std(self.c_mu, ddof=1)) if len(self.c_mu) > 1 else 0.0

    def label(self) -> str:
        """Human-readable case name."""
        return (
            f"St_H {self.st_h:.2f} ({self.frequency_hz:.1f} Hz), duty {100 * self.case.duty:.1f} % "
            f"({self.case.n_on}/{self.case.period} samples)"
        )


def _evaluate_case(
    case: PeriodicCase, settings: SweepSettings, config: PlantConfig, baselines: dict[int, float]
) -> SweepRow:
    js, c_mus, v3s, bases = [], [], [], []
    for seed in settings.seeds:
        if settings.protocol == "reference":
            means = evaluate_pattern(
                case.pattern(), seed, rest_s=2.0, settle_s=0.0, window_s=10.0, config=config
            )
            reference = -config.c_b0
        else:
            means = evaluate_pattern(
                case.pattern(), seed, settings.rest_s, settings.settle_s, settings.window_s, config=config
            )
            reference = baselines[seed]
        js.append(means.mean_cp / reference)
        c_mus.append(means.c_mu)
        v3s.append(means.v3)
        bases.append(reference)
    return SweepRow(
        case=case,
        st_h=case.st_h(config),
        frequency_hz=case.frequency_hz(config.sample_rate_hz),
        j=tuple(js),
        c_mu=tuple(c_mus),
        v3=tuple(v3s),
        baseline_mean_cp=tuple(bases),
    )


def measure_baselines(settings: SweepSettings, config: PlantConfig) -> dict[int, float]:
    """Valves-OFF mean Cp per seed, same timeline, window ``baseline_window_s``."""
    return {
        seed: evaluate_pattern(
            OFF_PATTERN, seed, settings.rest_s, settings.settle_s, settings.baseline_window_s, config=config
        ).mean_cp
        for seed in settings.seeds
    }


def run_sweep(
    cases: Sequence[PeriodicCase],
    settings: SweepSettings | None = None,
    config: PlantConfig | None = None,
    workers: int = 1,
) -> list[SweepRow]:
    """Evaluate every case on every seed (``workers`` > 1: a spawn process pool)."""
    s = settings if settings is not None else SweepSettings()
    cfg = config if config is not None else PlantConfig()
    if workers < 1:
        raise ValueError(f"workers = {workers}; give 1 or more")
    baselines = measure_baselines(s, cfg) if s.protocol == "timeline" else {}
    if workers == 1 or len(cases) < 2:
        return [_evaluate_case(case, s, cfg, baselines) for case in cases]
    with ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn")) as pool:
        futures = [pool.submit(_evaluate_case, case, s, cfg, baselines) for case in cases]
        return [f.result() for f in futures]


def best_row(rows: Sequence[SweepRow]) -> SweepRow:
    """The case with the lowest mean J."""
    if not rows:
        raise ValueError("no sweep rows")
    return min(rows, key=lambda r: r.j_mean)


CSV_COLUMNS: tuple[str, ...] = (
    "period_samples",
    "on_samples",
    "frequency_hz",
    "st_h",
    "duty",
    "n_seeds",
    "j_mean",
    "j_std",
    "c_mu_mean",
    "c_mu_std",
    "drag_coefficient",
    "actuation_efficiency",
    "power_saving",
    "best",
)


def _summary(row: SweepRow, config: PlantConfig, best: SweepRow) -> dict[str, object]:
    e = energetics(config, row.j_mean, row.c_mu_mean / config.jet_area_ratio, float(np.mean(row.v3)))
    return {
        "period_samples": row.case.period,
        "on_samples": row.case.n_on,
        "frequency_hz": f"{row.frequency_hz:.4f}",
        "st_h": f"{row.st_h:.4f}",
        "duty": f"{row.case.duty:.4f}",
        "n_seeds": len(row.j),
        "j_mean": f"{row.j_mean:.5f}",
        "j_std": f"{row.j_std:.5f}",
        "c_mu_mean": f"{row.c_mu_mean:.6e}",
        "c_mu_std": f"{row.c_mu_std:.3e}",
        "drag_coefficient": f"{e['drag_coefficient']:.5f}",
        "actuation_efficiency": f"{e.get('actuation_efficiency', float('nan')):.4f}",
        "power_saving": f"{e['power_saving']:.5f}",
        "best": int(row is best),
    }


def write_csv(rows: Sequence[SweepRow], path: str | Path, config: PlantConfig | None = None) -> None:
    """One line per case: means and seed spreads of J and C_mu, energetics, the best flagged."""
    cfg = config if config is not None else PlantConfig()
    best = best_row(rows)
    with open(path, "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(CSV_COLUMNS))
        writer.writeheader()
        for row in rows:
            writer.writerow(_summary(row, cfg, best))


def write_per_seed_csv(rows: Sequence[SweepRow], path: str | Path) -> None:
    """One line per (case, seed): J, C_mu and the baseline mean Cp used."""
    with open(path, "w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(
            ["period_samples", "on_samples", "st_h", "duty", "seed_index", "j", "c_mu", "baseline_mean_cp"]
        )
        for row in rows:
            for index, (j, c_mu, base) in enumerate(zip(row.j, row.c_mu, row.baseline_mean_cp, strict=True)):
                writer.writerow(
                    [
                        row.case.period,
                        row.case.n_on,
                        f"{row.st_h:.4f}",
                        f"{row.case.duty:.4f}",
                        index,
                        f"{j:.6f}",
                        f"{c_mu:.6e}",
                        f"{base:.6f}",
                    ]
                )
