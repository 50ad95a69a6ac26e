"""Windowed features (sbar, s', s_hat) equal their exact values over the window, whatever came before."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from protocol.law import LawSpec
from rt_loop.law import layout
from rt_loop.law.compile import compile_law
from rt_loop.law.features import morlet_kernels
from rt_loop.law.kernel import KernelState, new_state, reset_accumulators, tick
from tests.reference import UNIT_ROUNDOFF, ref_morlet, ref_windows

MORLET_LAW = LawSpec(instructions=[(0, 1, 0, 2)], inputs=["shat1_4", "shat2_1"])
"""Reads s_hat of sensor 1 (320 Hz) and sensor 2 (100 Hz): Morlet pairs 0 and 1."""


def _noise(n: int, seed: int = 5) -> np.ndarray:
    return -0.2 + 0.04 * np.random.default_rng(seed).standard_normal((n, 16))


Arrays = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]


def _run(cp: np.ndarray, spec: LawSpec = MORLET_LAW, state: KernelState | None = None, k0: int = 0) -> Arrays:
    """Tick through ``cp``; per tick the means, fluctuations, the two Morlet outputs and the lines."""
    law = compile_law(spec)
    state = new_state() if state is None else state
    u = np.zeros(4, np.uint8)
    means = np.empty_like(cp)
    flucts = np.empty_like(cp)
    morlet = np.empty((len(cp), 2))
    lines = np.empty((len(cp), 4), np.uint8)
    for k in range(len(cp)):
        tick(law.law_i, law.law_f, state.f, state.i, cp[k], k0 + k, True, u)
        means[k] = state.f[layout.F_MEAN : layout.F_MEAN + 16]
        flucts[k] = state.f[layout.F_FLUCT : layout.F_FLUCT + 16]
        morlet[k] = state.f[layout.F_MORLET_OUT : layout.F_MORLET_OUT + 2]
        lines[k] = u
    return means, flucts, morlet, lines


def _morlet_tolerance(exact_fluct: np.ndarray, fluct_tolerance: np.ndarray, psi: np.ndarray) -> np.ndarray:
    """Per tick: sum |psi_m| (s' error bound)_m + 256 u sum |psi_m s'_m| (docs/kernel.md)."""
    taps = len(psi)
    pad = np.zeros(taps - 1)
    s = np.concatenate([pad, np.abs(exact_fluct)])
    e = np.concatenate([pad, fluct_tolerance])
    w = np.abs(psi)
    rounding = 256 * UNIT_ROUNDOFF
    return np.array([w @ e[n : n + taps] + rounding * (w @ s[n : n + taps]) for n in range(len(exact_fluct))])


def _assert_windows_exact(cp: np.ndarray, means: np.ndarray, flucts: np.ndarray, morlet: np.ndarray) -> None:
    ref = ref_windows(cp)
    np.testing.assert_array_less(np.abs(means - ref.means), ref.mean_tolerance + 1e-300)
    fluct_tolerance = ref.mean_tolerance + UNIT_ROUNDOFF * np.abs(ref.fluctuations)
    np.testing.assert_array_less(np.abs(flucts - ref.fluctuations), fluct_tolerance + 1e-300)
    psi = morlet_kernels()
    for column, (sensor, filt) in enumerate([(0, 3), (1, 0)]):
        exact = ref_morlet(ref.fluctuations[:, sensor], psi[filt])
        bound = _morlet_tolerance(ref.fluctuations[:, sensor], fluct_tolerance[:, sensor], psi[filt])
        np.testing.assert_array_less(np.abs(morlet[:, column] - exact), bound + 1e-300)


@pytest.mark.parametrize("glitch", [1e12, 1e16, 1e20, -1e20, 1e300])
def test___one_huge_sample_at_tick_100___every_window_exact_before_during_and_after(glitch: float) -> None:
    cp = _noise(4000)
    cp[100, 0] = glitch
    cp[100, 1] = glitch
    means, flucts, morlet, _ = _run(cp)
    _assert_windows_exact(cp, means, flucts, morlet)
    # the reproducer: at tick 3999 sbar1 was off by 2.9e-6 (1e12) up to 0.199 (1e20)
    exact = np.mean(cp[3800:4000, 0])
    assert abs(means[3999, 0] - exact) <= 1e-15


def test___a_window_of_exact_zeros___means_fluctuations_and_morlet_exactly_zero_no_flip() -> None:
    cp = np.concatenate([_noise(700), np.zeros((600, 16))])
    cp[350, 0] = 1e16
    plus = LawSpec(instructions=[(0, 0, 0, 1)], inputs=["s'1"])  # H(s'1 + s'1)
    minus = LawSpec(instructions=[(0, 0, 1, 1), (1, 0, 1, 1)], inputs=["s'1"])  # H((s'1 - s'1) - s'1)
    means, flucts, morlet, on_plus = _run(cp, plus)
    _, _, _, on_minus = _run(cp, minus)
    zero_window = slice(700 + 199, 1300)
    assert (means[zero_window] == 0.0).all()
    assert (flucts[zero_window] == 0.0).all()
    assert (on_plus[zero_window.start + 2 :] == 0).all()
    assert (on_minus[zero_window.start + 2 :] == 0).all()
    _, _, morlet, _ = _run(cp)
    assert (morlet[700 + 399 :] == 0.0).all()  # s_hat's 200 s' samples are all exactly 0


def test___state_carries_across_evaluations___windows_exact_over_the_joined_stream() -> None:
    cp = _noise(2600, seed=9)
    cp[100, 0:2] = 1e20
    cp[1450, 1] = 1e16
    state = new_state()
    first = _run(cp[:300], state=state)  # evaluation 1 ends 200 ticks after the glitch
    reset_accumulators(state)
    other = LawSpec(instructions=[(0, 1, 2, 2)], inputs=["shat1_4", "shat2_1"])
    second = _run(cp[300:], other, state=state, k0=0)  # evaluation 2: new law, k restarts
    joined = [np.concatenate([a, b]) for a, b in zip(first[:3], second[:3], strict=True)]
    _assert_windows_exact(cp, *joined)
    assert abs(second[0][-1, 0] - np.mean(cp[-200:, 0])) <= 1e-15


def test___nan_and_inf_samples___windows_non_finite_exactly_while_they_are_in_it() -> None:
    cp = _noise(900, seed=2)
    cp[50, 0] = np.nan
    cp[300, 1] = np.inf
    cp[310, 1] = -np.inf
    cp[600, 2] = np.inf
    means, flucts, morlet, _ = _run(cp)
    ref = ref_windows(cp)
    np.testing.assert_array_equal(np.isnan(means), np.isnan(ref.means))
    np.testing.assert_array_equal(np.isinf(means), np.isinf(ref.means))
    finite = np.isfinite(ref.means)
    error = np.abs(means[finite] - ref.means[finite])
    np.testing.assert_array_less(error, ref.mean_tolerance[finite] + 1e-300)
    np.testing.assert_array_equal(np.isnan(flucts), np.isnan(ref.fluctuations))
    assert np.isfinite(means[-1]).all() and np.isfinite(morlet[-1]).all()


sample_values = st.one_of(
    st.sampled_from([0.0, 1e12, -1e16, 1e20, 1e-300, -0.2]),
    st.floats(-1.0, 1.0, allow_nan=False),
)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test___random_streams_with_huge_and_zero_runs___kernel_windows_equal_the_reference(
    data: st.DataObject,
) -> None:
    n = data.draw(st.integers(1, 700))
    rng = np.random.default_rng(data.draw(st.integers(0, 2**32 - 1)))
    cp = np.zeros((n, 16))
    for c in range(2):
        runs = data.draw(st.lists(st.tuples(sample_values, st.integers(1, 250)), min_size=1, max_size=8))
        column = np.concatenate([np.full(length, value) for value, length in runs])[:n]
        cp[: len(column), c] = column
    cp[:, 2:] = rng.standard_normal((n, 14))
    means, flucts, morlet, _ = _run(cp)
    _assert_windows_exact(cp, means, flucts, morlet)
