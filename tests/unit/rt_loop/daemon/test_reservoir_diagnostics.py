"""``diagnostics["reservoir_pressure_open_pa"]``: mean P0 over the window samples with a valve ON."""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import pytest

from hw_drivers.sim_daq import SimulatedDaq
from protocol.law import LawSpec
from protocol.rig import RigConfig
from rt_loop.daemon.collector import JobSamples
from rt_loop.daemon.reservoir import open_reservoir_pressure
from tests.unit.rt_loop.daemon.daemon_fakes import RIG, evaluate, hello_and_baseline, make_daemon

HALF_ON = LawSpec(instructions=[(0, 0, 0, 1)], inputs=["h1"])
"""H(2 h1): ON half of each 10 Hz period, so the window has ON and OFF samples."""


def _rig(unit: str = "bar", pitot: bool = False) -> RigConfig:
    fields: dict[str, object] = {
        "auxiliary": [
            {"name": "t", "physical_channel": "Dev1/ai21", "role": "temperature"},
            {"name": "p0", "physical_channel": "Dev1/ai20", "role": "reservoir_pressure", "unit": unit},
        ]
    }
    if pitot:
        fields["q"] = {
            "kind": "pitot",
            "q_pa": None,
            "pitot": {"physical_channel": "Dev1/ai16", "gain_pa_per_v": 50.0},
        }
    return RigConfig.model_validate({**RIG.model_dump(), **fields})


@pytest.mark.parametrize("pitot", [False, True])
def test___law_window___mean_p0_of_the_on_samples_in_pa(tmp_path: Path, pitot: bool) -> None:
    rig = _rig(pitot=pitot)
    daq = SimulatedDaq(rig, seed=5, q_pa=120.0) if pitot else SimulatedDaq(rig, seed=5)
    daemon = make_daemon(tmp_path, daq, rig=rig, window_s=0.3, min_baseline_window_s=0.3, fused_sim=False)
    try:
        base = hello_and_baseline(daemon, window_s=0.3)
        assert "reservoir_pressure_open_pa" not in base.result.diagnostics, "valves OFF: no open samples"
        law = evaluate(daemon, HALF_ON, record_trace=True).result
        assert law.trace_ref is not None
        with h5py.File(law.trace_ref) as trace:
            start = int(trace.attrs["window_start"])
            aux = np.asarray(trace["aux"][:, start:], dtype=np.float64)
            commands = np.asarray(trace["commands"][:, start:])
            names = list(trace["aux"].attrs["names"])
        p0_bar = aux[names.index("p0")]
        is_open = commands.any(axis=0)
        assert 0 < is_open.sum() < is_open.size
        expected = float(p0_bar[is_open].mean()) * 1e5
        assert float(p0_bar[is_open].mean()) != pytest.approx(float(p0_bar.mean()), rel=1e-6)
        assert law.diagnostics["reservoir_pressure_open_pa"] == pytest.approx(expected, rel=1e-5)
    finally:
        daemon.shutdown()


def _samples(open_rows: int, sums: list[float]) -> JobSamples:
    samples = JobSamples(job=None, trace=None, unforced=None)  # type: ignore[arg-type]
    samples.open_rows = open_rows
    samples.aux_open_sum_v = np.array(sums)
    return samples


def test___units___converted_to_pa_or_left_out() -> None:
    assert open_reservoir_pressure(_rig("kPa"), _samples(4, [0.0, 2.0])) == {
        "reservoir_pressure_open_pa": 500.0
    }
    assert open_reservoir_pressure(_rig("V"), _samples(4, [0.0, 2.0])) == {}
    assert open_reservoir_pressure(_rig("bar"), _samples(0, [0.0, 0.0])) == {}
    assert open_reservoir_pressure(RIG, _samples(4, [2.0])) == {}
