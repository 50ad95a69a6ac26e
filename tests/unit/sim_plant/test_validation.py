"""Section 5 of sim_plant_model.md: every validation item at the note's tolerance.

Runs follow the note's reference protocol unless an item says otherwise: 2 s unforced
from the initial state, then 10 s with the law, J = mean recorded Cp over the 10 s / -C_b0,
8 seeds (the reference table's), seed-averaged. Laws run through the real tick kernel
(rt_loop.law.batch), periodic cases as exact command sequences (sim_plant.openloop).
"""

from __future__ import annotations

import itertools
from functools import cache

import numpy as np
import pytest
from scipy.signal import welch

from protocol.law import OPCODE, LawSpec
from rt_loop.law.batch import BatchEvaluation, Timeline, evaluate_law
from sim_plant.config import PlantConfig
from sim_plant.openloop import PeriodicCase, reference_j
from sim_plant.plant import Plant
from sim_plant.sweep import paper_cases

SEEDS = tuple(range(8))
REFERENCE = Timeline(rest_s=2.0, settle_s=0.0, window_s=10.0)
FS = 2000.0
ST_PER_HZ = 0.297 / 15.0


def _op(name: str) -> int:
    return OPCODE[name]


B1H = LawSpec(instructions=[(0, 1, _op("/"), 2), (2, 3, _op("-"), 2)], constants=[0.622], inputs=["h5", "h8"])
B2H = LawSpec(instructions=[(0, 1, _op("-"), 2), (2, 3, _op("-"), 2)], constants=[0.2], inputs=["h9", "h7"])
B3H = LawSpec(instructions=[(2, 0, _op("*"), 1), (1, 3, _op("-"), 1)], constants=[-0.479, 0.2], inputs=["h7"])
B4H = LawSpec(
    instructions=[(0, 2, _op("/"), 1), (1, 1, _op("tanh"), 1), (1, 3, _op("-"), 1)],
    constants=[-0.376, 0.2],
    inputs=["h8"],
)


def _feedback(sensor_input: str) -> LawSpec:
    """H(tanh(tanh(x)) - 0.1)."""
    return LawSpec(
        instructions=[(0, 0, _op("tanh"), 1), (1, 1, _op("tanh"), 1), (1, 2, _op("-"), 1)],
        constants=[0.1],
        inputs=[sensor_input],
    )


MORLET_SISO = LawSpec(
    instructions=[(0, 0, _op("tanh"), 1), (1, 2, _op("-"), 1)], constants=[0.13], inputs=["shat4_4"]
)


@cache
def _case_j(period: int, n_on: int, ps_bar: float = 4.0) -> tuple[float, float]:
    """Seed-mean (J, C_mu) of a periodic case under the reference protocol."""
    config = PlantConfig(ps_bar=ps_bar)
    runs = [reference_j(PeriodicCase(period, n_on).pattern(), seed, config) for seed in SEEDS]
    return float(np.mean([j for j, _ in runs])), float(np.mean([m.c_mu for _, m in runs]))


@cache
def _grid() -> dict[tuple[int, int], float]:
    return {(c.period, c.n_on): _case_j(c.period, c.n_on)[0] for c in paper_cases()}


def _st(period: int) -> float:
    return FS / period * ST_PER_HZ


def _law_runs(spec: LawSpec, seeds: tuple[int, ...] = SEEDS) -> list[BatchEvaluation]:
    return [evaluate_law(spec, seed, REFERENCE, baseline_mean_cp=-0.2, record_trace=True) for seed in seeds]


def _law_lines(run: BatchEvaluation) -> np.ndarray:
    trace = run.trace
    assert trace is not None
    return trace.lines[trace.law_start : trace.window_end, 0].astype(np.float64)


def _start_s(lines: np.ndarray) -> float | None:
    """First time a 50 ms window holds >= 10 switches (sustained forcing has begun)."""
    switches = np.abs(np.diff(lines))
    counts = np.convolve(switches, np.ones(100), "valid")
    hits = np.flatnonzero(counts >= 10)
    return None if hits.size == 0 else hits[0] / FS


def _dominant_st(lines: np.ndarray) -> float:
    f, p = welch(lines - lines.mean(), fs=FS, nperseg=4000)
    return float(f[np.argmax(p)] * ST_PER_HZ)


def _fluctuation(cp: np.ndarray) -> np.ndarray:
    """s' = s minus its 200-sample moving average, the current sample included."""
    cs = np.cumsum(np.vstack([np.zeros((1, cp.shape[1])), cp]), axis=0)
    return np.asarray(cp[199:] - (cs[200:] - cs[:-200]) / 200.0)


# 1 ---------------------------------------------------------------------------------------
def test___item1___unforced_j_is_one_per_10_s() -> None:
    for seed in SEEDS:
        j, _ = reference_j(None, seed)
        assert j == pytest.approx(1.0, abs=0.02), seed


def test___item1___unforced_j_is_one_over_100_s() -> None:
    for seed in (0, 1, 2):
        j, _ = reference_j(None, seed, forced_s=100.0)
        assert j == pytest.approx(1.0, abs=0.008), seed


# 2 ---------------------------------------------------------------------------------------
def test___item2___st_04_at_duty_30_to_40_gives_141_and_the_largest_j() -> None:
    grid = _grid()
    for n_on in (30, 33, 40):
        assert grid[(100, n_on)] == pytest.approx(1.41, abs=0.07), n_on
    best_case = max(grid, key=lambda key: grid[key])
    assert best_case[0] == 100


# 3 ---------------------------------------------------------------------------------------
def test___item3___j_below_one_from_st_1_and_falling_along_duty_40() -> None:
    grid = _grid()
    for (period, n_on), j in grid.items():
        if _st(period) >= 1.0 - 1e-9:
            assert j < 1.0, (period, n_on, j)
    for duty in (0.25, 0.30, 1 / 3, 0.40):
        series = sorted(
            ((_st(p), j) for (p, n), j in grid.items() if abs(n / p - duty) < 0.005 and 0.39 < _st(p) < 8.1)
        )
        for (_, j_low), (_, j_high) in itertools.pairwise(series):
            assert j_high <= j_low + 0.01, (duty, series)
    path = [(100, 30), (40, 10), (20, 5), (10, 3), (8, 2), (6, 2), (5, 2)]
    values = [grid[c] for c in path]
    assert all(b <= a + 0.01 for a, b in itertools.pairwise(values)), values


# 4 ---------------------------------------------------------------------------------------
def test___item4___optimum_at_st_66_33_percent() -> None:
    grid = _grid()
    j_star = grid[(6, 2)]
    assert j_star == pytest.approx(0.664, abs=0.02)
    assert grid[(5, 2)] == pytest.approx(j_star, abs=0.015)
    minimum = min(grid.values())
    assert min(grid, key=lambda key: grid[key])[0] in (6, 5)
    assert grid[(4, 2)] >= minimum - 0.005


# 5 ---------------------------------------------------------------------------------------
def test___item5___c_mu_at_the_optimum() -> None:
    c_mu_star = _case_j(6, 2)[1]
    assert c_mu_star == pytest.approx(9.6e-3, rel=0.20)
    assert _case_j(5, 2)[1] > c_mu_star


# 6 ---------------------------------------------------------------------------------------
def test___item6___j_falls_with_supply_pressure_and_saturates() -> None:
    j = {ps: _case_j(6, 2, ps)[0] for ps in (1.8, 3.0, 4.0, 4.5)}
    assert j[1.8] > j[3.0] > j[4.0] > j[4.5]
    assert abs(j[4.5] - j[4.0]) / 0.5 <= 0.3 * abs(j[3.0] - j[1.8]) / 1.2


# 7 ---------------------------------------------------------------------------------------
def test___item7___multi_frequency_laws() -> None:
    j_star = _case_j(6, 2)[0]
    js = {}
    for name, spec in (("b1h", B1H), ("b2h", B2H), ("b3h", B3H), ("b4h", B4H)):
        values = [run.result.j for run in _law_runs(spec)]
        js[name] = float(np.mean([v for v in values if v is not None]))
        assert 0.64 <= js[name] <= 0.69, (name, js[name])
    assert js["b1h"] <= j_star + 0.01


# 8 ---------------------------------------------------------------------------------------
def test___item8___sensor_feedback_on_s4_starts_and_locks() -> None:
    j_star = _case_j(6, 2)[0]
    runs = _law_runs(_feedback("s'4"))
    starts = [_start_s(_law_lines(run)) for run in runs]
    started = [s for s in starts if s is not None and s <= 2.0]
    assert len(started) >= 0.8 * len(runs), starts
    st = [_dominant_st(_law_lines(run)[int(FS * 2) :]) for run in runs]
    duty = [float(_law_lines(run)[int(FS * 2) :].mean()) for run in runs]
    j = float(np.mean([run.result.j for run in runs if run.result.j is not None]))
    assert float(np.mean(st)) == pytest.approx(6.9, abs=0.4), st
    assert float(np.mean(duty)) == pytest.approx(0.35, abs=0.06), duty
    assert 0.65 <= j <= 0.75 and j > j_star


def test___item8___the_s1_version_never_sustains_forcing() -> None:
    for run in _law_runs(_feedback("s'1")):
        assert _start_s(_law_lines(run)) is None


# 9 ---------------------------------------------------------------------------------------
def test___item9___morlet_siso_locks_between_st_61_and_69() -> None:
    runs = _law_runs(MORLET_SISO)
    for run in runs:
        lines = _law_lines(run)
        assert _start_s(lines) is not None
        assert 6.1 <= _dominant_st(lines[int(FS * 2) :]) <= 6.9
    j = float(np.mean([run.result.j for run in runs if run.result.j is not None]))
    assert j <= 0.70


# 10 --------------------------------------------------------------------------------------
def test___item10___tube_minus_3db_near_100_hz_and_35_ms_delay() -> None:
    taps = np.asarray(PlantConfig().fir_taps)
    f = np.linspace(0.0, 1000.0, 20001)
    response = np.abs(np.exp(-2j * np.pi * np.outer(f / FS, np.arange(taps.size))) @ taps)
    f_3db = f[np.flatnonzero(response < 1 / np.sqrt(2))[0]]
    assert f_3db == pytest.approx(100.0, abs=15.0)
    delay_ms = 1e3 * float(np.sum(np.arange(taps.size) * taps) / np.sum(taps)) / FS
    assert delay_ms == pytest.approx(3.5, abs=0.5)
    assert response[np.argmin(np.abs(f - 1000.0 / 3.0))] == pytest.approx(0.38, abs=0.03)


def test___item10___actuation_to_sensing_delay_of_one_pulse() -> None:
    n, k0 = 3600, 3000
    response = np.zeros(60)
    for seed in SEEDS:
        base = Plant(seed=seed).run_unforced(n).mean_cp
        handed = np.zeros(n, dtype=np.uint8)
        handed[k0 + 1 : k0 + 3] = 1  # computed from samples k0, k0 + 1; the latch hands them over one later
        response += (Plant(seed=seed).run(handed).mean_cp - base)[k0 : k0 + 60]
    response /= len(SEEDS)
    peak = int(np.argmax(np.abs(response)))
    onset = int(np.flatnonzero(np.abs(response) >= 0.1 * abs(response[peak]))[0])
    assert 4.0 <= onset / FS * 1e3 <= 6.0
    assert 5.0 <= peak / FS * 1e3 <= 7.0


# 11 --------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def unforced_cp() -> np.ndarray:
    plant = Plant(seed=0)
    plant.run_unforced(4000)
    return plant.run_unforced(int(60 * FS)).cp


def test___item11___unforced_spread_largest_in_the_lower_half_near_y0(unforced_cp: np.ndarray) -> None:
    spread = _fluctuation(unforced_cp).std(axis=0)
    config = PlantConfig()
    top = int(np.argmax(spread))
    assert config.tap_z[top] < 0.5 and config.tap_y[top] == 0.0, spread


def test___item11___spectra_of_s1_to_s4_peak_at_st_01(unforced_cp: np.ndarray) -> None:
    f, p = welch(_fluctuation(unforced_cp)[:, :4], fs=FS, nperseg=8192, axis=0)
    for i in range(4):
        assert f[np.argmax(p[:, i])] * ST_PER_HZ == pytest.approx(0.1, abs=0.04), i


def test___item11___forcing_frequency_visible_in_every_tap(unforced_cp: np.ndarray) -> None:
    pattern = PeriodicCase(6, 2).pattern()[:, 0]
    handed = np.concatenate([np.zeros(4001, dtype=np.uint8), np.tile(pattern, 4000)[:-1]])
    forced = Plant(seed=0).run(handed).cp[4000:]
    f, p_forced = welch(forced, fs=FS, nperseg=1200, axis=0)
    _, p_unforced = welch(unforced_cp[: forced.shape[0]], fs=FS, nperseg=1200, axis=0)
    k = int(np.argmin(np.abs(f - 1000.0 / 3.0)))
    assert np.all(p_forced[k] > 10.0 * p_unforced[k])
    neighbourhood = np.median(p_forced[k - 60 : k + 60], axis=0)
    assert np.all(p_forced[k] > 100.0 * neighbourhood)


@pytest.mark.slow
def test___item1_slow___unforced_j_over_100_s_on_more_seeds() -> None:
    for seed in range(3, 11):
        j, _ = reference_j(None, seed, forced_s=100.0)
        assert j == pytest.approx(1.0, abs=0.008), seed


@pytest.mark.slow
def test___items2_to_5_slow___hold_on_another_set_of_16_seeds() -> None:
    seeds = tuple(range(100, 116))

    def j_of(period: int, n_on: int) -> tuple[float, float]:
        runs = [reference_j(PeriodicCase(period, n_on).pattern(), s) for s in seeds]
        return float(np.mean([j for j, _ in runs])), float(np.mean([m.c_mu for _, m in runs]))

    grid = {(c.period, c.n_on): j_of(c.period, c.n_on) for c in paper_cases()}
    assert grid[(100, 30)][0] == pytest.approx(1.41, abs=0.07)
    assert max(grid, key=lambda key: grid[key][0])[0] == 100
    assert grid[(6, 2)][0] == pytest.approx(0.664, abs=0.02)
    assert grid[(5, 2)][0] == pytest.approx(grid[(6, 2)][0], abs=0.015)
    assert min(grid, key=lambda key: grid[key][0])[0] in (6, 5)
    assert grid[(6, 2)][1] == pytest.approx(9.6e-3, rel=0.2) and grid[(5, 2)][1] > grid[(6, 2)][1]
