"""Tap-group inputs dlr, dtb, dlr1s, dtb1s: parsed, computed by the kernel, equal to the reference."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from protocol.inputs import GROUP_NAMES, InputKind, parse_input, sensors_read
from protocol.law import LawSpec
from rt_loop.law import layout
from rt_loop.law.compile import compile_law
from rt_loop.law.kernel import KernelState, new_state, reset_accumulators, tick
from tests.reference import ref_group_inputs

GROUP_LAW = LawSpec(
    instructions=[(0, 0, 0, 4), (1, 1, 0, 5), (2, 2, 0, 6), (3, 3, 0, 7)],
    inputs=list(GROUP_NAMES),
    n_outputs=4,
)
"""b_e = 2 x input e: every group input is read, and the input registers keep their values."""


def _group_values(cp: np.ndarray, state: KernelState | None = None, spec: LawSpec = GROUP_LAW) -> np.ndarray:
    law = compile_law(spec)
    state = new_state() if state is None else state
    u = np.zeros(4, np.uint8)
    out = np.empty((len(cp), 4))
    for k in range(len(cp)):
        tick(law.law_i, law.law_f, state.f, state.i, cp[k], k, True, u)
        out[k] = state.f[layout.F_REGS : layout.F_REGS + 4]
    return out


def _assert_equal_reference(cp: np.ndarray, values: np.ndarray) -> None:
    expected, bound = ref_group_inputs(cp)
    np.testing.assert_array_less(np.abs(values - expected), bound + 1e-300)


def test___names___parse_round_trip_and_name_their_taps() -> None:
    for index, name in enumerate(GROUP_NAMES):
        binding = parse_input(name)
        assert (binding.kind, binding.index, binding.name) == (InputKind.GROUP, index, name)
    assert parse_input("dlr").sensors == (4, 5, 6, 7, 8, 9, 10, 11)
    assert parse_input("dtb1s").sensors == tuple(range(12))
    assert sensors_read(["dlr", "h3", "s'1"]) == {0, 4, 5, 6, 7, 8, 9, 10, 11}
    with pytest.raises(ValueError, match="tap-group differences are dlr, dtb, dlr1s, dtb1s"):
        parse_input("dlr2s")


def test___asymmetric_steady_pressures___dlr_dtb_give_the_group_differences() -> None:
    cp = np.full((2500, 16), -0.2)
    cp[:, 4:8] += 0.03  # left taps 5..8 higher
    cp[:, [0, 1, 4, 5, 8, 9]] -= 0.01  # upper taps lower
    values = _group_values(cp)
    assert values[-1] == pytest.approx([0.03, -0.01, 0.03, -0.01], abs=1e-14)
    _assert_equal_reference(cp, values)


def test___noisy_stream_with_a_glitch_and_zeros___kernel_equals_reference_and_zeros_are_exact() -> None:
    rng = np.random.default_rng(11)
    n = 5200
    cp = -0.2 + 0.04 * rng.standard_normal((n, 16))
    cp[100, 4] = 1e16  # a left tap
    cp[150, 0] = -1e20  # a top tap
    cp[2600:, :] = 0.0
    values = _group_values(cp)
    _assert_equal_reference(cp, values)
    assert (values[2600 + 199 :, :2] == 0.0).all()
    assert (values[2600 + 1999 :, 2:] == 0.0).all()


def test___state_carries_across_evaluations___long_means_continue_over_the_join() -> None:
    rng = np.random.default_rng(12)
    cp = -0.2 + 0.04 * rng.standard_normal((3000, 16))
    cp[:, 4:8] += 0.02
    state = new_state()
    first = _group_values(cp[:1200], state)
    reset_accumulators(state)
    other = LawSpec(instructions=[(2, 3, 0, 4), (0, 1, 1, 5)], inputs=list(GROUP_NAMES), n_outputs=4)
    rest = _group_values(cp[1200:], state, other)
    _assert_equal_reference(cp, np.concatenate([first, rest]))


samples = st.one_of(st.sampled_from([0.0, 1e12, -1e16, 1e20, -0.2]), st.floats(-1.0, 1.0, allow_nan=False))


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test___random_streams___group_inputs_equal_the_reference(data: st.DataObject) -> None:
    n = data.draw(st.integers(1, 2600))
    runs = data.draw(st.lists(st.tuples(samples, st.integers(1, 900)), min_size=1, max_size=6))
    column = np.concatenate([np.full(length, value) for value, length in runs])
    cp = np.random.default_rng(data.draw(st.integers(0, 2**32 - 1))).standard_normal((n, 16))
    tap = data.draw(st.integers(0, 11))
    cp[: min(n, len(column)), tap] = column[:n]
    _assert_equal_reference(cp, _group_values(cp))
