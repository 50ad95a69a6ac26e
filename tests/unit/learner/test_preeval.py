"""Pre-evaluation (constant commands on the unforced trace) and harmonic equivalence, through the kernel."""

from __future__ import annotations

import numpy as np
import pytest

from learner.lgp import law_from_expression, literals_in_expression
from learner.preeval import (
    EQUIVALENCE_SAMPLES,
    CommandRunner,
    actuation_key,
    harmonic_commands,
    reads_only_harmonics,
    verdict_of,
)
from rt_loop.law.compile import CompiledLaw, compile_law
from tests.unit.learner.campaign_fakes import unforced_cp

H = [f"h{j}" for j in range(1, 10)]
S = [f"s'{i}" for i in range(1, 13)] + ["s4"]


def compiled(expression: str, inputs: list[str] = H, n_outputs: int = 1) -> CompiledLaw:
    return compile_law(law_from_expression(expression, inputs, n_outputs, literals_in_expression(expression)))


@pytest.mark.parametrize(
    ("expression", "inputs", "verdict"),
    [
        ("h7 - 0.433", H, "varying"),
        ("0.5 + h1 * 0.0", H, "constant_on"),
        ("-0.5", H, "constant_off"),
        ("h1 / h1 - 2.0", H, "constant_off"),
        ("(h1 - h1) / (h2 - h2)", H, "constant_off"),
        ("tanh(tanh(s'4)) - 0.01", S, "varying"),
        ("s4", S, "constant_off"),
        ("s4 + 1.0", S, "constant_on"),
    ],
)
def test___verdict___on_the_unforced_trace(expression: str, inputs: list[str], verdict: str) -> None:
    runner = CommandRunner()
    law = compiled(expression, inputs)
    u = runner.commands(law, np.ascontiguousarray(unforced_cp(3, 2000)))
    assert verdict_of(u, 1).verdict == verdict


def test___runner___starts_every_law_from_a_fresh_state() -> None:
    runner = CommandRunner()
    trace = np.ascontiguousarray(unforced_cp(5, 1000))
    law = compiled("tanh(s'4) - 0.01", S)
    first = runner.commands(law, trace)
    runner.commands(compiled("0.5", H), trace)
    assert np.array_equal(runner.commands(law, trace), first)


def test___four_output_law___is_constant_only_when_every_line_is() -> None:
    runner = CommandRunner()
    mixed = compiled("b1 = -1.0; b2 = h7 - 0.433; b3 = -1.0; b4 = -1.0", H, 4)
    off = compiled("b1 = -1.0; b2 = -1.0; b3 = -1.0; b4 = -1.0", H, 4)
    zeros = runner.zeros(1200)
    assert verdict_of(runner.commands(mixed, zeros), 4).verdict == "varying"
    assert verdict_of(runner.commands(off, zeros), 4).verdict == "constant_off"


def test___equivalent_harmonic_laws___share_an_actuation_key() -> None:
    runner = CommandRunner()
    a = compiled("sin(h8)")
    b = compiled("h8 - 0.1")
    guarded = compiled("h8 - 0.7")
    c = compiled("h8 + 0.1")
    laws = {"a": a, "b": b, "guarded": guarded, "c": c}
    key = {name: actuation_key(harmonic_commands(runner, law), 1) for name, law in laws.items()}
    assert key["a"] == key["b"] != key["c"]
    assert key["guarded"] == key["a"], "one sample ON is stretched to two by the 1 ms guard"
    long_a = runner.commands(a, runner.zeros(20 * EQUIVALENCE_SAMPLES))
    long_b = runner.commands(b, runner.zeros(20 * EQUIVALENCE_SAMPLES))
    assert np.array_equal(long_a, long_b)


def test___equivalence_window___covers_a_common_period_of_all_harmonics() -> None:
    assert EQUIVALENCE_SAMPLES % 600 == 0 and EQUIVALENCE_SAMPLES >= 1200


def test___reads_only_harmonics___tells_open_loop_from_feedback() -> None:
    assert reads_only_harmonics(("h1", "h9"))
    assert not reads_only_harmonics(("h1", "s'4"))
    assert reads_only_harmonics(())
