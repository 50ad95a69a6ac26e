"""The daemon on the simulated plant: what reaches the DAQ's lines (guard, NaN hold), J of forcing."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from numpy.typing import NDArray

from hw_drivers.sim_daq import SimulatedDaq
from protocol.law import LawSpec
from protocol.rig import RigConfig
from rt_loop.daemon.states import LoopState
from tests.unit.rt_loop.daemon.daemon_fakes import RIG, evaluate, hello_and_baseline, make_daemon


class SpyDaq(SimulatedDaq):
    """The simulated DAQ, remembering every line state written to it with the loop's state."""

    def __init__(self) -> None:
        super().__init__(RIG, seed=3)
        self.lines: list[tuple[int, ...]] = []
        self.states: list[str] = []
        self.state_of: Callable[[], str] = lambda: "?"

    def write(self, lines: NDArray[np.uint8]) -> None:
        super().write(lines)
        self.lines.append(tuple(int(v) for v in self.latched_lines))
        self.states.append(self.state_of())


def _window_lines(daq: SpyDaq) -> NDArray[np.int64]:
    return np.array([lines for lines, s in zip(daq.lines, daq.states, strict=True) if s == "EVALUATING"])


def _run_lengths(column: NDArray[np.int64]) -> list[int]:
    edges = np.flatnonzero(np.diff(column)) + 1
    bounds = np.concatenate([[0], edges, [len(column)]])
    return list(np.diff(bounds)[1:-1])


@pytest.fixture
def spy(tmp_path: Path) -> tuple[SpyDaq, object]:
    daq = SpyDaq()
    daemon = make_daemon(tmp_path, daq, window_s=0.3, min_baseline_window_s=0.3, fused_sim=False)
    daq.state_of = lambda: daemon.state.value
    hello_and_baseline(daemon, window_s=0.3)
    return daq, daemon


def test___division_by_zero___holds_the_lines_through_nan(spy: tuple[SpyDaq, object]) -> None:
    daq, daemon = spy
    # out = (h7 / h7) h7: h7 where h7 != 0, NaN (0/0) where h7 = 0, which holds the previous request
    law = LawSpec(instructions=[(0, 0, 3, 1), (1, 0, 2, 1)], inputs=["h7"])
    result = evaluate(daemon, law).result  # type: ignore[arg-type]
    assert result.nan_holds == pytest.approx(result.window_samples / 3, abs=1)
    assert result.duty_cycle == [pytest.approx(0.5, abs=0.01)] * 4
    column = _window_lines(daq)[:, 0]
    assert set(_run_lengths(column)) == {3}


def test___guard___keeps_every_line_state_two_samples_at_the_daq(spy: tuple[SpyDaq, object]) -> None:
    daq, daemon = spy
    law = LawSpec(instructions=[(0, 0, 0, 1)], inputs=["h9"])  # ON for one sample in four
    result = evaluate(daemon, law).result  # type: ignore[arg-type]
    assert result.guard_deferrals == pytest.approx(result.window_samples / 4, abs=1)
    lines = _window_lines(daq)
    for edge in range(4):
        assert min(_run_lengths(lines[:, edge])) >= 2
    assert result.duty_cycle[0] == pytest.approx(0.5, abs=0.01)


def test___periodic_forcing_on_the_plant___lowers_j(spy: tuple[SpyDaq, object]) -> None:
    daq, daemon = spy
    law = LawSpec(instructions=[(0, 0, 0, 1)], inputs=["h7"])
    result = evaluate(daemon, law).result  # type: ignore[arg-type]
    assert result.valid and result.j is not None and result.j < 0.9
    assert result.diagnostics["c_mu"] > 0
    assert daemon.state is LoopState.IDLE  # type: ignore[attr-defined]
    assert daq.lines[-1] == (0, 0, 0, 0)


@pytest.mark.parametrize(
    "law",
    [
        LawSpec(instructions=[(0, 0, 0, 1)], inputs=["h7"]),
        LawSpec(
            instructions=[(3, 3, 6, 12), (12, 12, 6, 12), (12, 13, 1, 12)],
            constants=[0.1],
            inputs=[f"s'{i}" for i in range(1, 13)],
        ),
    ],
    ids=["periodic", "feedback"],
)
def test___fused_tick___gives_the_same_results_as_three_calls(tmp_path: Path, law: LawSpec) -> None:
    outcomes = []
    for fused in (True, False):
        daq = SimulatedDaq(RIG, seed=11)
        daemon = make_daemon(
            tmp_path / str(fused), daq, fused_sim=fused, window_s=0.2, min_baseline_window_s=0.2
        )
        assert (daemon.fused is not None) is fused
        hello_and_baseline(daemon, window_s=0.2)
        result = evaluate(daemon, law).result
        outcomes.append(
            (
                result.mean_cp,
                result.mean_cp_per_tap,
                result.duty_cycle,
                result.switch_count,
                result.diagnostics,
                tuple(daq.latched_lines),
            )
        )
    assert outcomes[0] == outcomes[1]


def _rig_with(**fields: object) -> RigConfig:
    return RigConfig.model_validate({**RIG.model_dump(), **fields})


def test___rest___ends_once_the_reservoir_pressure_recovers(tmp_path: Path) -> None:
    rig = _rig_with(
        auxiliary=[
            {
                "name": "p0",
                "physical_channel": "Dev1/ai20",
                "role": "reservoir_pressure",
                "gain_per_v": 1.0,
                "unit": "bar",
            }
        ]
    )
    outcomes = {}
    for threshold in (3.9, 99.0):
        daq = SimulatedDaq(rig, seed=2)
        daemon = make_daemon(
            tmp_path / str(threshold),
            daq,
            rig=rig,
            rest_s=3.0,
            rest_p0_recovered=threshold,
            window_s=0.3,
            min_baseline_window_s=0.3,
        )
        hello_and_baseline(daemon, window_s=0.3)
        evaluate(
            daemon,
            LawSpec(instructions=[(2, 2, 0, 1)], constants=[0.5], inputs=["h1"]),
            eval_id="drain",
            record_trace=True,
        )
        drained = evaluate(daemon, LawSpec(instructions=[(0, 0, 0, 1)], inputs=["h7"]), eval_id="next")
        outcomes[threshold] = drained.result.rest_s
    assert 0.01 < outcomes[3.9] < 1.5
    assert outcomes[99.0] == pytest.approx(3.0, abs=0.01)


def test___pitot_q___calibrates_each_evaluation(tmp_path: Path) -> None:
    rig = _rig_with(
        q={"kind": "pitot", "q_pa": None, "pitot": {"physical_channel": "Dev1/ai16", "gain_pa_per_v": 50.0}}
    )
    daq = SimulatedDaq(rig, seed=4, q_pa=120.0)
    daemon = make_daemon(tmp_path, daq, rig=rig, rest_s=0.5)
    base = hello_and_baseline(daemon)
    result = evaluate(daemon, LawSpec(instructions=[(0, 0, 0, 1)], inputs=["h7"])).result
    assert result.q_pa == pytest.approx(120.0, rel=1e-6)
    assert base.result.mean_cp == pytest.approx(-0.2, abs=0.1)
