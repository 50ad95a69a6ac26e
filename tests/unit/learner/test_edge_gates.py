"""The MIMO-bistable preset and its edge-gated seeds: definition, compilation, and what the gate does."""

from __future__ import annotations

import numpy as np
import pytest

from learner.lgp import LawShape, campaign_constants, law_from_expression, literals_in_expression
from learner.lgp.edge_gates import GROUP_INPUTS, gated_seed, gated_seeds
from learner.presets import BEST_SIMFF, preset_config
from learner.seeding import build_seeds, seed_sources
from rt_loop.law.compile import compile_law
from rt_loop.law.kernel import new_state, run_block

H = [f"h{j}" for j in range(1, 10)]


def test___preset___four_edges_harmonics_and_group_inputs_seeded_with_si_and_gates() -> None:
    config = preset_config("mimo-bistable")
    assert config.preset == "MIMO-bistable"
    assert config.laws.inputs == [*H, "dlr", "dtb", "dlr1s", "dtb1s"]
    assert config.laws.n_outputs == 4
    expressions = [item.expression for item in config.seeding.expressions]
    assert expressions[0] == BEST_SIMFF
    assert len(expressions) == 1 + 16
    assert all(isinstance(e, list) and len(e) == 4 for e in expressions[1:])


def test___every_seed___compiles_into_the_campaign_shape() -> None:
    config = preset_config("MIMO-bistable")
    sources = seed_sources(config)
    literals = [v for source in sources for v in source.literals]
    rng = np.random.default_rng(1)
    shape = LawShape(
        inputs=tuple(config.laws.inputs),
        constants=tuple(campaign_constants(rng, 6, -1.0, 1.0, literals)),
        n_outputs=4,
        min_instructions=config.laws.min_instructions,
        max_instructions=config.laws.max_instructions,
    )
    seeds = build_seeds(rng, sources, shape)
    assert len(seeds) == 17
    assert len({seed.law.content_hash() for seed in seeds}) == 17
    read = {name for seed in seeds[1:] for name in compile_law(seed.law).inputs_read}
    assert set(GROUP_INPUTS) <= read


def test___gate___forces_the_edge_the_asymmetry_names_and_keeps_the_other_off() -> None:
    seed = gated_seed(BEST_SIMFF, "dlr", 1000.0, (2, 3))
    text = "; ".join(f"b{e + 1} = {t}" for e, t in enumerate(seed.expressions))
    law = law_from_expression(text, H + list(GROUP_INPUTS), 4, literals_in_expression(text))
    compiled = compile_law(law)
    n = 1200
    cp = np.full((n, 16), -0.2)
    cp[:600, 4:8] += 0.02  # left taps higher: dlr = +0.02
    cp[600:, 8:12] += 0.02  # then the right ones: dlr = -0.02
    u = np.zeros((n, 4), np.uint8)
    state = new_state()
    run_block(compiled.law_i, compiled.law_f, state.f, state.i, cp, 0, True, u)
    first, second = u[300:600], u[900:1200]
    np.testing.assert_array_equal(first[:, 2], first[:, 0])  # left follows the periodic law
    assert first[:, 0].any() and not first[:, 3].any()  # right OFF
    np.testing.assert_array_equal(second[:, 3], second[:, 0])
    assert not second[:, 2].any()
    np.testing.assert_array_equal(u[:, 0], u[:, 1])  # top and bottom stay the periodic law


def test___gated_seeds___left_right_by_dlr_inputs_top_bottom_by_dtb_inputs() -> None:
    seeds = gated_seeds(BEST_SIMFF)
    assert {(s.gate_input, s.pair) for s in seeds if s.gain == 200.0} == {
        ("dlr", (2, 3)), ("dlr", (3, 2)), ("dlr1s", (2, 3)), ("dlr1s", (3, 2)),
        ("dtb", (0, 1)), ("dtb", (1, 0)), ("dtb1s", (0, 1)), ("dtb1s", (1, 0)),
    }  # fmt: skip


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (("s'4", 200.0, (2, 3)), "use one of dlr, dtb, dlr1s, dtb1s"),
        (("dlr", 0.0, (2, 3)), "gain must be positive"),
        (("dlr", 200.0, (2, 2)), "two different edges"),
        (("dlr", 200.0, (2, 4)), "two different edges"),
    ],
)
def test___bad_gate___clear_error(args: tuple[str, float, tuple[int, int]], message: str) -> None:
    with pytest.raises(ValueError, match=message):
        gated_seed(BEST_SIMFF, *args)
