"""The campaign loop with a deterministic fake evaluator: refinements, elitism, averaging, resume."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from learner.config import merge_tables, validate_config
from learner.engine import Campaign
from learner.errors import StoreError
from learner.evaluators.base import EvaluationTask
from learner.presets import preset_data
from learner.store import CampaignStore
from tests.unit.learner.campaign_fakes import (
    FakeEvaluator,
    law_j,
    run_campaign,
    small_config,
    snapshot,
    table,
)


def test___cost___is_exactly_the_mean_of_every_valid_evaluation_so_far(tmp_path: Path) -> None:
    _, store, _ = run_campaign(small_config(), 3, tmp_path / "c.sqlite")
    evaluations = table(
        store, "SELECT generation, merge_key, j FROM evaluations WHERE kind = 'law' ORDER BY idx"
    )
    rankings = table(store, "SELECT generation, merge_key, cost, n_evaluations, status FROM rankings")
    checked = 0
    for generation, key, cost, count, status in rankings:
        if status != "evaluated":
            continue
        values = [j for g, k, j in evaluations if k == key and g <= generation]
        assert count == len(values)
        assert cost == float(np.array(values, dtype=np.float64).mean())
        checked += 1
    assert checked > 10


def test___cost___of_the_current_generation_only_when_averaging_is_off(tmp_path: Path) -> None:
    config = small_config(refinements={"average_all_evaluations": False})
    _, store, _ = run_campaign(config, 3, tmp_path / "c.sqlite")
    evaluations = table(
        store, "SELECT generation, merge_key, j FROM evaluations WHERE kind = 'law' ORDER BY idx"
    )
    for generation, key, cost, status in table(
        store, "SELECT generation, merge_key, cost, status FROM rankings"
    ):
        if status == "evaluated":
            values = [j for g, k, j in evaluations if k == key and g == generation]
            assert cost == float(np.array(values).mean())


def test___elitism___never_loses_the_best(tmp_path: Path) -> None:
    config = small_config(stopping={"generations": 6})
    _, store, _ = run_campaign(config, 5, tmp_path / "c.sqlite")
    best = dict(table(store, "SELECT generation, law_hash FROM rankings WHERE rank = 1"))
    individuals = table(store, "SELECT generation, position, law_hash, operator, parents FROM individuals")
    for generation in range(2, 7):
        first = next(row for row in individuals if row[0] == generation and row[1] == 0)
        assert first[2] == best[generation - 1] and first[3] == "elitism"
        assert json.loads(first[4]) == [[generation - 1, _position_of_rank_1(store, generation - 1)]]


def _position_of_rank_1(store: CampaignStore, generation: int) -> int:
    return int(
        table(store, f"SELECT position FROM rankings WHERE generation = {generation} AND rank = 1")[0][0]
    )


def test___pre_evaluation___discards_constant_laws_without_rig_time(tmp_path: Path) -> None:
    _, store, evaluator = run_campaign(small_config(), 4, tmp_path / "c.sqlite")
    constant = {
        row[0]
        for row in table(
            store, "SELECT law_hash FROM individuals WHERE preeval IN ('constant_off', 'constant_on')"
        )
    }
    assert constant, "random SIMFF laws include constant ones"
    sent = {task.law.content_hash() for task in evaluator.sent if task.law is not None}
    assert not constant & sent
    statuses = table(
        store,
        "SELECT DISTINCT r.status, r.cost FROM rankings r JOIN individuals i"
        " ON i.generation = r.generation AND i.position = r.position WHERE i.preeval LIKE 'constant%'",
    )
    assert statuses == [("penalized_constant", 10.0)]


def test___without_pre_evaluation___constant_laws_are_evaluated(tmp_path: Path) -> None:
    config = small_config(refinements={"pre_evaluation": False})
    _, store, _ = run_campaign(config, 4, tmp_path / "c.sqlite")
    assert table(store, "SELECT DISTINCT preeval FROM individuals") == [("skipped",)]
    assert table(store, "SELECT COUNT(*) FROM rankings WHERE status = 'penalized_constant'") == [(0,)]


def test___best_five___are_reevaluated_five_times_each(tmp_path: Path) -> None:
    _, store, _ = run_campaign(small_config(), 6, tmp_path / "c.sqlite")
    rows = table(
        store,
        "SELECT generation, merge_key, COUNT(*) FROM evaluations WHERE purpose = 'reevaluation'"
        " GROUP BY generation, merge_key",
    )
    for generation in (1, 2, 3):
        counts = [count for g, _, count in rows if g == generation]
        evaluated = table(
            store,
            f"SELECT COUNT(DISTINCT merge_key) FROM rankings WHERE generation = {generation}"
            " AND status = 'evaluated'",
        )[0][0]
        assert counts == [5] * min(5, evaluated)


def test___invalid_results___are_rerun_a_bounded_number_of_times(tmp_path: Path) -> None:
    config = small_config(refinements={"max_reruns": 2})
    first = run_campaign(config, 7, tmp_path / "probe.sqlite")[1]
    target = table(first, "SELECT law_hash FROM evaluations WHERE purpose = 'first' ORDER BY idx LIMIT 1")[0][
        0
    ]
    evaluator = FakeEvaluator(invalid=lambda task: task.law is not None and task.law.content_hash() == target)
    _, store, _ = run_campaign(config, 7, tmp_path / "c.sqlite", evaluator)
    attempts = table(
        store, f"SELECT purpose FROM evaluations WHERE law_hash = '{target}' AND generation = 1 ORDER BY idx"
    )
    assert attempts == [("first",), ("rerun",), ("rerun",)]
    assert table(
        store, f"SELECT DISTINCT status FROM rankings WHERE law_hash = '{target}' AND generation = 1"
    ) == [("penalized_invalid",)]


def test___one_invalid_result___is_replaced_by_its_rerun(tmp_path: Path) -> None:
    seen: set[str] = set()

    def first_attempt_invalid(task: EvaluationTask) -> bool:
        if task.law is None or task.law.content_hash() in seen:
            return False
        seen.add(task.law.content_hash())
        return True

    _, store, _ = run_campaign(small_config(), 8, tmp_path / "c.sqlite", FakeEvaluator(first_attempt_invalid))
    assert table(store, "SELECT COUNT(*) FROM rankings WHERE status = 'penalized_invalid'") == [(0,)]
    assert table(store, "SELECT COUNT(*) FROM evaluations WHERE purpose = 'rerun'")[0][0] > 0


def test___repeats_not_reevaluated___when_switched_off(tmp_path: Path) -> None:
    config = small_config(refinements={"reevaluate_repeats": False, "reevaluate_top": 0})
    _, store, _ = run_campaign(config, 9, tmp_path / "c.sqlite")
    counts = table(store, "SELECT law_hash, COUNT(*) FROM evaluations WHERE kind = 'law' GROUP BY law_hash")
    assert all(count == 1 for _, count in counts)


def test___harmonic_merge___sends_equivalent_actuations_once_per_generation(tmp_path: Path) -> None:
    config = small_config(
        refinements={"harmonic_equivalence": "merge", "reevaluate_top": 0},
        seeding={"expressions": [{"expression": "sin(h8)"}, {"expression": "h8 - 0.1"}]},
        stopping={"generations": 1},
    )
    _, store, evaluator = run_campaign(config, 10, tmp_path / "c.sqlite")
    keys = table(store, "SELECT law_hash, merge_key FROM individuals WHERE position < 2 ORDER BY position")
    assert keys[0][0] != keys[1][0] and keys[0][1] == keys[1][1]
    sent = [task.law.content_hash() for task in evaluator.sent if task.law is not None]
    assert (keys[0][0] in sent) != (keys[1][0] in sent)


def test___harmonic_report___records_the_key_but_evaluates_both(tmp_path: Path) -> None:
    config = small_config(
        refinements={"reevaluate_top": 0},
        seeding={"expressions": [{"expression": "sin(h8)"}, {"expression": "h8 - 0.1"}]},
        stopping={"generations": 1},
    )
    _, store, evaluator = run_campaign(config, 10, tmp_path / "c.sqlite")
    laws = table(
        store,
        "SELECT actuation_key FROM laws l JOIN individuals i ON i.law_hash = l.law_hash"
        " WHERE i.position < 2 ORDER BY i.position",
    )
    assert laws[0] == laws[1] and laws[0][0].startswith("act:")
    sent = {task.law.content_hash() for task in evaluator.sent if task.law is not None}
    hashes = table(store, "SELECT law_hash FROM individuals WHERE position < 2")
    assert {h for (h,) in hashes} <= sent


def test___seeds___enter_the_first_generation_with_their_literals(tmp_path: Path) -> None:
    config = small_config(seeding={"expressions": [{"expression": "h5/h8 - 0.622"}]})
    _, store, evaluator = run_campaign(config, 11, tmp_path / "c.sqlite")
    assert 0.622 in json.loads(store.meta()["constant_table"])
    operator, origin, law_hash = table(
        store, "SELECT operator, origin, law_hash FROM individuals WHERE generation = 1 AND position = 0"
    )[0]
    assert (operator, origin) == ("seed", "h5/h8 - 0.622")
    assert any(task.law is not None and task.law.content_hash() == law_hash for task in evaluator.sent)


def test___campaign_seed___takes_the_best_law_of_an_earlier_store(tmp_path: Path) -> None:
    _, earlier, _ = run_campaign(small_config(), 12, tmp_path / "earlier.sqlite")
    best_json = table(
        earlier,
        "SELECT i.law_json FROM rankings r JOIN individuals i ON i.generation = r.generation"
        " AND i.position = r.position WHERE r.generation = 3 AND r.rank = 1",
    )[0][0]
    earlier.close()
    config = small_config(
        "MIMFF", seeding={"expressions": [], "campaigns": [{"store": str(tmp_path / "earlier.sqlite")}]}
    )
    _, store, _ = run_campaign(config, 13, tmp_path / "c.sqlite")
    seeded = table(store, "SELECT law_json, operator FROM individuals WHERE generation = 1 AND position = 0")[
        0
    ]
    assert seeded[1] == "seed"
    from learner.preeval import CommandRunner
    from protocol.law import LawSpec
    from rt_loop.law.compile import compile_law

    runner = CommandRunner()
    single = runner.commands(compile_law(LawSpec.model_validate_json(best_json)), runner.zeros(1200))
    four = runner.commands(compile_law(LawSpec.model_validate_json(seeded[0])), runner.zeros(1200))
    assert np.array_equal(four, np.repeat(single[:, :1], 4, axis=1))


def test___too_many_seeds___is_a_config_error(tmp_path: Path) -> None:
    from learner.errors import ConfigError

    config = small_config("SIPF", evolution={"population": 5, "tournament": 3})
    with pytest.raises(ConfigError, match="do not fit a population of 5"):
        run_campaign(config, 1, tmp_path / "c.sqlite")


@pytest.mark.parametrize(
    ("stopping", "generations"),
    [
        ({"generations": 2}, 2),
        ({"generations": 0, "max_evaluations": 60}, None),
        ({"generations": 9, "target_j": 0.99}, 1),
    ],
)
def test___stopping_criteria___end_the_campaign(
    tmp_path: Path, stopping: dict[str, Any], generations: int | None
) -> None:
    result, store, _ = run_campaign(small_config(stopping=stopping), 14, tmp_path / "c.sqlite")
    reason = table(store, "SELECT reason FROM stops")[0][0]
    if generations is not None:
        assert result.generations == generations
    else:
        assert "evaluation budget" in reason and result.evaluations <= 60


def test___same_seed___gives_the_same_campaign_and_another_seed_does_not(tmp_path: Path) -> None:
    first = snapshot(run_campaign(small_config(), 21, tmp_path / "a.sqlite")[1])
    second = snapshot(run_campaign(small_config(), 21, tmp_path / "b.sqlite")[1])
    third = snapshot(run_campaign(small_config(), 22, tmp_path / "c.sqlite")[1])
    assert first == second
    assert first["individuals"] != third["individuals"]


@pytest.mark.parametrize("crash_after", [0, 1, 17, 40])
def test___interrupted_campaign___resumes_to_the_uninterrupted_result(
    tmp_path: Path, crash_after: int
) -> None:
    reference = snapshot(run_campaign(small_config(), 31, tmp_path / "ref.sqlite")[1])
    path = tmp_path / "c.sqlite"
    store = CampaignStore(path)
    with pytest.raises(KeyboardInterrupt):
        Campaign(small_config(), 31, store, FakeEvaluator(crash_after=crash_after, batch=3)).run()
    store.close()
    resumed = FakeEvaluator()
    _, store, _ = run_campaign(small_config(), 31, path, resumed)
    assert snapshot(store) == reference
    replayed = {task.index for task in resumed.sent}
    assert min(replayed) >= crash_after
    assert table(store, "SELECT COUNT(*) FROM runs") == [(2,)]


def test___resume___rejects_another_seed_or_configuration(tmp_path: Path) -> None:
    path = tmp_path / "c.sqlite"
    run_campaign(small_config(), 41, path)[1].close()
    with pytest.raises(StoreError, match="seed 41"):
        run_campaign(small_config(), 42, path)
    other = small_config(evolution={"population": 14})
    with pytest.raises(StoreError, match=r"evolution\.population: 12 -> 14"):
        run_campaign(other, 41, path)


def test___resume_with_more_generations___continues_the_campaign(tmp_path: Path) -> None:
    path = tmp_path / "c.sqlite"
    run_campaign(small_config(), 43, path)[1].close()
    result, store, evaluator = run_campaign(small_config(stopping={"generations": 5}), 43, path)
    assert result.generations == 5
    assert min(task.index for task in evaluator.sent) > 0
    reference = snapshot(
        run_campaign(small_config(stopping={"generations": 5}), 43, tmp_path / "ref.sqlite")[1]
    )
    assert snapshot(store) == reference


def test___evaluator___is_bound_to_the_campaign_before_the_first_task(tmp_path: Path) -> None:
    _, store, evaluator = run_campaign(small_config(), 44, tmp_path / "c.sqlite")
    assert evaluator.bound[0] == store.meta()["campaign_id"]
    assert list(evaluator.bound[1]) == small_config().laws.inputs


def test___fake_landscape___is_what_the_campaign_ranks(tmp_path: Path) -> None:
    result, store, _ = run_campaign(
        small_config(refinements={"reevaluate_top": 0}), 45, tmp_path / "c.sqlite"
    )
    rows = table(store, "SELECT law_hash, seed, j FROM evaluations WHERE kind = 'law'")
    assert all(j == law_j(law_hash, seed) for law_hash, seed, j in rows)
    assert result.best_cost == table(store, "SELECT best_cost FROM generations WHERE generation = 3")[0][0]


def test___generation_zero_baseline___and_one_per_generation(tmp_path: Path) -> None:
    _, store, _ = run_campaign(small_config(), 46, tmp_path / "c.sqlite")
    assert table(store, "SELECT generation FROM evaluations WHERE kind = 'baseline' ORDER BY idx") == [
        (0,),
        (2,),
        (3,),
    ]
    once = validate_config(
        merge_tables(
            preset_data("SIMFF"),
            {
                "evolution": {"population": 12, "tournament": 4},
                "timeline": {
                    "settle_s": 0.1,
                    "window_s": 1.0,
                    "baseline_window_s": 1.0,
                    "baseline_every_generation": False,
                },
                "stopping": {"generations": 3},
            },
        )
    )
    _, store, _ = run_campaign(once, 46, tmp_path / "once.sqlite")
    assert table(store, "SELECT COUNT(*) FROM evaluations WHERE kind = 'baseline'") == [(1,)]


class _TwiceEvaluator(FakeEvaluator):
    """Delivers every result twice in one batch, as a loop does that re-sends a kept result."""

    def collect(self, timeout_s: float) -> list[Any]:
        done = super().collect(timeout_s)
        return [c for c in done for _ in (0, 1)]


def test___a_result_delivered_twice___is_recorded_once_and_changes_nothing(tmp_path: Path) -> None:
    _, once, _ = run_campaign(small_config(), 5, tmp_path / "once.sqlite")
    _, twice, evaluator = run_campaign(small_config(), 5, tmp_path / "twice.sqlite", _TwiceEvaluator())
    indices = [row[0] for row in table(twice, "SELECT idx FROM evaluations ORDER BY idx")]
    assert indices == list(range(len(indices)))
    assert table(twice, "SELECT idx, j FROM evaluations ORDER BY idx") == table(
        once, "SELECT idx, j FROM evaluations ORDER BY idx"
    )
    assert sorted(set(evaluator.acknowledged)) == indices
