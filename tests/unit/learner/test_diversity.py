"""A population that is what it says: constancy judged after settling, generation 1 re-drawn,
effective diversity counted, feedback laws with identical commands merged."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from learner.lgp import LawShape, law_from_expression, literals_in_expression, random_law
from learner.preeval import EQUIVALENCE_SAMPLES, CommandRunner, actuation_key, harmonic_commands, verdict_of
from protocol.constants import SAMPLE_RATE_HZ
from rt_loop.law.compile import CompiledLaw, compile_law
from tests.unit.learner.campaign_fakes import run_campaign, small_config, table, unforced_cp

H = [f"h{j}" for j in range(1, 10)]
S = [f"s'{i}" for i in range(1, 13)]
SETTLE = round(0.5 * SAMPLE_RATE_HZ)
POPULATION = 30


def compiled(expression: str, inputs: list[str] = H) -> CompiledLaw:
    return compile_law(law_from_expression(expression, inputs, 1, literals_in_expression(expression)))


def test___law_constant_after_its_first_samples___is_constant_once_settled() -> None:
    runner = CommandRunner()
    u = harmonic_commands(runner, compiled("sin(h3/h3)"), SETTLE)
    assert u[0, 0] == 0 and u[1:, 0].all(), "0/0 = NaN at k = 0 holds the initial OFF, then ON"
    assert verdict_of(u, 1).verdict == "varying"
    assert verdict_of(u, 1, SETTLE).verdict == "constant_on"
    assert (
        verdict_of(harmonic_commands(runner, compiled("h7 - 0.433"), SETTLE), 1, SETTLE).verdict == "varying"
    )


def test___feedback_law_steady_after_its_first_samples___is_constant_once_settled() -> None:
    runner = CommandRunner()
    trace = np.ascontiguousarray(unforced_cp(4, SETTLE + 2000))
    trace[20:30] += 10.0  # a start-up transient: s'4 far above its mean for 5 ms
    u = runner.commands(compiled("s'4 - 1.0", S), trace)
    assert u[20:40, 0].any()
    assert verdict_of(u, 1).verdict == "varying"
    assert verdict_of(u, 1, SETTLE).verdict == "constant_off"


def test___campaign___penalises_a_law_constant_after_settling(tmp_path: Path) -> None:
    config = small_config(
        seeding={"expressions": [{"expression": "sin(h3/h3)"}]},
        stopping={"generations": 1},
    )
    _, store, evaluator = run_campaign(config, 5, tmp_path / "c.sqlite")
    ((verdict, law_hash),) = table(store, "SELECT preeval, law_hash FROM individuals WHERE position = 0")
    assert verdict == "constant_on"
    assert all(task.law is None or task.law.content_hash() != law_hash for task in evaluator.sent)


def first_generation(
    tmp_path: Path, preset: str, tries: int
) -> tuple[list[tuple[str, str, str]], dict[str, int]]:
    config = small_config(
        preset,
        evolution={"population": POPULATION, "tournament": 4},
        refinements={"redraw_tries": tries, "reevaluate_top": 0},
        stopping={"generations": 1},
    )
    _, store, _ = run_campaign(config, 21, tmp_path / f"{preset}-{tries}.sqlite")
    rows = table(
        store,
        "SELECT i.preeval, i.law_hash, l.actuation_key FROM individuals i JOIN laws l USING (law_hash)"
        " WHERE i.generation = 1 ORDER BY i.position",
    )
    diversity = json.loads(store.meta()["diversity"])["1"]
    store.close()
    return rows, diversity


def test___generation_one___is_redrawn_into_distinct_non_constant_laws(tmp_path: Path) -> None:
    rows, diversity = first_generation(tmp_path, "SIMFF", tries=50)
    assert all(verdict == "varying" for verdict, _, _ in rows)
    assert len({key for _, _, key in rows}) == POPULATION, "distinct command sequences"
    assert diversity["distinct_commands"] == POPULATION and diversity["constant"] == 0
    assert diversity["redrawn"] > 0


def test___generation_one___without_redraws_keeps_its_constant_draws(tmp_path: Path) -> None:
    rows, diversity = first_generation(tmp_path, "SIMFF", tries=0)
    constant = sum(verdict != "varying" for verdict, _, _ in rows)
    assert constant > 0 and diversity["constant"] == constant and diversity["redrawn"] == 0
    assert diversity["distinct_commands"] < POPULATION


def test___redraws___are_bounded_per_place(tmp_path: Path) -> None:
    rows, diversity = first_generation(tmp_path, "SIMFF", tries=1)
    assert 0 < diversity["redrawn"] <= POPULATION
    unbounded, _ = first_generation(tmp_path, "SIMFF", tries=50)
    assert sum(v != "varying" for v, _, _ in rows) >= sum(v != "varying" for v, _, _ in unbounded)


def test___redrawn_campaign___is_deterministic_on_resume(tmp_path: Path) -> None:
    config = small_config(evolution={"population": POPULATION, "tournament": 4})
    _, first, _ = run_campaign(config, 8, tmp_path / "a.sqlite")
    _, second, _ = run_campaign(config, 8, tmp_path / "b.sqlite")
    _, replayed, _ = run_campaign(config, 8, tmp_path / "a.sqlite")
    query = "SELECT generation, position, law_hash, preeval FROM individuals ORDER BY generation, position"
    assert table(first, query) == table(second, query) == table(replayed, query)
    assert first.meta()["diversity"] == replayed.meta()["diversity"]


def test___diversity___is_counted_for_every_generation(tmp_path: Path) -> None:
    result, store, _ = run_campaign(small_config(), 12, tmp_path / "c.sqlite")
    stored = json.loads(store.meta()["diversity"])
    assert sorted(stored) == [str(r.generation) for r in result.reports]
    for report in result.reports:
        assert report.diversity is not None
        assert stored[str(report.generation)] == report.diversity.as_dict()
        assert report.diversity.distinct_commands <= report.diversity.distinct_laws <= 12


def test___feedback_laws_with_identical_commands___share_evaluations_when_merged(tmp_path: Path) -> None:
    seeds = {"expressions": [{"expression": "s'4 - 0.01"}, {"expression": "(s'4 - 0.01)*0.5"}]}
    merged = small_config(
        "SIMO",
        refinements={"feedback_equivalence": "merge", "reevaluate_top": 0},
        seeding=seeds,
        stopping={"generations": 1},
    )
    _, store, evaluator = run_campaign(merged, 10, tmp_path / "m.sqlite")
    keys = table(store, "SELECT law_hash, merge_key FROM individuals WHERE position < 2 ORDER BY position")
    assert keys[0][0] != keys[1][0] and keys[0][1] == keys[1][1] and keys[0][1].startswith("cmd:")
    sent = [task.law.content_hash() for task in evaluator.sent if task.law is not None]
    assert (keys[0][0] in sent) != (keys[1][0] in sent)

    reported = small_config(
        "SIMO", refinements={"reevaluate_top": 0}, seeding=seeds, stopping={"generations": 1}
    )
    _, store, evaluator = run_campaign(reported, 10, tmp_path / "r.sqlite")
    keys = table(store, "SELECT law_hash, merge_key FROM individuals WHERE position < 2 ORDER BY position")
    assert keys[0][1] == keys[0][0] and keys[1][1] == keys[1][0]
    sent = [task.law.content_hash() for task in evaluator.sent if task.law is not None]
    assert keys[0][0] in sent and keys[1][0] in sent


def test___command_key___ignores_the_settling_samples_only() -> None:
    u = np.zeros((100, 4), dtype=np.uint8)
    v = u.copy()
    v[3, 0] = 1
    assert actuation_key(u, 1, 10) == actuation_key(v, 1, 10) != actuation_key(v, 1, 0)
    assert actuation_key(u, 1, 10, prefix="cmd").startswith("cmd:")


def test___law_reading_no_input___has_the_commands_of_a_full_kernel_run() -> None:
    runner = CommandRunner()
    rng = np.random.default_rng(7)
    shape = LawShape(
        inputs=tuple(H),
        constants=(-0.5, 0.0, 0.3, 1.0),
        n_outputs=1,
        operators=("+", "-", "*", "/", "sin", "cos", "tanh", "log10"),
        min_instructions=1,
        max_instructions=8,
    )
    checked = 0
    while checked < 60:
        law = compile_law(random_law(rng, shape))
        if law.inputs_read:
            continue
        full = runner.commands(law, runner.zeros(SETTLE + EQUIVALENCE_SAMPLES))
        assert np.array_equal(harmonic_commands(runner, law, SETTLE), full)
        checked += 1
    for expression in ("0.5", "-0.5", "(0.5 - 0.5)/(0.5 - 0.5)", "log10(0.0*0.5)"):
        law = compiled(expression)
        full = runner.commands(law, runner.zeros(SETTLE + EQUIVALENCE_SAMPLES))
        assert np.array_equal(harmonic_commands(runner, law, SETTLE), full), expression


def test___distinct_offspring___replaces_constant_or_repeated_children_of_later_generations(
    tmp_path: Path,
) -> None:
    config = small_config(
        evolution={"population": POPULATION, "tournament": 4},
        refinements={"distinct_offspring": True, "reevaluate_top": 0},
    )
    result, store, _ = run_campaign(config, 14, tmp_path / "c.sqlite")
    for generation in range(2, result.generations + 1):
        rows = table(
            store,
            "SELECT i.operator, i.preeval, l.actuation_key FROM individuals i JOIN laws l USING (law_hash)"
            f" WHERE i.generation = {generation} ORDER BY i.position",
        )
        bred = [(verdict, key) for operator, verdict, key in rows if operator in ("crossover", "mutation")]
        assert bred and all(verdict == "varying" for verdict, _ in bred)
        elite = [key for operator, _, key in rows if operator == "elitism"]
        keys = [key for _, key in bred]
        assert len(set(keys)) == len(keys) and not set(keys) & set(elite)
    diversity = json.loads(store.meta()["diversity"])
    assert sum(diversity[str(g)]["redrawn"] for g in range(2, result.generations + 1)) > 0

    plain, plain_store, _ = run_campaign(
        small_config(
            evolution={"population": POPULATION, "tournament": 4}, refinements={"reevaluate_top": 0}
        ),
        14,
        tmp_path / "p.sqlite",
    )
    plain_diversity = json.loads(plain_store.meta()["diversity"])
    assert all(plain_diversity[str(g)]["redrawn"] == 0 for g in range(2, plain.generations + 1))


def test___baseline_trace___covers_settle_and_pre_evaluation_within_the_baseline_window(
    tmp_path: Path,
) -> None:
    short_window = small_config(stopping={"generations": 1})  # settle 0.1 s + 1.0 s > baseline 1.0 s
    _, _, evaluator = run_campaign(short_window, 3, tmp_path / "a.sqlite")
    baselines = [task for task in evaluator.sent if task.kind == "baseline"]
    assert baselines and all(task.short_trace_samples == SAMPLE_RATE_HZ for task in baselines)
    long_window = small_config(timeline={"baseline_window_s": 5.0}, stopping={"generations": 1})
    _, _, evaluator = run_campaign(long_window, 3, tmp_path / "b.sqlite")
    baselines = [task for task in evaluator.sent if task.kind == "baseline"]
    assert all(task.short_trace_samples == round(1.1 * SAMPLE_RATE_HZ) for task in baselines)
