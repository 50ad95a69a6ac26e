"""Numbers behind the spectral figures: PSD peaks, duty cycles, coherence, one period, kernel commands."""

from __future__ import annotations

import numpy as np
import pytest

from learner.periodic import reachable_cases
from learner.report.commands import CommandGenerator, command_signal
from learner.report.spectra import (
    coherence_amplitude,
    dominant_frequency,
    duty_cycle,
    one_period,
    period_start,
    psd,
)
from protocol.constants import SAMPLE_RATE_HZ
from protocol.law import OPCODE, LawSpec

HARMONICS = [f"h{j}" for j in range(1, 10)]


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(7)


def pattern(period: int, on: int, periods: int) -> np.ndarray:
    one = np.zeros(period)
    one[:on] = 1.0
    return np.tile(one, periods)


@pytest.mark.parametrize(("period", "on"), [(10, 4), (40, 12), (200, 60), (4, 2)])
def test___periodic_command___psd_peak_is_at_its_frequency(period: int, on: int) -> None:
    f, s = psd(pattern(period, on, 20_000 // period))
    assert dominant_frequency(f, s) == pytest.approx(SAMPLE_RATE_HZ / period, abs=1e-6)


def test___six_sample_period___peak_between_bins_is_refined_to_333_hz() -> None:
    f, s = psd(pattern(6, 2, 4000))
    assert f[1] - f[0] == pytest.approx(1.0)
    assert dominant_frequency(f, s) == pytest.approx(1000.0 / 3.0, abs=0.1)


def test___constant_command___has_no_dominant_frequency() -> None:
    f, s = psd(np.ones(4000))
    assert dominant_frequency(f, s) is None


@pytest.mark.parametrize(("period", "on"), [(6, 2), (8, 2), (200, 66), (10, 3)])
def test___duty_cycle_over_whole_periods___is_exact(period: int, on: int) -> None:
    assert duty_cycle(pattern(period, on, 60)) == on / period


def test___duty_cycle_of_nothing___is_an_error() -> None:
    with pytest.raises(ValueError, match="empty"):
        duty_cycle(np.zeros(0))


def test___periodic_law_through_the_kernel___exact_duty_and_peak_at_333_hz() -> None:
    """H(h7 - c) at a reachable threshold: n of 6 samples ON, exactly, once the guard lets it."""
    case = next(c for c in reachable_cases(6) if c.on_samples == 2)
    law = LawSpec(instructions=[(6, 10, OPCODE["-"], 9)], inputs=HARMONICS, constants=[case.threshold])
    lines = CommandGenerator().lines(law, np.zeros((6 * 1000, 16)), k0=0)
    u = command_signal(lines, 1)
    assert np.array_equal(lines[:, 0], lines[:, 3])
    assert duty_cycle(u[60:]) == 2 / 6
    f, s = psd(u)
    assert dominant_frequency(f, s) == pytest.approx(1000.0 / 3.0, abs=0.1)


def test___kernel_commands_start_at_k0___harmonic_phase_follows_the_sample_index() -> None:
    law = LawSpec(instructions=[(6, 10, OPCODE["-"], 9)], inputs=HARMONICS, constants=[0.5])
    generator = CommandGenerator()
    late = generator.lines(law, np.zeros((600, 16)), k0=3)[:, 0]
    early = generator.lines(law, np.zeros((603, 16)), k0=0)[:, 0]
    assert np.array_equal(late[12:], early[15:])
    with pytest.raises(ValueError, match="N x 16"):
        generator.lines(law, np.zeros((10, 3)))


def test___coherence_of_a_signal_with_itself___is_one(rng: np.random.Generator) -> None:
    x = rng.normal(size=8000)
    _, c = coherence_amplitude(x, x)
    finite = np.isfinite(c)
    assert finite[1:].all()
    np.testing.assert_allclose(c[finite], 1.0, atol=1e-9)


def test___coherence_of_independent_noise___is_far_from_one(rng: np.random.Generator) -> None:
    _, c = coherence_amplitude(rng.normal(size=20_000), rng.normal(size=20_000))
    assert np.nanmean(c) < 0.3


def test___coherence_of_a_command_and_a_delayed_response___is_one_at_the_forcing(
    rng: np.random.Generator,
) -> None:
    u = pattern(6, 2, 4000)
    response = 0.05 * np.roll(u, 11) + 0.001 * rng.normal(size=u.size)
    f, c = coherence_amplitude(u, response)
    at = int(np.argmin(np.abs(f - 1000.0 / 3.0)))
    assert c[at] > 0.95


def test___coherence_needs_equal_lengths_and_enough_samples() -> None:
    with pytest.raises(ValueError, match="one length"):
        coherence_amplitude(np.zeros(100), np.zeros(200))
    with pytest.raises(ValueError, match="at least 32"):
        coherence_amplitude(np.zeros(8), np.zeros(8))


def test___one_period___starts_at_a_rising_edge_and_has_the_period() -> None:
    u = np.roll(pattern(10, 3, 5), 4)
    assert period_start(u, 10) == 4
    np.testing.assert_array_equal(one_period(u, 10), pattern(10, 3, 1))
    with pytest.raises(ValueError, match="needs more"):
        one_period(u, 60)
