"""SimulatedDaq: the DaqBackend contract, the output latch, volts through the rig calibration."""

from __future__ import annotations

import numba
import numpy as np
import pytest

from hw_drivers.base import DaqBackend, DaqReadError, DaqWriteError
from hw_drivers.sim_daq import SimulatedDaq, simulated_read
from protocol.rig import AuxiliaryChannel, QSource, RigConfig, SensorChannel
from rt_loop.law.compile import OFF_LAW
from rt_loop.law.kernel import new_state, set_calibration, tick
from sim_plant import layout as PL
from sim_plant.plant import Plant


def _rig() -> RigConfig:
    sensors = [
        SensorChannel(
            physical_channel=f"Dev1/ai{i}",
            gain_pa_per_v=50.0 + 3 * i,
            offset_v=0.01 * i,
            wind_off_zero_v=-0.002 * i,
        )
        for i in range(16)
    ]
    return RigConfig(
        sensors=sensors,
        q=QSource(
            kind="pitot", pitot=SensorChannel(physical_channel="Dev1/ai20", gain_pa_per_v=40.0, offset_v=0.1)
        ),
        auxiliary=[
            AuxiliaryChannel(
                name="p0",
                physical_channel="Dev1/ai21",
                role="reservoir_pressure",
                gain_per_v=2.0,
                offset_v=0.05,
                unit="bar",
            ),
            AuxiliaryChannel(name="temp", physical_channel="Dev1/ai22", role="temperature", offset_v=0.3),
        ],
    )


def _pattern(k: int) -> np.ndarray:
    on = 1 if k % 6 < 2 else 0
    return np.array([on, on, on, on], dtype=np.uint8)


def test___simulated_daq___satisfies_the_protocol() -> None:
    daq: DaqBackend = SimulatedDaq()
    assert isinstance(daq, DaqBackend)
    assert daq.hardware_timed is False and daq.late_samples == 0 and daq.n_analog == 16


def test___read___before_start_or_into_a_short_buffer_fails_clearly() -> None:
    daq = SimulatedDaq()
    with pytest.raises(DaqReadError, match="not started"):
        daq.read_into(np.zeros(16))
    daq.start()
    with pytest.raises(DaqReadError, match="float64"):
        daq.read_into(np.zeros(8))


def test___written_lines___reach_the_plant_at_the_next_sample() -> None:
    daq = SimulatedDaq(seed=4)
    daq.start()
    volts = np.zeros(daq.n_analog)
    n = 400
    recorded = np.empty((n, 16))
    computed = np.zeros((n, 4), dtype=np.uint8)
    for k in range(n):
        daq.read_into(volts)
        recorded[k] = daq.cp
        computed[k] = _pattern(k) if k >= 50 else 0
        daq.write(computed[k])
    handed = np.vstack([np.zeros((1, 4), dtype=np.uint8), computed[:-1]])
    expected = Plant(seed=4, multi_input=True).run(handed).cp
    np.testing.assert_array_equal(recorded, expected)


def test___volts___become_the_same_cp_through_the_kernel_calibration() -> None:
    rig = _rig()
    daq = SimulatedDaq(rig=rig, seed=1, q_pa=130.0)
    daq.start()
    state = new_state()
    scale, bias = rig.cp_calibration(130.0)
    set_calibration(state, np.array(scale), np.array(bias))
    volts = np.zeros(daq.n_analog)
    u = np.zeros(4, dtype=np.uint8)
    for _ in range(50):
        daq.read_into(volts)
        tick(OFF_LAW.law_i, OFF_LAW.law_f, state.f, state.i, volts, 0, False, u)
        np.testing.assert_allclose(state.f[:16], daq.cp, rtol=0, atol=1e-12)


def test___auxiliary_channels___report_q_p0_and_zero() -> None:
    rig = _rig()
    daq = SimulatedDaq(rig=rig, seed=0, q_pa=130.0)
    daq.start()
    volts = np.zeros(daq.n_analog)
    assert daq.n_analog == 19
    for k in range(600):
        daq.read_into(volts)
        daq.write(np.full(4, 1 if k > 10 else 0, dtype=np.uint8))
    pitot, p0, temperature = volts[16], volts[17], volts[18]
    assert 40.0 * (pitot - 0.1) == pytest.approx(130.0)
    assert 2.0 * (p0 - 0.05) == pytest.approx(daq.diag[PL.D_P0])
    assert daq.diag[PL.D_P0] < 3.0  # blowing drains the reservoir
    assert temperature == pytest.approx(0.3)


def test___constant_q___comes_from_the_rig() -> None:
    daq = SimulatedDaq(rig=RigConfig(q=QSource(kind="constant", q_pa=120.0)))
    assert daq.q_pa == 120.0
    with pytest.raises(ValueError, match="positive dynamic pressure"):
        SimulatedDaq(q_pa=0.0)


def test___single_input_plant___refuses_unequal_lines() -> None:
    daq = SimulatedDaq(multi_input=False)
    daq.start()
    daq.write(np.ones(4, dtype=np.uint8))
    with pytest.raises(DaqWriteError, match="multi_input=True"):
        daq.write(np.array([1, 0, 0, 0], dtype=np.uint8))
    with pytest.raises(DaqWriteError, match="4 values"):
        daq.write(np.ones(3, dtype=np.uint8))


def test___safe_state_and_close___turn_the_lines_off_and_close_is_idempotent() -> None:
    daq = SimulatedDaq()
    daq.start()
    daq.write(np.ones(4, dtype=np.uint8))
    daq.safe_state()
    assert not daq.latched_lines.any()
    daq.write(np.ones(4, dtype=np.uint8))
    daq.close()
    daq.close()
    assert not daq.latched_lines.any()
    with pytest.raises(DaqReadError):
        daq.read_into(np.zeros(16))


def test___reset___replays_the_same_samples() -> None:
    daq = SimulatedDaq(seed=2)
    daq.start()
    volts = np.zeros(16)
    first = []
    for _ in range(100):
        daq.read_into(volts)
        first.append(volts.copy())
    daq.reset()
    daq.start()
    assert daq.samples_read == 0
    for row in first:
        daq.read_into(volts)
        np.testing.assert_array_equal(volts, row)


@numba.njit(cache=False)
def _fused(plant, law_i, law_f, kf, ki, n):
    u = np.zeros(4, dtype=np.uint8)
    latch = plant.latch
    for k in range(n):
        simulated_read(plant)
        tick(law_i, law_f, kf, ki, plant.volts, k, False, u)
        for e in range(4):
            latch[e] = 1 if k % 6 < 2 else 0


def test___fused_state___runs_the_same_plant_inside_numba() -> None:
    python_side = SimulatedDaq(seed=6)
    python_side.start()
    volts = np.zeros(16)
    for k in range(300):
        python_side.read_into(volts)
        python_side.write(_pattern(k))
    fused = SimulatedDaq(seed=6)
    fused.start()
    out = np.zeros(16)
    state = new_state()
    _fused(fused.fused_state(out), OFF_LAW.law_i, OFF_LAW.law_f, state.f, state.i, 300)
    np.testing.assert_array_equal(out, volts)
    np.testing.assert_array_equal(fused.cp, python_side.cp)


def test___read_into_a_longer_or_strided_buffer___gives_the_same_volts() -> None:
    rig = _rig()
    exact, longer, strided = (SimulatedDaq(rig, seed=8) for _ in range(3))
    n = rig.n_analog
    buffers = (np.zeros(n), np.full(n + 5, 7.0), np.zeros(2 * n)[::2])
    for daq in (exact, longer, strided):
        daq.start()
    for k in range(50):
        for daq, buffer in zip((exact, longer, strided), buffers, strict=True):
            daq.read_into(buffer)
            daq.write(_pattern(k))
        assert buffers[0].tobytes() == buffers[1][:n].tobytes() == buffers[2].tobytes()
    assert (buffers[1][n:] == 7.0).all(), "channels past the rig's are left alone"


def test___fused_state___refuses_a_volts_buffer_of_the_wrong_shape() -> None:
    daq = SimulatedDaq(_rig(), seed=1)
    with pytest.raises(ValueError, match=r"volts buffer is float64\[16\]; give float64\[19\]"):
        daq.fused_state(np.zeros(16))
    with pytest.raises(ValueError, match=r"volts buffer is float32\[19\]"):
        daq.fused_state(np.zeros(19, dtype=np.float32))
    plant = daq.fused_state(np.zeros(19))
    assert plant.latch is daq.latched_lines and plant.cp is daq.cp and plant.diag is daq.diag
