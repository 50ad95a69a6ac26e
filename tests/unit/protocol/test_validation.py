"""The shared one-line formatter of pydantic errors, and the loop's configuration errors through it."""

from __future__ import annotations

from pathlib import Path

import pytest
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from protocol.validation import format_validation_error
from rt_loop.daemon.main import EXIT_CONFIG, main


class _Inner(BaseModel):
    model_config = ConfigDict(extra="forbid")
    tau_c_s: float = Field(1.0, gt=0)


class _Outer(BaseModel):
    model_config = ConfigDict(extra="forbid")
    plant: _Inner = Field(default_factory=_Inner)
    name: str = "x"


def _error(data: dict[str, object]) -> ValidationError:
    with pytest.raises(ValidationError) as caught:
        _Outer.model_validate(data)
    return caught.value


def test___problems___one_line_with_keys_values_and_suggestions() -> None:
    exc = _error({"plant": {"tau_c_s": -1, "tau_c": 2}, "nmae": "y"})
    line = format_validation_error(
        exc, known=["name", "plant"], aliases={"tau_c": "tau_c_s"}, unknown_hint="see X"
    )
    assert "\n" not in line and "http" not in line
    assert "plant.tau_c_s: Input should be greater than 0 (got -1)" in line
    assert (
        "plant.tau_c: unknown key; did you mean tau_c_s (the model's tau_c)? check the spelling (see X)"
        in line
    )
    assert "nmae: unknown key; did you mean name?" in line


def test___prefix_and_separator___name_the_option() -> None:
    exc = _error({"name": 3})
    assert format_validation_error(exc, "--set", " ") == "--set name: Input should be a valid string (got 3)"


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (
            ["loop", "--set", "no_such_key=1", "--print-config"],
            "loop configuration: loop.no_such_key: unknown key",
        ),
        (
            ["loop", "--set", "rest_s=-1", "--print-config"],
            "loop.rest_s: Input should be greater than or equal to 0",
        ),
        (
            ["loop", "--config", "/nonexistent/lgpc.toml", "--print-config"],
            "configuration file /nonexistent/lgpc.toml does not exist",
        ),
    ],
)
def test___loop_configuration_errors___are_one_line(
    argv: list[str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(argv) == EXIT_CONFIG
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1 and "pydantic" not in err


def test___bad_rig_file___one_line_naming_the_key(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rig = tmp_path / "rig.toml"
    rig.write_text("name = 3\n")
    assert main(["valves-off", "--rig", str(rig), "--daq", "sim"]) == EXIT_CONFIG
    err = capsys.readouterr().err
    assert (
        "rig file: name: Input should be a valid string (got 3)" in err and len(err.strip().splitlines()) == 1
    )
