"""RigConfig: validated with precise errors; the calibration maps volts to Cp and back."""

from __future__ import annotations

from pathlib import Path

import pytest
from pydantic import ValidationError

from protocol.rig import RigConfig


def test___default_rig___round_trips_cp_through_volts() -> None:
    rig = RigConfig()
    scale, bias = rig.cp_calibration(137.8)
    volts = rig.volts_for_cp(-0.2, 3, 137.8)
    assert scale[3] * volts + bias[3] == pytest.approx(-0.2)
    assert len(rig.calibration_hash()) == 16


@pytest.mark.parametrize(
    ("data", "fragment"),
    [
        ({"sensors": [{"physical_channel": "Dev1/ai0", "gain_pa_per_v": 100}]}, "1 sensors configured"),
        ({"valve_lines": ["a", "b", "c"]}, "3 valve lines configured"),
        ({"valve_lines": ["a", "a", "c", "d"]}, "repeats a line"),
        ({"q": {"kind": "pitot"}}, "needs a q.pitot channel"),
        ({"q": {"kind": "constant", "q_pa": -3}}, "greater than 0"),
        ({"q": {"kind": "constant", "q_pa": 100, "typo": 1}}, "Extra inputs are not permitted"),
        ({"p_a_pa": float("nan")}, "finite number"),
        ({"n_valvs": 4}, "Extra inputs are not permitted"),
        ({"auxiliary": [{"name": "p0", "physical_channel": "Dev1/ai0"}]}, "physical channels used twice"),
    ],
)
def test___bad_rig___rejected_with_message(data: dict[str, object], fragment: str) -> None:
    with pytest.raises(ValidationError) as caught:
        RigConfig.model_validate(data)
    assert fragment in str(caught.value)


def test___zero_gain_and_unknown_sensor_key___name_the_field() -> None:
    sensors = [{"physical_channel": f"Dev1/ai{i}", "gain_pa_per_v": 100} for i in range(16)]
    sensors[5] = {"physical_channel": "Dev1/ai5", "gain_pa_per_v": 0}
    with pytest.raises(ValidationError) as caught:
        RigConfig.model_validate({"sensors": sensors})
    assert "sensors.5.gain_pa_per_v" in str(caught.value)
    sensors[5] = {"physical_channel": "Dev1/ai5", "gain_pa_per_v": 100, "gain": 3}
    with pytest.raises(ValidationError, match=r"sensors\.5\.gain"):
        RigConfig.model_validate({"sensors": sensors})


def test___rig_from_toml___loads_and_reports_errors(tmp_path: Path) -> None:
    good = tmp_path / "rig.toml"
    good.write_text('name = "tunnel-2"\n[q]\nkind = "constant"\nq_pa = 140.0\n')
    assert RigConfig.from_toml(good).q.q_pa == 140.0
    bad = tmp_path / "bad.toml"
    bad.write_text("[q]\nqq = 1\n")
    with pytest.raises(ValidationError, match=r"q\.qq"):
        RigConfig.from_toml(bad)


def test___nonpositive_q___cp_calibration_refuses() -> None:
    with pytest.raises(ValueError, match="positive number"):
        RigConfig().cp_calibration(0.0)
