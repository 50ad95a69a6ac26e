"""The report's Pareto front of (J, C_mu): the front itself, the law points and the section."""

from __future__ import annotations

import html
from pathlib import Path

from hypothesis import given, settings
from hypothesis import strategies as st

from learner.config import merge_tables, validate_config
from learner.engine import Campaign
from learner.evaluators.inprocess import InProcessEvaluator
from learner.presets import preset_data
from learner.report import write_report
from learner.report.data import load_campaign
from learner.report.pareto import LawPoint, law_points, pareto_front
from learner.report.pareto_figure import pareto_section
from learner.store import CampaignStore
from tests.unit.learner.campaign_fakes import SMALL, FakeEvaluator, run_campaign

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def point(name: str, j: float, c_mu: float) -> LawPoint:
    return LawPoint(name, j, c_mu, 1)


def dominates(a: LawPoint, b: LawPoint) -> bool:
    return a.j <= b.j and a.c_mu <= b.c_mu and (a.j < b.j or a.c_mu < b.c_mu)


def test___front___keeps_only_the_laws_nothing_beats_in_both() -> None:
    points = [
        point("off", 1.0, 0.0),
        point("b", 0.66, 0.0096),
        point("worse", 0.70, 0.0100),
        point("strong", 0.62, 0.0200),
        point("same_c_higher_j", 0.68, 0.0096),
    ]
    assert [p.law_hash for p in pareto_front(points)] == ["off", "b", "strong"]


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(st.floats(0.3, 1.5), st.floats(0.0, 0.05)), min_size=1, max_size=40))
def test___front___is_non_dominated_and_dominates_every_other_point(
    values: list[tuple[float, float]],
) -> None:
    points = [point(f"l{i}", j, c) for i, (j, c) in enumerate(values)]
    front = pareto_front(points)
    assert not any(dominates(a, b) for a in front for b in front)
    for p in points:
        assert p in front or any(dominates(f, p) or (f.j, f.c_mu) == (p.j, p.c_mu) for f in front)


def campaign(tmp_path: Path, name: str, evaluator: object | None = None, **sections: object) -> Path:
    data = merge_tables(preset_data("SIMFF"), SMALL)
    data = merge_tables(data, {"stopping": {"generations": 2}, **sections})
    config = validate_config(data)
    path = tmp_path / f"{name}.sqlite"
    if evaluator is None:
        store = CampaignStore(path)
        Campaign(config, 6, store, InProcessEvaluator(), render_expressions=False).run()
    else:
        _, store, _ = run_campaign(config, 6, path, evaluator)
    store.close()
    return path


def test___simulated_campaign___report_shows_the_front_with_b_star_and_the_best(tmp_path: Path) -> None:
    path = campaign(tmp_path, "sim", objective="J + gamma*C_mu")
    data = load_campaign(path)
    try:
        points = law_points(data)
        law_hashes = {e.law_hash for e in data.evaluations if e.kind == "law" and e.valid}
        assert {p.law_hash for p in points} == law_hashes
        assert all(p.c_mu >= 0.0 for p in points)
    finally:
        data.close()
    index = write_report(path, tmp_path / "report")
    assert (index.parent / "pareto.png").read_bytes()[:8] == PNG_MAGIC
    text = html.unescape(index.read_text(encoding="utf-8"))
    assert "Pareto front of J and C_mu" in text and "b* (J 0.664, C_mu 9.6e-3)" in text
    assert "objective</td><td>J + gamma C_mu with gamma = 10" in text
    assert "distinct commands / constant" in text and "<td>12 / 0</td>" in text  # generation 1 re-drawn


def test___rig_campaign_without_calibration___section_says_why_there_is_no_front(tmp_path: Path) -> None:
    for name, energy, has_front in (("rig", {}, False), ("calibrated", {"jet_velocity_m_s": 22.0}, True)):
        data = load_campaign(campaign(tmp_path, name, FakeEvaluator(), energy=energy))
        out = tmp_path / name
        out.mkdir()
        try:
            section = pareto_section(data, None, None, out)
        finally:
            data.close()
        assert (out / "pareto.png").exists() is has_front
        text = "".join(section.parts)
        assert ("energy.jet_velocity_m_s" in text) is not has_front
