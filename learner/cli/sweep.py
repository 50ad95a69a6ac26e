"""``lgpc sweep``: the periodic-forcing reference (SIPF) on the simulated plant, CSV and figure."""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from learner.errors import ConfigError


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """The ``sweep`` subcommand and its options."""
    parser: argparse.ArgumentParser = subparsers.add_parser(
        "sweep",
        help="the periodic-forcing reference (SIPF) on the simulated plant",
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
        help="override one plant parameter (repeatable), e.g. --set ps_bar=3.0 (see docs/sim_plant.md)",
    )
    parser.add_argument(
        "--csv", type=Path, default=Path("sweep.csv"), help="where the results go (default ./sweep.csv)"
    )
    parser.add_argument("--per-seed-csv", type=Path, default=None)
    parser.add_argument("--figure", type=Path, default=None, help="PNG of J and C_mu against St_H by duty")
    parser.add_argument("--workers", type=int, default=1)
    return parser


def parse_duties(text: str | None) -> list[float] | None:
    """``25,30,0.4`` -> [0.25, 0.3, 0.4] (percent above 1); ConfigError outside (0, 1)."""
    if text is None:
        return None
    try:
        values = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise ConfigError(f"--duties {text!r}: give comma-separated numbers, e.g. 25,33.3,50") from None
    duties = [v / 100.0 if v > 1.0 else v for v in values]
    for d in duties:
        if not 0 < d < 1:
            raise ConfigError(f"--duties: duty {d:g} is not in (0, 1) (or 0..100 %)")
    return duties


def parse_overrides(items: Sequence[str]) -> dict[str, object]:
    """``--set NAME=VALUE`` items as a mapping (booleans, ints and floats parsed)."""
    out: dict[str, object] = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep or not name.strip():
            raise ConfigError(f"--set {item!r}: use NAME=VALUE, e.g. --set ps_bar=3.0")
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


def _plant(args: argparse.Namespace) -> Any:
    from learner.plant_config import resolve_plant

    return resolve_plant(args.plant_config, args.variant, parse_overrides(args.set), "--set ")


def run(args: argparse.Namespace) -> int:
    """Run the sweep; print every case, the unforced reference and the best; write CSV (and PNG)."""
    from sim_plant.sweep import (
        SweepSettings,
        all_cases,
        best_row,
        paper_cases,
        run_sweep,
        write_csv,
        write_per_seed_csv,
    )

    config = _plant(args)
    if args.seeds < 1:
        raise ConfigError(f"--seeds {args.seeds}: give at least 1")
    if args.workers < 1:
        raise ConfigError(f"--workers {args.workers}: give at least 1")
    try:
        settings = SweepSettings(
            seeds=tuple(range(args.first_seed, args.first_seed + args.seeds)),
            protocol=args.protocol,
            rest_s=args.rest_s,
            settle_s=args.settle_s,
            window_s=args.window_s,
            baseline_window_s=args.baseline_window_s,
        )
        if args.cases == "paper":
            cases = paper_cases()
        else:
            cases = all_cases(args.st_min, args.st_max, parse_duties(args.duties), config=config)
    except ValueError as exc:
        raise ConfigError(str(exc)) from None
    if not cases:
        raise ConfigError("no case matches the St_H range and duties given; widen --st-min/--st-max")
    csv_path = args.csv.resolve()
    if not csv_path.parent.is_dir():
        raise ConfigError(f"--csv {args.csv}: folder {str(csv_path.parent)!r} does not exist; create it")
    print(
        f"sweep: {len(cases)} cases x {len(settings.seeds)} seeds (protocol {settings.protocol}); "
        f"results go to {csv_path}"
    )
    rows = run_sweep(cases, settings, config, workers=args.workers)
    write_csv(rows, csv_path, config)
    if args.per_seed_csv is not None:
        write_per_seed_csv(rows, args.per_seed_csv)
    print(unforced_line(rows, settings, config))
    best = best_row(rows)
    for row in rows:
        print(
            f"{row.label():60s} J = {row.j_mean:.3f} +- {row.j_std:.3f}   C_mu = {1e3 * row.c_mu_mean:.2f}e-3"
        )
    print(
        f"best: {best.label()}: J = {best.j_mean:.3f} +- {best.j_std:.3f}, "
        f"C_mu = {1e3 * best.c_mu_mean:.2f}e-3 ({len(settings.seeds)} seeds, protocol {settings.protocol})"
    )
    print(f"wrote {csv_path}")
    if args.per_seed_csv is not None:
        print(f"wrote {args.per_seed_csv.resolve()}")
    if args.figure is not None:
        from learner.report.figures import plot_sweep
        from learner.report.sweep import cases_from_rows

        plot_sweep(cases_from_rows(rows, config), args.figure)
        print(f"wrote {args.figure.resolve()}")
    return 0


def unforced_line(rows: Sequence[Any], settings: Any, config: Any) -> str:
    """What "unforced" is on this protocol: the valves-OFF mean Cp every J is divided by, and its J."""
    import numpy as np

    from sim_plant.openloop import OFF_PATTERN, evaluate_pattern

    if settings.protocol == "timeline":
        base = float(np.mean(rows[0].baseline_mean_cp))
        return (
            f"unforced (valves OFF, same timeline and seeds): mean Cp = {base:.4f}, J = 1.000 "
            "(every J is the forced mean Cp over this)"
        )
    js = [
        evaluate_pattern(OFF_PATTERN, seed, rest_s=2.0, settle_s=0.0, window_s=10.0, config=config).mean_cp
        / -config.c_b0
        for seed in settings.seeds
    ]
    return f"unforced (valves OFF, reference protocol): J = {float(np.mean(js)):.3f} (mean Cp / -C_b0)"
