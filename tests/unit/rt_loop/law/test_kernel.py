"""The tick kernel against the plain numpy reference interpreter (tests/reference.py)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from protocol.law import OPERATOR_ARITY, OPERATOR_NAMES, LawSpec
from rt_loop.law import layout
from rt_loop.law.compile import OFF_LAW, compile_law
from rt_loop.law.features import harmonic_table, morlet_kernels
from rt_loop.law.kernel import (
    lines,
    new_state,
    reset_accumulators,
    run_block,
    set_calibration,
    tick,
    window_stats,
)
from tests.reference import ref_commands, ref_lines, ref_outputs

RAW_INPUTS = ["s1", "s2", "s3"]
SPECIAL = [0.0, -0.0, np.inf, -np.inf, np.nan, 1.0, -1.0, 1e-300, 1e300]


def run_kernel(spec: LawSpec, volts: np.ndarray, k0: int = 0) -> np.ndarray:
    """Commands per tick (n x 4) of the kernel on raw sensor values (identity calibration)."""
    law = compile_law(spec)
    state = new_state()
    block = np.zeros((volts.shape[0], 16))
    block[:, : volts.shape[1]] = volts
    u = np.zeros((volts.shape[0], 4), dtype=np.uint8)
    run_block(law.law_i, law.law_f, state.f, state.i, block, k0, True, u)
    return u


@st.composite
def laws(draw: st.DrawFn, n_inputs: int = 3, max_rows: int = 12) -> LawSpec:
    """Random valid laws over raw inputs, 1 or 4 outputs, a few constants."""
    n_outputs = draw(st.sampled_from([1, 4]))
    constants = draw(st.lists(st.floats(-2, 2, allow_nan=False), min_size=0, max_size=3))
    n_registers = n_inputs + n_outputs + len(constants)
    row = st.tuples(
        st.integers(0, n_registers - 1),
        st.integers(0, n_registers - 1),
        st.integers(0, len(OPERATOR_NAMES) - 1),
        st.integers(0, n_inputs + n_outputs - 1),
    )
    rows = draw(st.lists(row, min_size=0, max_size=max_rows))
    return LawSpec(
        instructions=rows,
        constants=constants,
        inputs=[f"s{i + 1}" for i in range(n_inputs)],
        n_outputs=n_outputs,
    )


signal_values = st.one_of(st.sampled_from(SPECIAL), st.floats(-10, 10, allow_nan=False))


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(spec=laws(), data=st.data())
def test___random_law_and_inputs___kernel_commands_equal_reference(
    spec: LawSpec, data: st.DataObject
) -> None:
    n_ticks = data.draw(st.integers(1, 40))
    values = np.array(
        data.draw(
            st.lists(st.lists(signal_values, min_size=3, max_size=3), min_size=n_ticks, max_size=n_ticks)
        ),
        dtype=np.float64,
    )
    # The calibration scale*v + bias turns -0.0 into +0.0 (Cp has no signed zero); so does + 0.0.
    expected = ref_commands(spec, values + 0.0)
    np.testing.assert_array_equal(run_kernel(spec, values), expected)


def test___division_by_zero___no_exception_and_hold_keeps_previous_command() -> None:
    # out = s1 / s2: positive, then 0/0 (NaN), then 1/0 (+inf), then negative.
    spec = LawSpec(instructions=[(0, 1, 3, 3)], inputs=RAW_INPUTS)
    values = np.array([[1, 1, 0]] * 3 + [[0, 0, 0]] * 3 + [[1, 0, 0]] * 3 + [[-1, 1, 0]] * 3, float)
    u = run_kernel(spec, values)[:, 0]
    np.testing.assert_array_equal(u, [1] * 6 + [1] * 3 + [0] * 3)
    law = compile_law(spec)
    state = new_state()
    block = np.zeros((len(values), 16))
    block[:, :3] = values
    run_block(law.law_i, law.law_f, state.f, state.i, block, 0, True, np.zeros((len(values), 4), np.uint8))
    assert window_stats(state).nan_holds == 6  # three ticks of 0/0 = NaN and three of 1/0 = +inf


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(spec=laws(), data=st.data())
def test___any_law___no_line_holds_a_state_shorter_than_two_ticks(spec: LawSpec, data: st.DataObject) -> None:
    values = np.array(
        data.draw(st.lists(st.lists(signal_values, min_size=3, max_size=3), min_size=60, max_size=60)), float
    )
    u = run_kernel(spec, values)
    for e in range(4):
        padded = np.concatenate([[0, 0], u[:, e]])  # the line was OFF for ever before
        changes = np.flatnonzero(np.diff(padded)) + 1
        runs = np.diff(changes)
        assert (runs >= 2).all(), (u[:, e], runs)


def test___constant_and_nan_laws___behave_as_specified() -> None:
    ones = np.ones((20, 3))
    always_on = LawSpec(instructions=[(0, 0, 0, 3)], inputs=RAW_INPUTS)  # out = s1 + s1 > 0
    assert (run_kernel(always_on, ones) == 1).all()
    empty = LawSpec(instructions=[], inputs=RAW_INPUTS)  # out stays 0 -> H(0) = 0
    assert (run_kernel(empty, ones) == 0).all()
    nan_law = LawSpec(instructions=[(3, 3, 3, 3)], inputs=RAW_INPUTS)  # 0/0: NaN every tick
    assert (run_kernel(nan_law, ones) == 0).all()  # held at the previous request, OFF


def test___guard___defers_a_one_tick_pulse_and_counts_it() -> None:
    spec = LawSpec(instructions=[(0, 0, 0, 3)], inputs=RAW_INPUTS)
    values = np.zeros((8, 3))
    values[2, 0] = 1.0  # one tick ON request
    u = run_kernel(spec, values)[:, 0]
    np.testing.assert_array_equal(u, [0, 0, 1, 1, 0, 0, 0, 0])
    np.testing.assert_array_equal(ref_lines(ref_outputs(spec, values)).lines[:, 0], u)


def test___four_outputs___line_e_follows_output_e() -> None:
    rows = [(0, 0, 0, 3), (1, 1, 0, 4), (2, 2, 0, 5), (0, 1, 0, 6)]
    spec = LawSpec(instructions=rows, inputs=RAW_INPUTS, n_outputs=4)
    values = np.array([[1, -1, 1]] * 5, float)
    np.testing.assert_array_equal(run_kernel(spec, values)[-1], [1, 0, 1, 0])


@settings(max_examples=80, deadline=None)
@given(spec=laws(), data=st.data())
def test___removing_non_effective_instructions___never_changes_commands(
    spec: LawSpec, data: st.DataObject
) -> None:
    values = np.array(
        data.draw(st.lists(st.lists(signal_values, min_size=3, max_size=3), min_size=10, max_size=10)), float
    )
    np.testing.assert_array_equal(ref_commands(spec, values), ref_commands(spec.effective(), values))
    np.testing.assert_array_equal(run_kernel(spec, values), run_kernel(spec.effective(), values))


def test___hash___ignores_non_effective_code_and_unused_operand_changes_with_constant_bits() -> None:
    base = LawSpec(instructions=[(0, 4, 6, 3), (3, 4, 1, 3)], constants=[0.1], inputs=RAW_INPUTS)
    junk = LawSpec(
        instructions=[(1, 2, 0, 2), (0, 4, 6, 3), (2, 2, 2, 1), (3, 4, 1, 3)],
        constants=[0.1],
        inputs=RAW_INPUTS,
    )
    other_operand = LawSpec(instructions=[(0, 1, 6, 3), (3, 4, 1, 3)], constants=[0.1], inputs=RAW_INPUTS)
    assert base.content_hash() == junk.content_hash() == other_operand.content_hash()
    nudged = np.nextafter(0.1, 1.0)
    changed = LawSpec(instructions=base.instructions, constants=[float(nudged)], inputs=RAW_INPUTS)
    assert changed.content_hash() != base.content_hash()
    two_outputs_used = LawSpec(instructions=[(0, 4, 6, 3), (3, 4, 0, 3)], constants=[0.1], inputs=RAW_INPUTS)
    assert two_outputs_used.content_hash() != base.content_hash()
    assert compile_law(junk).n_effective == 2


def test___moving_average_and_fluctuation___match_numpy_over_200_samples() -> None:
    rng = np.random.default_rng(7)
    n = 700
    cp = rng.standard_normal((n, 16))
    spec = LawSpec(instructions=[(0, 0, 0, 16)], inputs=[f"s'{i}" for i in range(1, 17)])
    law = compile_law(spec)
    state = new_state()
    u = np.zeros(4, np.uint8)
    for k in range(n):
        tick(law.law_i, law.law_f, state.f, state.i, cp[k], k, False, u)
        window = cp[max(0, k - 199) : k + 1]
        np.testing.assert_allclose(
            state.f[layout.F_MEAN : layout.F_MEAN + 16], window.mean(axis=0), rtol=0, atol=1e-12
        )
        np.testing.assert_allclose(
            state.f[layout.F_FLUCT : layout.F_FLUCT + 16], cp[k] - window.mean(axis=0), rtol=0, atol=1e-12
        )


def test___morlet___matches_the_architecture_formula() -> None:
    rng = np.random.default_rng(3)
    n = 600
    cp = np.zeros((n, 16))
    cp[:, 3] = np.sin(2 * np.pi * 320 * np.arange(n) / 2000) + 0.1 * rng.standard_normal(n)
    inputs = [f"shat4_{k}" for k in range(1, 6)] + ["sbar4", "s'4"]
    out = len(inputs)
    spec = LawSpec(instructions=[(3, 3, 0, out)], inputs=inputs)  # reads shat4_4 (320 Hz)
    law = compile_law(spec)
    state = new_state()
    u = np.zeros(4, np.uint8)
    fluct = np.zeros(n)
    psi = morlet_kernels()[3]
    amplitude = 0.0
    for k in range(n):
        tick(law.law_i, law.law_f, state.f, state.i, cp[k], k, False, u)
        fluct[k] = state.f[layout.F_FLUCT + 3]
        if k >= 199:
            expected = float(np.dot(psi, fluct[k - 199 : k + 1]))
            assert state.f[layout.F_MORLET_OUT] == pytest.approx(expected, rel=1e-12, abs=1e-9)
        if k >= 400:
            amplitude = max(amplitude, abs(state.f[layout.F_MORLET_OUT]))
    assert 800 < amplitude < 1100  # a unit sinusoid at f_c gives about F_RT / 2 = 1000


def test___harmonics___follow_the_integer_sample_index_and_are_zero_at_k0() -> None:
    table = harmonic_table()
    periods = [200, 100, 40, 20, 10, 8, 6, 5, 4]
    for j, p in enumerate(periods):
        k = np.arange(p)
        np.testing.assert_allclose(table[j, :p], np.sin(2 * np.pi * k / p), atol=1e-15)
        assert table[j, 0] == 0.0
    # out = h7 (St 6.6): 6-sample period, ON for k mod 6 in {1, 2}; the guard keeps 2 ticks.
    spec = LawSpec(instructions=[(6, 6, 0, 9)], inputs=[f"h{j}" for j in range(1, 10)])
    u = run_kernel(spec, np.zeros((24, 1)))[:, 0]
    np.testing.assert_array_equal(u[:12], [0, 1, 1, 0, 0, 0] * 2)
    u_shifted = run_kernel(spec, np.zeros((24, 1)), k0=6_000_000)[:, 0]
    np.testing.assert_array_equal(u_shifted, u)


def test___off_law_and_accumulators___report_window_statistics() -> None:
    state = new_state()
    spec = LawSpec(instructions=[(6, 6, 0, 9)], inputs=[f"h{j}" for j in range(1, 10)])
    law = compile_law(spec)
    block = np.full((600, 16), -0.2)
    u = np.zeros((600, 4), np.uint8)
    run_block(law.law_i, law.law_f, state.f, state.i, block, 0, True, u)
    stats = window_stats(state)
    assert stats.window_ticks == 600
    assert stats.duty_cycle == [pytest.approx(1 / 3)] * 4
    assert stats.switch_count == [200] * 4
    assert stats.mean_cp == pytest.approx(-0.2)
    reset_accumulators(state)
    run_block(OFF_LAW.law_i, OFF_LAW.law_f, state.f, state.i, block[:10], 600, False, u[:10])
    assert lines(state) == [0, 0, 0, 0]
    assert window_stats(state).window_ticks == 0


def test___nonfinite_and_saturated_sensors___are_counted() -> None:
    state = new_state()
    set_calibration(state, np.ones(16), np.zeros(16), np.full(16, -5.0), np.full(16, 5.0))
    block = np.zeros((10, 16))
    block[2, 4] = np.nan
    block[5, 0] = 7.0
    u = np.zeros((10, 4), np.uint8)
    run_block(OFF_LAW.law_i, OFF_LAW.law_f, state.f, state.i, block, 0, True, u)
    stats = window_stats(state)
    assert stats.nonfinite_ticks == 1
    assert stats.saturated_ticks == 1
    # the moving average recovers once the NaN has left the 200-sample window
    run_block(OFF_LAW.law_i, OFF_LAW.law_f, state.f, state.i, np.zeros((200, 16)), 10, False, u.repeat(20, 0))
    assert np.isfinite(state.f[layout.F_MEAN : layout.F_MEAN + 16]).all()


def test___arity_table___matches_the_kernel_opcodes() -> None:
    assert [OPERATOR_ARITY[n] for n in OPERATOR_NAMES] == [2, 2, 2, 2, 1, 1, 1, 1]
