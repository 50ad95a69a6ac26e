"""Presets of the paper's figure "Synthesis": inputs, outputs and instruction bounds of each class."""

from __future__ import annotations

import numpy as np
import pytest

from learner.lgp import law_from_expression, literals_in_expression
from learner.periodic import periodic_grid, reachable_cases
from learner.preeval import CommandRunner
from learner.presets import canonical_name, preset_config
from protocol.constants import HARMONIC_FREQUENCIES_HZ, strouhal
from rt_loop.law.compile import compile_law

H = [f"h{j}" for j in range(1, 10)]
S = [f"s'{i}" for i in range(1, 13)]
SISO = ["shat4_1", "shat4_2", "shat4_3", "shat4_4", "shat4_5", "sbar4", "s'4"]


def periodic_law_commands(expression: str, samples: int) -> np.ndarray:
    """Valve commands of a harmonic law over ``samples`` ticks from k = 0."""
    law = law_from_expression(expression, H, 1, literals_in_expression(expression))
    runner = CommandRunner()
    return runner.commands(compile_law(law), runner.zeros(samples))


@pytest.mark.parametrize(
    ("name", "inputs", "outputs", "bounds", "seeded"),
    [
        ("SIMFF", H, 1, (5, 30), 0),
        ("SIMO", S, 1, (20, 50), 0),
        ("SISO", SISO, 1, (5, 30), 0),
        ("MIMFF", H, 4, (5, 30), 1),
        ("MIMO", S, 4, (20, 50), 1),
        ("MISO", SISO, 4, (5, 30), 1),
    ],
)
def test___preset___has_the_class_inputs_outputs_and_bounds(
    name: str, inputs: list[str], outputs: int, bounds: tuple[int, int], seeded: int
) -> None:
    config = preset_config(name)
    assert config.laws.inputs == inputs
    assert config.laws.n_outputs == outputs
    assert (config.laws.min_instructions, config.laws.max_instructions) == bounds
    assert len(config.seeding.expressions) == seeded


def test___names___are_case_insensitive() -> None:
    assert canonical_name("simff") == "SIMFF"
    assert canonical_name("Generalized") == "SIMO+h*"
    assert canonical_name("simo+hstar") == "SIMO+h*"


@pytest.mark.parametrize(
    ("name", "sensor_inputs", "outputs", "bounds", "seed"),
    [
        ("SIMO+h*", S, 1, (20, 50), None),
        ("SISO+h*", SISO, 1, (5, 30), None),
        ("MIMO+h*", S, 4, (20, 50), "tanh(tanh(s'4)) - 0.1"),
        ("generalized", S, 1, (20, 50), None),
    ],
)
def test___h_star_preset___is_its_feedback_class_plus_the_one_harmonic_of_b_star(
    name: str, sensor_inputs: list[str], outputs: int, bounds: tuple[int, int], seed: str | None
) -> None:
    """Paper section 6.3 "Generalized non-autonomous control": b = K(s, t) with only
    h* = sin(2 pi f* t) added to the sensors, f* the frequency of the optimal SIPF b*
    (St_H 6.6, section 4 and the conclusions); SIMO, MIMO and SISO are the three classes
    studied (figure "Synthesis" d, f). SIMO/MIMO read s'1..s'12 (eq. SIMO), SISO the
    Morlet-filtered s4 (section 6.2, appendix B); MIMO starts from the best SIMO law.
    """
    config = preset_config(name)
    assert config.laws.inputs == [*sensor_inputs, "h7"]
    assert config.laws.n_outputs == outputs
    assert (config.laws.min_instructions, config.laws.max_instructions) == bounds
    seeds = [s.expression for s in config.seeding.expressions]
    assert seeds == ([seed] if seed else [])
    harmonics = [name for name in config.laws.inputs if name.startswith("h")]
    nearest_b_star = min(
        range(len(HARMONIC_FREQUENCIES_HZ)), key=lambda j: abs(strouhal(HARMONIC_FREQUENCIES_HZ[j]) - 6.6)
    )
    assert harmonics == [f"h{nearest_b_star + 1}"]


def test___sipf___is_one_generation_of_the_periodic_grid() -> None:
    config = preset_config("SIPF")
    assert config.seeding.periodic_grid == "paper"
    assert config.stopping.generations == 1
    assert config.evolution.population == len(periodic_grid("paper"))


@pytest.mark.parametrize("period", [200, 100, 40, 20, 10, 8, 6, 5, 4])
def test___every_reachable_case___gives_its_duty_through_the_kernel(period: int) -> None:
    for case in reachable_cases(period):
        u = periodic_law_commands(case.expression, 6 * period)
        steady = u[2 * period : 3 * period, 0]
        assert int(steady.sum()) == case.on_samples
        assert np.array_equal(u[2 * period : 3 * period, 0], u[3 * period : 4 * period, 0])


def test___paper_grid___holds_the_optimum_st_6_6_at_33_percent() -> None:
    cases = {(c.period, c.on_samples) for c in periodic_grid("paper")}
    assert (6, 2) in cases and (5, 2) in cases
    assert all(2 <= n <= p - 2 for p, n in cases)
