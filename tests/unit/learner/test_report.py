"""``write_report`` end to end on a tiny in-process campaign: index.html, figures, escaping, numbers."""

from __future__ import annotations

import html
import re
from pathlib import Path

import numpy as np
import pytest

from learner.config import merge_tables, validate_config
from learner.engine import Campaign
from learner.errors import StoreError
from learner.evaluators.inprocess import InProcessEvaluator
from learner.presets import preset_data
from learner.report import write_report
from learner.report.analysis import best_laws, law_map, reference
from learner.report.commands import CommandGenerator, comparison_start
from learner.report.data import load_campaign
from learner.report.sweep import best_case, read_sweep
from learner.report.writer import FIGURES
from learner.store import CampaignStore
from sim_plant.openloop import PeriodicCase
from sim_plant.sweep import SweepRow, write_csv

DESCRIPTION = "tiny <script>alert('x')</script> & co"
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def tiny_config() -> object:
    data = merge_tables(
        preset_data("SIMFF"),
        {
            "description": DESCRIPTION,
            "evolution": {"population": 24, "tournament": 3},
            "timeline": {"window_s": 0.5, "baseline_window_s": 0.5, "settle_s": 0.1, "rest_s": 0.1},
            "refinements": {"reevaluate_top": 2, "reevaluations": 2},
            "seeding": {"periodic_grid": "paper"},
            "stopping": {"generations": 2},
            "traces": {"short_s": 0.5},
        },
    )
    return validate_config(data)


def sweep_csv(path: Path) -> Path:
    rows = [
        SweepRow(PeriodicCase(6, 2), 6.6, 333.3, (0.66, 0.67), (9.6e-3, 9.7e-3), (0.02, 0.02), (-0.2, -0.2)),
        SweepRow(PeriodicCase(5, 2), 7.92, 400.0, (0.67, 0.68), (1.0e-2, 1.0e-2), (0.02, 0.02), (-0.2, -0.2)),
        SweepRow(
            PeriodicCase(100, 30), 0.4, 20.0, (1.40, 1.42), (8.6e-3, 8.6e-3), (0.02, 0.02), (-0.2, -0.2)
        ),
        SweepRow(
            PeriodicCase(10, 5), 3.96, 200.0, (0.70, 0.71), (1.1e-2, 1.1e-2), (0.03, 0.03), (-0.2, -0.2)
        ),
    ]
    write_csv(rows, path)
    return path


@pytest.fixture(scope="module")
def campaign_store(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("campaign") / "tiny.db"
    store = CampaignStore(path)
    try:
        Campaign(tiny_config(), 5, store, InProcessEvaluator(), render_expressions=False).run()  # type: ignore[arg-type]
    finally:
        store.close()
    return path


@pytest.fixture(scope="module")
def report(campaign_store: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("report")
    return write_report(campaign_store, folder / "out", sweep_csv(folder / "sweep.csv"))


def test___tiny_campaign___index_and_every_figure_are_written(report: Path) -> None:
    assert report.name == "index.html"
    text = report.read_text(encoding="utf-8")
    for name in FIGURES:
        figure = report.parent / name
        assert figure.read_bytes()[:8] == PNG_MAGIC, name
        assert f'src="{name}"' in text
    assert 'class="missing"' not in text


def test___store_text___is_escaped_in_the_page(report: Path) -> None:
    text = report.read_text(encoding="utf-8")
    assert "<script>" not in text
    assert html.escape(DESCRIPTION, quote=True) in text


def test___summary___names_the_campaign_best_law_and_reference(report: Path, campaign_store: Path) -> None:
    text = html.unescape(report.read_text(encoding="utf-8"))
    store = CampaignStore(campaign_store, create=False)
    try:
        best = store.query("SELECT cost FROM rankings WHERE generation = 2 AND rank = 1")[0]["cost"]
        evaluations = store.query("SELECT COUNT(*) AS n FROM evaluations")[0]["n"]
    finally:
        store.close()
    assert "tiny" in text and "SIMFF" in text
    assert re.search(rf"best J</td><td>{best:.4f}", text)
    assert f"<td>evaluations</td><td>{evaluations} (" in text
    assert "J* periodic reference</td><td>0.6650" in text


def test___best_laws___distinct_commands_and_exact_duty(campaign_store: Path) -> None:
    data = load_campaign(campaign_store)
    try:
        found = best_laws(data, CommandGenerator())
        assert 1 <= len(found) <= 4
        signatures = {law.command.tobytes() for law in found}
        assert len(signatures) == len(found)
        for law in found:
            on = round(law.duty * law.command.size)
            assert law.duty == on / law.command.size
            assert law.period_lines.shape == (law.period_samples, 1)
        ref = reference(data, None)
        assert ref is not None and ref.source.startswith("periodic-forcing laws")
    finally:
        data.close()


def test___regenerated_commands___match_the_recorded_lines_of_harmonic_laws(campaign_store: Path) -> None:
    data = load_campaign(campaign_store)
    generator = CommandGenerator()
    try:
        checked = 0
        for e in data.evaluations:
            if e.kind != "law" or (e.idx, "short") not in data.trace_index:
                continue
            info = data.laws[e.law_hash or ""]
            trace = data.trace(e.idx, "short")
            assert trace is not None and trace.lines is not None
            if not info.reads_only_harmonics:
                continue
            start = comparison_start(trace.n_samples) + 4
            regenerated = generator.lines(info.law, trace.cp, trace.k0)
            assert np.array_equal(regenerated[start:, 0], trace.lines[start:, 0])
            checked += 1
        assert checked > 5
    finally:
        data.close()


def test___law_map___one_point_per_evaluated_individual_and_alpha_balances_the_terms(
    campaign_store: Path,
) -> None:
    data = load_campaign(campaign_store)
    try:
        evaluated = [i for i in data.individuals if i.evaluated]
        result = law_map(data, CommandGenerator())
        assert result is not None
        assert result.coordinates.shape == (len(evaluated), 2)
        assert result.left_out == len(data.individuals) - len(evaluated)
        assert result.alpha > 0
        assert set(result.clusters.labels.tolist()) == set(range(result.clusters.centroids.shape[0]))
    finally:
        data.close()


def test___sweep_csv___round_trips_and_names_the_best_case(tmp_path: Path) -> None:
    cases = read_sweep(sweep_csv(tmp_path / "s.csv"))
    assert len(cases) == 4
    best = best_case(cases)
    assert (best.period, best.on_samples) == (6, 2)
    assert best.j_mean == pytest.approx(0.665)
    assert best.pattern(12).tolist() == [1, 1, 0, 0, 0, 0] * 2
    (tmp_path / "bad.csv").write_text("st_h,duty\n1,0.5\n")
    with pytest.raises(StoreError, match="lacks columns"):
        read_sweep(tmp_path / "bad.csv")


def test___missing_store___is_a_clear_error(tmp_path: Path) -> None:
    with pytest.raises(StoreError, match="does not exist"):
        write_report(tmp_path / "none.db", tmp_path / "out")


def test___store_without_ranked_generations___page_says_what_is_missing(tmp_path: Path) -> None:
    store = CampaignStore(tmp_path / "empty.db")
    store.initialise({"preset": "SIMO", "config_json": "{}"})
    store.close()
    index = write_report(tmp_path / "empty.db", tmp_path / "out")
    text = index.read_text(encoding="utf-8")
    assert text.count('class="missing"') == 9  # one per section, the Pareto front and timing table included
    assert not any((index.parent / name).exists() for name in FIGURES)
