"""q from a Pitot channel is averaged over the window (ARCHITECTURE.md), on the simulated DAQ."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from numpy.typing import NDArray

from hw_drivers.sim_daq import SimulatedDaq
from protocol.law import LawSpec
from protocol.rig import QSource, RigConfig, SensorChannel
from rt_loop.law.compile import OFF_LAW, compile_law
from rt_loop.law.kernel import new_state, reset_accumulators, set_calibration, set_pitot, tick, window_stats
from tests.unit.rt_loop.daemon.daemon_fakes import evaluate, hello_and_baseline, make_daemon

PITOT = SensorChannel(physical_channel="Dev1/ai20", gain_pa_per_v=40.0, offset_v=0.1, wind_off_zero_v=0.02)
PITOT_RIG = RigConfig(q=QSource(kind="pitot", pitot=PITOT))


def _q_schedule(n: int) -> NDArray[np.float64]:
    """A gusty tunnel: q steps from 120 to 150 Pa half-way and ripples by 3 Pa."""
    k = np.arange(n)
    return np.where(k < n // 2, 120.0, 150.0) + 3.0 * np.sin(2 * np.pi * k / 97)


def test___q_varies_in_the_window___kernel_reports_the_window_mean_q_and_cp_on_it() -> None:
    daq = SimulatedDaq(PITOT_RIG, seed=4, q_pa=120.0)
    daq.start()
    state = new_state()
    scale, bias = PITOT_RIG.cp_calibration(120.0)  # the loop calibrates with q at the window start
    set_calibration(state, scale, bias, q_pa=120.0)
    set_pitot(state, 16, PITOT.gain_pa_per_v, PITOT.offset_v + PITOT.wind_off_zero_v)
    law = compile_law(LawSpec(instructions=[(6, 6, 0, 9)], inputs=[f"h{j}" for j in range(1, 10)]))
    volts = np.zeros(PITOT_RIG.n_analog)
    u = np.zeros(4, np.uint8)
    for k in range(400):  # before the window: not averaged
        daq.set_q_pa(300.0)
        daq.read_into(volts)
        tick(OFF_LAW.law_i, OFF_LAW.law_f, state.f, state.i, volts, k, False, u)
    reset_accumulators(state)
    n = 4000
    q = _q_schedule(n)
    pressure = np.empty((n, 16))  # p_i - p_a = Cp_true * q, what the taps feel
    for k in range(n):
        daq.set_q_pa(float(q[k]))
        daq.read_into(volts)
        pressure[k] = daq.cp * q[k]
        tick(law.law_i, law.law_f, state.f, state.i, volts, k, True, u)
        daq.write(u)
    stats = window_stats(state)
    assert stats.q_window_pa == pytest.approx(float(np.mean(q)), rel=1e-9)
    assert stats.mean_cp == pytest.approx(float(np.mean(pressure)) / np.mean(q), rel=1e-9)
    np.testing.assert_allclose(stats.mean_cp_per_tap, pressure.mean(axis=0) / np.mean(q), rtol=1e-9)


def test___no_pitot_channel_or_no_calibration_q___mean_cp_as_calibrated_and_no_window_q() -> None:
    state = new_state()
    volts = np.full(17, -0.2)
    u = np.zeros(4, np.uint8)
    tick(OFF_LAW.law_i, OFF_LAW.law_f, state.f, state.i, volts, 0, True, u)
    assert window_stats(state).q_window_pa is None
    set_pitot(state, 16, 40.0, 0.0)  # configured, but the calibration never said its q
    tick(OFF_LAW.law_i, OFF_LAW.law_f, state.f, state.i, volts, 1, True, u)
    stats = window_stats(state)
    assert stats.q_window_pa is None
    assert stats.mean_cp == pytest.approx(-0.2)
    with pytest.raises(ValueError, match="Pitot channel 3 is a sensor channel"):
        set_pitot(state, 3, 40.0, 0.0)


def test___pitot_reads_nan_for_the_whole_window___falls_back_to_the_calibration_q() -> None:
    state = new_state()
    set_calibration(state, np.ones(16), np.zeros(16), q_pa=130.0)
    set_pitot(state, 16, 40.0, 0.1)
    volts = np.full(17, -0.2)
    volts[16] = np.nan
    u = np.zeros(4, np.uint8)
    tick(OFF_LAW.law_i, OFF_LAW.law_f, state.f, state.i, volts, 0, True, u)
    stats = window_stats(state)
    assert stats.q_window_pa is None and stats.mean_cp == pytest.approx(-0.2)


class GustyDaq(SimulatedDaq):
    """The simulated DAQ with q rising 0.01 Pa per sample from 120 Pa; remembers q and Cp per sample."""

    def __init__(self) -> None:
        super().__init__(PITOT_RIG, seed=3, q_pa=120.0)
        self.q_read: list[float] = []
        self.pressure: list[NDArray[np.float64]] = []

    def read_into(self, volts: NDArray[np.float64]) -> int:
        self.set_q_pa(120.0 + 0.01 * self.samples_read)
        self.q_read.append(self.q_pa)
        done = super().read_into(volts)
        self.pressure.append(self.cp * self.q_pa)
        return done


def test___loop_on_the_simulated_daq_with_pitot___result_q_is_the_window_mean(tmp_path: Path) -> None:
    daq = GustyDaq()
    daemon = make_daemon(
        tmp_path, daq, rig=PITOT_RIG, window_s=0.3, min_baseline_window_s=0.3, fused_sim=False
    )
    hello_and_baseline(daemon, window_s=0.3)
    law = LawSpec(instructions=[(6, 6, 0, 9)], inputs=[f"h{j}" for j in range(1, 10)])
    result = evaluate(daemon, law).result
    assert result.valid, result.invalid_reasons
    first, n = result.first_sample_index, result.window_samples
    window_q = np.array(daq.q_read[first : first + n])  # read number k is sample index k
    assert result.q_pa == pytest.approx(float(window_q.mean()), rel=1e-9)
    assert result.q_pa - window_q[0] > 2.5  # not the q at the start of the window
    window_pressure = np.array(daq.pressure[first : first + n])
    assert result.mean_cp == pytest.approx(float(window_pressure.mean() / window_q.mean()), rel=1e-9)


def test___simulated_daq_set_q_to_zero___clear_error() -> None:
    with pytest.raises(ValueError, match="positive dynamic pressure"):
        SimulatedDaq(PITOT_RIG).set_q_pa(0.0)
