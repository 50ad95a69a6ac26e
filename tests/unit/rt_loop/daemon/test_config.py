"""LoopConfig: defaults, limits, unknown keys, and flags > environment > TOML."""

from __future__ import annotations

from pathlib import Path

import pytest
from pydantic import ValidationError

from rt_loop.daemon.config import LoopConfig, endpoint_is_loopback, load_loop_config


def test___defaults___are_the_architecture_s() -> None:
    config = LoopConfig()
    assert config.endpoint == "tcp://127.0.0.1:5560"
    assert config.settle_s == 0.5 and config.window_s == 10.0 and config.min_baseline_window_s == 10.0
    assert config.queue_depth >= 2 and config.feedback_sensors == list(range(1, 13))
    assert config.effective_rest_s == 1.0
    assert LoopConfig(daq="nidaqmx").effective_rest_s == 6.0
    assert "~" not in str(config.spool_dir)


def test___unknown_key___is_an_error_naming_it() -> None:
    with pytest.raises(ValidationError, match="queue_dept"):
        LoopConfig(queue_dept=3)  # type: ignore[call-arg]


@pytest.mark.parametrize(
    ("fields", "fragment"),
    [
        ({"queue_depth": 1}, "greater than or equal to 2"),
        ({"feedback_sensors": [0, 17]}, "are not taps"),
        ({"endpoint": "tcp://0.0.0.0:5560"}, "needs CURVE"),
        ({"paced": False, "daq": "nidaqmx"}, "needs daq = 'sim'"),
        ({"window_s": 700.0}, "exceeds max_window_s"),
        ({"rest_s": -1.0}, "greater than or equal to 0"),
    ],
)
def test___bad_values___are_refused_with_a_reason(fields: dict[str, object], fragment: str) -> None:
    with pytest.raises(ValidationError, match=fragment):
        LoopConfig(**fields)


def test___curve_key___allows_a_non_loopback_bind(tmp_path: Path) -> None:
    config = LoopConfig(endpoint="tcp://0.0.0.0:5560", curve_secret_key_file=tmp_path / "server.key_secret")
    assert config.endpoint.startswith("tcp://0.0.0.0")


def test___allow_list___needs_the_loop_key_and_at_least_one_client_key(tmp_path: Path) -> None:
    secret = tmp_path / "server.key_secret"
    clients = tmp_path / "clients"
    clients.mkdir()
    with pytest.raises(ValidationError, match=r"holds no NAME\.key certificate"):
        LoopConfig(curve_secret_key_file=secret, curve_allowed_clients_dir=clients)
    (clients / "learner.key_secret").write_text("a secret file is not an allowed client\n")
    with pytest.raises(ValidationError, match=r"holds no NAME\.key certificate"):
        LoopConfig(curve_secret_key_file=secret, curve_allowed_clients_dir=clients)
    (clients / "learner.key").write_text("public\n")
    config = LoopConfig(curve_secret_key_file=secret, curve_allowed_clients_dir=clients)
    assert config.curve_allowed_clients_dir == clients
    with pytest.raises(ValidationError, match="needs curve_secret_key_file"):
        LoopConfig(curve_allowed_clients_dir=clients)
    with pytest.raises(ValidationError, match="is not a directory"):
        LoopConfig(curve_secret_key_file=secret, curve_allowed_clients_dir=tmp_path / "missing")


@pytest.mark.parametrize(
    ("endpoint", "loopback"),
    [
        ("tcp://127.0.0.1:5560", True),
        ("tcp://127.0.0.1:*", True),
        ("tcp://localhost:1", True),
        ("tcp://[::1]:5", True),
        ("ipc:///tmp/x", True),
        ("tcp://10.0.0.2:5", False),
        ("tcp://*:5", False),
        ("udp://127.0.0.1:5", False),
    ],
)
def test___endpoint_is_loopback(endpoint: str, loopback: bool) -> None:
    assert endpoint_is_loopback(endpoint) is loopback


def test___flags_beat_environment_beat_toml(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    toml = tmp_path / "lgpc.toml"
    toml.write_text("[loop]\nrest_s = 3.0\nwindow_s = 4.0\nsettle_s = 0.25\n[learner]\npopulation = 9\n")
    monkeypatch.setenv("LGPC_LOOP__WINDOW_S", "5.0")
    monkeypatch.setenv("LGPC_LOOP__REST_S", "2.0")
    config = load_loop_config(toml, {"rest_s": 1.5})
    assert (config.rest_s, config.window_s, config.settle_s) == (1.5, 5.0, 0.25)


def test___typo_in_the_toml_loop_table___is_an_error(tmp_path: Path) -> None:
    toml = tmp_path / "lgpc.toml"
    toml.write_text("[loop]\nwindow_secs = 4.0\n")
    with pytest.raises(ValidationError, match="window_secs"):
        load_loop_config(toml)


def test___missing_config_file___says_so(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="does not exist"):
        load_loop_config(tmp_path / "nope.toml")
