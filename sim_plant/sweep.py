"""The periodic-forcing reference (SIPF) on the simulated plant: the ``lgpc sweep`` command.

Every case is an exact command sequence (``PeriodicCase``: period N samples, n ON), with
at least 2 samples ON and 2 OFF so that the loop's 1 ms guard passes it unchanged. Each
case runs on several seeds; per seed, J = window mean Cp / the mean Cp of a baseline
measured on the same seed with the same timeline (valves OFF), as in batch mode.
``--protocol reference`` instead runs the note's reference protocol (2 s unforced, 10 s
forced, J = mean Cp / -C_b0), the one the reference table of sim_plant_model.md uses.
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from multiprocessing import get_context
from pathlib import Path

import numpy as np

from sim_plant.config import PlantCatalog, PlantConfig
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


def _parse_duties(text: str | None) -> list[float] | None:
    if text is None:
        return None
    values = [float(v) for v in text.split(",") if v.strip()]
    duties = [v / 100.0 if v > 1.0 else v for v in values]
    for d in duties:
        if not 0 < d < 1:
            raise argparse.ArgumentTypeError(f"duty {d} is not in (0, 1) (or 0..100 %)")
    return duties


def build_parser() -> argparse.ArgumentParser:
    """The ``lgpc sweep`` options."""
    parser = argparse.ArgumentParser(
        prog="lgpc sweep",
        description="Periodic-forcing reference on the simulated plant: J and C_mu per (St_H, duty).",
    )
    parser.add_argument(
        "--cases",
        choices=("paper", "all"),
        default="paper",
        help="the paper's 27 cases, or every whole-sample pair in the St_H range",
    )
    parser.add_argument("--st-min", type=float, default=0.2, help="lowest St_H (--cases all)")
    parser.add_argument("--st-max", type=float, default=10.0, help="highest St_H (--cases all)")
    parser.add_argument(
        "--duties", default=None, help="comma-separated duties to keep (--cases all), e.g. 25,30,33.3,40,50"
    )
    parser.add_argument("--seeds", type=int, default=4, help="number of seeds (0, 1, ..., n-1)")
    parser.add_argument("--first-seed", type=int, default=0)
    parser.add_argument("--protocol", choices=("timeline", "reference"), default="timeline")
    parser.add_argument("--rest-s", type=float, default=1.0)
    parser.add_argument("--settle-s", type=float, default=0.5)
    parser.add_argument("--window-s", type=float, default=10.0)
    parser.add_argument("--baseline-window-s", type=float, default=10.0)
    parser.add_argument("--plant-config", type=Path, default=None, help="TOML file with a [plant] table")
    parser.add_argument("--variant", default="default", help="named plant variant")
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="override one plant parameter (repeatable), e.g. --set ps_bar=3.0",
    )
    parser.add_argument("--csv", type=Path, default=Path("sweep.csv"))
    parser.add_argument("--per-seed-csv", type=Path, default=None)
    parser.add_argument("--figure", type=Path, default=None, help="PNG of J and C_mu against St_H by duty")
    parser.add_argument("--workers", type=int, default=1)
    return parser


def _overrides(items: Sequence[str]) -> dict[str, object]:
    out: dict[str, object] = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep or not name.strip():
            raise ValueError(f"--set {item!r}: use NAME=VALUE, e.g. --set ps_bar=3.0")
        text = value.strip()
        parsed: object
        if text.lower() in ("true", "false"):
            parsed = text.lower() == "true"
        else:
            try:
                parsed = int(text)
            except ValueError:
                try:
                    parsed = float(text)
                except ValueError:
                    parsed = text
        out[name.strip()] = parsed
    return out


def run_sweep_cli(args: Sequence[str] | None = None) -> int:
    """Entry of ``lgpc sweep``: parse ``args`` (argv without the program), run, write CSV (and PNG)."""
    parser = build_parser()
    ns = parser.parse_args(list(args) if args is not None else sys.argv[1:])
    try:
        catalog = PlantCatalog() if ns.plant_config is None else PlantCatalog.from_toml(ns.plant_config)
        config = catalog.resolve(ns.variant)
        if ns.set:
            config = config.with_overrides(**_overrides(ns.set))
        if ns.seeds < 1:
            raise ValueError(f"--seeds {ns.seeds}: give at least 1")
        settings = SweepSettings(
            seeds=tuple(range(ns.first_seed, ns.first_seed + ns.seeds)),
            protocol=ns.protocol,
            rest_s=ns.rest_s,
            settle_s=ns.settle_s,
            window_s=ns.window_s,
            baseline_window_s=ns.baseline_window_s,
        )
        if ns.cases == "paper":
            cases = paper_cases()
        else:
            cases = all_cases(ns.st_min, ns.st_max, _parse_duties(ns.duties), config=config)
        if not cases:
            raise ValueError("no case matches the St_H range and duties given")
    except (ValueError, KeyError, OSError) as exc:
        print(f"lgpc sweep: error: {exc}", file=sys.stderr)
        return 2
    rows = run_sweep(cases, settings, config, workers=ns.workers)
    write_csv(rows, ns.csv, config)
    if ns.per_seed_csv is not None:
        write_per_seed_csv(rows, ns.per_seed_csv)
    best = best_row(rows)
    for row in rows:
        print(
            f"{row.label():60s} J = {row.j_mean:.3f} +- {row.j_std:.3f}   C_mu = {1e3 * row.c_mu_mean:.2f}e-3"
        )
    print(
        f"best: {best.label()}: J = {best.j_mean:.3f} +- {best.j_std:.3f}, "
        f"C_mu = {1e3 * best.c_mu_mean:.2f}e-3 ({len(settings.seeds)} seeds, protocol {settings.protocol})"
    )
    print(f"wrote {ns.csv}")
    if ns.figure is not None:
        from sim_plant.sweep_figure import plot_sweep

        plot_sweep(rows, ns.figure)
        print(f"wrote {ns.figure}")
    return 0
