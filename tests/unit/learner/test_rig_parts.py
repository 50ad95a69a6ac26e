"""The pieces behind ``lgpc rig``: zeros, tap health, replay files, laws from arguments."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from learner.errors import ConfigError
from learner.rig.laws import law_from_argument, law_from_text
from learner.rig.replay_file import read_commands
from learner.rig.taps import Thresholds, tap_health
from learner.rig.zeros import new_zeros, write_zeros
from protocol.rig import RigConfig

SENSORS = "".join(
    f'[[sensors]]\nphysical_channel = "Dev1/ai{i}"\ngain_pa_per_v = {50.0 + i}\n'
    + ("wind_off_zero_v = 0.01\n" if i % 2 else "")
    + "\n"
    for i in range(16)
)


@settings(max_examples=30, deadline=None)
@given(
    q=st.floats(5.0, 2000.0),
    reference=st.sampled_from(["ambient", "absolute"]),
    volts=st.lists(st.floats(-5.0, 5.0), min_size=16, max_size=16),
)
def test___new_zeros___make_the_wind_off_volts_read_cp_zero(
    q: float, reference: str, volts: list[float]
) -> None:
    rig = RigConfig.model_validate({**tomllib.loads(SENSORS), "sensor_reference": reference})
    scale, bias = rig.cp_calibration(q)
    cp = [a * v + b for a, v, b in zip(scale, volts, bias, strict=True)]
    zeros = new_zeros(rig, cp, q)
    zeroed = rig.model_copy(
        update={
            "sensors": [
                s.model_copy(update={"wind_off_zero_v": z}) for s, z in zip(rig.sensors, zeros, strict=True)
            ]
        }
    )
    scale, bias = zeroed.cp_calibration(q)
    assert [a * v + b for a, v, b in zip(scale, volts, bias, strict=True)] == pytest.approx(
        [0.0] * 16, abs=1e-9
    )


def test___write_zeros___replaces_or_adds_the_key_keeps_comments_and_backs_up(tmp_path: Path) -> None:
    path = tmp_path / "rig.toml"
    original = "# my rig\nname = 'r'\n\n" + SENSORS + "[q]\nkind = 'constant'\nq_pa = 100.0\n"
    path.write_text(original)
    zeros = [0.001 * i for i in range(16)]
    backup = write_zeros(path, zeros)
    assert backup.read_text() == original
    text = path.read_text()
    assert text.startswith("# my rig\n") and text.count("wind_off_zero_v") == 16
    rig = RigConfig.model_validate(tomllib.loads(text))
    assert [s.wind_off_zero_v for s in rig.sensors] == zeros and rig.q.q_pa == 100.0


def test___write_zeros___inline_sensors_are_refused_and_the_file_is_untouched(tmp_path: Path) -> None:
    path = tmp_path / "rig.toml"
    inline = ", ".join(f'{{physical_channel = "Dev1/ai{i}", gain_pa_per_v = 1.0}}' for i in range(16))
    path.write_text(f"sensors = [{inline}]\n")
    before = path.read_text()
    with pytest.raises(ConfigError, match=r"has 0 \[\[sensors\]\] tables"):
        write_zeros(path, [0.0] * 16)
    assert path.read_text() == before and not list(tmp_path.glob("*.bak"))


def test___tap_health___flags_dead_noisy_nan_and_saturated_taps() -> None:
    rng = np.random.default_rng(1)
    cp = -0.2 + 0.02 * rng.standard_normal((4, 1000))
    cp[0] = -0.2  # dead
    cp[1] += 0.5 * rng.standard_normal(1000)  # noisy
    cp[2, :5] = np.nan
    cp[3, :3] = 1.0  # at the top of its range
    limits = [(-5.0, 5.0), (-5.0, 5.0), (-5.0, 5.0), (-5.0, 0.9)]
    health = tap_health(cp, Thresholds(), limits)
    assert [h.flags for h in health] == [["dead"], ["noisy"], ["nan"], ["saturated"]]
    assert health[2].nan_count == 5 and health[3].saturated_count == 3
    assert np.isfinite(health[2].mean) and health[0].tap == 1


def test___tap_health___all_nan_tap_is_dead() -> None:
    (tap,) = tap_health(np.full((1, 10), np.nan), Thresholds())
    assert "dead" in tap.flags and "nan" in tap.flags and tap.nan_count == 10


def test___replay_file___single_column_drives_all_lines_and_npy_reads(tmp_path: Path) -> None:
    csv = tmp_path / "c.csv"
    csv.write_text("# one column\nb\n1\n0\n1\n")
    assert read_commands(csv).tolist() == [[1] * 4, [0] * 4, [1] * 4]
    npy = tmp_path / "c.npy"
    np.save(npy, np.array([[1, 0, 0, 1]], dtype=np.int64))
    assert read_commands(npy).dtype == np.uint8


@pytest.mark.parametrize(
    ("name", "content", "message"),
    [
        ("missing.csv", None, "does not exist"),
        ("e.csv", "", "shape (0,"),
        ("t.csv", "1,0,0,0\n1,0,x,0\n", "cannot read it"),
        ("h.csv", "1,0,0,0\n0.5,0,0,0\n", "row 2 column 1 is 0.5"),
    ],
)
def test___bad_replay_file___clear_error(
    tmp_path: Path, name: str, content: str | None, message: str
) -> None:
    path = tmp_path / name
    if content is not None:
        path.write_text(content)
    with pytest.raises(ConfigError, match=message.replace("(", r"\(")):
        read_commands(path)


def test___law_from_text___reads_its_inputs_and_literals() -> None:
    law = law_from_text("H(h5/h8 - 0.622)")
    assert law.inputs == ["h5", "h8"] and law.constants == [0.622] and law.n_outputs == 1
    four = law_from_text("b1 = h1; b2 = h2; b3 = -h1; b4 = h2 - h1")
    assert four.n_outputs == 4


def test___law_file_and_pick___errors_name_what_to_change(tmp_path: Path) -> None:
    path = tmp_path / "laws.json"
    law = law_from_text("H(h7)")
    path.write_text(
        json.dumps({"laws": [{"law_hash": "abc1", "law": law.model_dump(mode="json"), "mean_j": None}]})
    )
    with pytest.raises(ConfigError, match="no law has a J yet"):
        law_from_argument(str(path))
    assert law_from_argument(str(path), "0")[0] == law
    assert law_from_argument(str(path), "abc")[0] == law
    with pytest.raises(ConfigError, match="has 1 laws"):
        law_from_argument(str(path), "3")
    with pytest.raises(ConfigError, match="no law of"):
        law_from_argument(str(path), "zzz")
    with pytest.raises(ConfigError, match="--pick selects an entry"):
        law_from_argument("H(h7)", "0")
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"instructions": [[0, 0, 99, 1]], "inputs": ["h7"]}))
    with pytest.raises(ConfigError, match="not a valid law"):
        law_from_argument(str(bad))


def test___status_lines___show_the_baseline_age_and_the_last_window() -> None:
    from learner.rig.view import status_lines, status_table
    from protocol.messages import Status
    from protocol.results import TimingStats

    timing = TimingStats(clock="software", ticks=600, lateness_p999_us=42.0, missed_deadlines=3)
    status = Status(
        state="IDLE",
        baseline_id="b1",
        baseline_age_s=754.0,
        last_window_timing=timing,
        last_window_eval_id="e7",
    )
    lines = status_lines(status, "tcp://x:1")
    assert "baseline: b1, 13 min old" in lines
    assert any(
        line.startswith("last window (e7): 600 ticks (software clock)") and "missed 3" in line
        for line in lines
    )
    empty = status_lines(Status(state="IDLE"), "tcp://x:1")
    assert "last window: no ticks yet" in empty and any(line.startswith("baseline: none") for line in empty)
    rows = status_table(status, "tcp://x:1").columns[1]._cells
    assert "b1, 13 min old" in rows and any("600 ticks" in cell for cell in rows)
