"""The periodic-forcing sweep: case grids, evaluation, CSV (its CLI: tests/unit/learner/test_cli_sweep.py)."""

from __future__ import annotations

import csv
import subprocess
import sys
from pathlib import Path

import pytest

from sim_plant.openloop import PeriodicCase
from sim_plant.sweep import (
    SweepSettings,
    all_cases,
    best_row,
    paper_cases,
    run_sweep,
    write_csv,
    write_per_seed_csv,
)

ROOT = Path(__file__).resolve().parents[3]
QUICK = SweepSettings(seeds=(0, 1), rest_s=0.2, settle_s=0.1, window_s=0.5, baseline_window_s=0.5)


def test___paper_cases___are_the_27_of_the_reference_table() -> None:
    cases = paper_cases()
    assert len(cases) == 27
    assert PeriodicCase(6, 2) in cases and PeriodicCase(200, 66) in cases and PeriodicCase(4, 2) in cases
    assert all(c.n_on >= 2 and c.period - c.n_on >= 2 for c in cases)


def test___all_cases___enumerates_every_whole_sample_pair_in_the_range() -> None:
    cases = all_cases(6.0, 7.0)
    assert cases == [PeriodicCase(6, 2), PeriodicCase(6, 3), PeriodicCase(6, 4)]
    wide = all_cases(0.2, 10.0)
    assert {c.period for c in wide} == set(range(4, 199))
    assert len(wide) == sum(p - 3 for p in range(4, 199))
    thirds = all_cases(1.0, 10.0, duties=[1 / 3])
    assert PeriodicCase(6, 2) in thirds and all(abs(c.duty - 1 / 3) <= 0.005 for c in thirds)
    with pytest.raises(ValueError, match="empty"):
        all_cases(5.0, 1.0)


def test___run_sweep___uses_a_same_seed_baseline_and_names_the_best() -> None:
    rows = run_sweep([PeriodicCase(100, 30), PeriodicCase(6, 2)], QUICK)
    assert [r.case for r in rows] == [PeriodicCase(100, 30), PeriodicCase(6, 2)]
    assert rows[1].j_mean < 0.8 < 1.1 < rows[0].j_mean
    assert best_row(rows).case == PeriodicCase(6, 2)
    assert len(set(rows[0].baseline_mean_cp)) == 2 and rows[0].baseline_mean_cp == rows[1].baseline_mean_cp
    assert rows[1].c_mu_mean > 0.005 and rows[1].st_h == pytest.approx(6.6)


def test___reference_protocol___divides_by_minus_cb0() -> None:
    rows = run_sweep([PeriodicCase(6, 2)], SweepSettings(seeds=(0,), protocol="reference"))
    assert rows[0].baseline_mean_cp == (-0.2,)
    assert rows[0].j_mean == pytest.approx(0.664, abs=0.03)


def test___csv___one_line_per_case_with_the_best_flagged(tmp_path: Path) -> None:
    rows = run_sweep([PeriodicCase(100, 30), PeriodicCase(6, 2)], QUICK)
    write_csv(rows, tmp_path / "s.csv")
    write_per_seed_csv(rows, tmp_path / "seeds.csv")
    with open(tmp_path / "s.csv") as handle:
        table = list(csv.DictReader(handle))
    assert [int(r["best"]) for r in table] == [0, 1]
    assert float(table[1]["j_mean"]) == pytest.approx(rows[1].j_mean, abs=1e-5)
    assert float(table[0]["actuation_efficiency"]) < 0 < float(table[1]["actuation_efficiency"])
    with open(tmp_path / "seeds.csv") as handle:
        assert len(list(csv.reader(handle))) == 1 + 2 * 2


def test___settings___are_validated() -> None:
    with pytest.raises(ValueError, match="protocol"):
        SweepSettings(protocol="other")
    with pytest.raises(ValueError, match="seed"):
        SweepSettings(seeds=())
    with pytest.raises(ValueError, match="workers"):
        run_sweep([PeriodicCase(6, 2)], QUICK, workers=0)


def test___importing_the_sweep___does_not_load_matplotlib() -> None:
    code = "import sys, sim_plant, sim_plant.sweep; print('matplotlib' in sys.modules)"
    done = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "False"
