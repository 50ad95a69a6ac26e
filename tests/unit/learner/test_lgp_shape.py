"""LawShape: validation with precise messages, the truncated-Gaussian length distribution."""

from __future__ import annotations

import math

import numpy as np
import pytest

from learner.lgp import LawShape, random_law
from protocol.law import LawSpec

INPUTS = ("s'1", "s'2", "h7")
CONSTANTS = (0.5, -0.25)


def make(**overrides: object) -> LawShape:
    fields: dict[str, object] = {"inputs": INPUTS, "constants": CONSTANTS}
    fields.update(overrides)
    return LawShape(**fields)  # type: ignore[arg-type]


def test___defaults___paper_values_and_register_layout() -> None:
    shape = make()
    assert (shape.min_instructions, shape.max_instructions) == (5, 30)
    assert shape.operators == ("+", "-", "*", "/", "sin", "cos", "tanh", "log10")
    assert shape.n_registers == 3 + 1 + 2
    assert shape.n_destinations == 4
    assert shape.arity == (2, 2, 2, 2, 1, 1, 1, 1)


def test___non_canonical_input_spelling___is_canonicalised() -> None:
    assert make(inputs=(" s'01 ", "h7")).inputs == ("s'1", "h7")


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"inputs": ("s'1", "q9")}, r"inputs\[1\]: unknown input 'q9'"),
        ({"inputs": ()}, "inputs is empty"),
        ({"n_outputs": 2}, "n_outputs = 2: use 1"),
        ({"operators": ("+", "exp")}, "'exp' is not an operator"),
        ({"operators": ()}, "operators is empty"),
        ({"constants": (0.5, math.inf)}, r"constants\[1\] = inf is not finite"),
        ({"min_instructions": 0}, "need 1 <= min_instructions"),
        ({"min_instructions": 10, "max_instructions": 9}, "instruction bounds 10..9"),
        ({"max_instructions": 1000}, "max_instructions <= 256"),
        ({"length_sd": 0.0}, "length_sd = 0.0: must be > 0"),
        ({"length_mean": math.nan}, "length_mean = nan: must be finite"),
    ],
)
def test___bad_shape___rejected_with_its_message(overrides: dict[str, object], message: str) -> None:
    with pytest.raises(ValueError, match=message):
        make(**overrides)


def test___length_distribution___truncated_gaussian_over_the_bounds() -> None:
    lengths, p = make().length_distribution
    assert lengths.tolist() == list(range(5, 31))
    assert p.sum() == pytest.approx(1.0)
    assert np.all(p > 0)
    mean = float((lengths * p).sum())
    assert mean == pytest.approx(17.5)
    sd = math.sqrt(float(((lengths - mean) ** 2 * p).sum()))
    assert 5.0 < sd < 6.25  # truncation narrows the sd-6.25 Gaussian
    assert p[12] == p.max() and p[13] == p.max()  # 17 and 18 straddle the mean


def test___custom_mean_and_single_length___respected() -> None:
    lengths, p = make(length_mean=5.0, length_sd=1.0).length_distribution
    assert p[0] == p.max()
    lengths, p = make(min_instructions=7, max_instructions=7).length_distribution
    assert lengths.tolist() == [7] and p.tolist() == [1.0]


def test___random_law_lengths___follow_the_distribution() -> None:
    rng = np.random.default_rng(11)
    shape = make()
    counts = np.array([len(random_law(rng, shape).instructions) for _ in range(3000)])
    assert counts.min() >= 5 and counts.max() <= 30
    assert abs(counts.mean() - 17.5) < 0.4
    assert (counts <= 8).sum() > 0 and (counts >= 27).sum() > 0


def test___check_law___names_each_mismatch() -> None:
    shape = make()
    law = random_law(np.random.default_rng(0), shape)
    shape.check_law(law)
    other = LawSpec(instructions=[(0, 0, 0, 1)], inputs=["s'1"], constants=[0.5, -0.25])
    with pytest.raises(ValueError, match=r"inputs \[\"s'1\"\] != \[\"s'1\", \"s'2\", 'h7'\]"):
        shape.check_law(other)
    changed = law.model_copy(update={"constants": [0.5, -0.125]})
    with pytest.raises(ValueError, match="constants"):
        shape.check_law(changed)
    short = LawSpec(instructions=[(0, 0, 0, 3)], inputs=list(INPUTS), constants=list(CONSTANTS))
    with pytest.raises(ValueError, match=r"1 instructions, outside the bounds 5\.\.30; .*fit_to_shape"):
        shape.check_law(short, lengths=True)
