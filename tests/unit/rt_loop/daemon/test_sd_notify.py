"""sd_notify against a real AF_UNIX datagram socket: path and abstract addresses, bad input."""

from __future__ import annotations

import os
import socket
import tempfile
from collections.abc import Iterator
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rt_loop.daemon import sd_notify


@pytest.fixture
def receiver(tmp_path: Path) -> Iterator[tuple[socket.socket, str]]:
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    path = str(tmp_path / "notify")
    sock.bind(path)
    sock.settimeout(5.0)
    yield sock, path
    sock.close()


def test___path_socket___each_message_arrives(
    receiver: tuple[socket.socket, str], monkeypatch: pytest.MonkeyPatch
) -> None:
    sock, path = receiver
    monkeypatch.setenv("NOTIFY_SOCKET", path)
    assert sd_notify.ready("DAQ open, socket bound")
    assert sock.recv(4096) == b"READY=1\nSTATUS=DAQ open, socket bound"
    assert sd_notify.watchdog_ping()
    assert sock.recv(4096) == b"WATCHDOG=1"
    assert sd_notify.status("evaluating law 3f2a")
    assert sock.recv(4096) == b"STATUS=evaluating law 3f2a"
    assert sd_notify.stopping()
    assert sock.recv(4096) == b"STOPPING=1"
    assert sd_notify.ready()
    assert sock.recv(4096) == b"READY=1"


def test___abstract_address___at_sign_becomes_leading_nul(monkeypatch: pytest.MonkeyPatch) -> None:
    name = f"lgpc-test-notify-{os.getpid()}-{id(monkeypatch)}"
    with socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM) as sock:
        sock.bind("\0" + name)
        sock.settimeout(5.0)
        monkeypatch.setenv("NOTIFY_SOCKET", "@" + name)
        assert sd_notify.notify("READY=1")
        assert sock.recv(4096) == b"READY=1"


def test___explicit_environ___used_instead_of_process_environment(
    receiver: tuple[socket.socket, str], monkeypatch: pytest.MonkeyPatch
) -> None:
    sock, path = receiver
    monkeypatch.delenv("NOTIFY_SOCKET", raising=False)
    assert sd_notify.notify("WATCHDOG=1", {"NOTIFY_SOCKET": path})
    assert sock.recv(4096) == b"WATCHDOG=1"


def test___no_notify_socket___no_op_returns_false(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("NOTIFY_SOCKET", raising=False)
    assert sd_notify.notify("READY=1") is False
    assert sd_notify.ready() is False
    assert sd_notify.watchdog_ping() is False
    assert sd_notify.notify("READY=1", {"NOTIFY_SOCKET": ""}) is False


@pytest.mark.parametrize(
    "address",
    [
        "/nonexistent-dir/notify",
        "@lgpc-nobody-listens-here",
        "@" + "x" * 200,
        "/" + "y" * 200,
        "relative\0nul",
        "vsock:2:1234",
    ],
)
def test___bad_address___returns_false_never_raises(address: str, tmp_path: Path) -> None:
    assert sd_notify.notify("READY=1", {"NOTIFY_SOCKET": address}) is False


def test___stream_socket_or_plain_file___returns_false(tmp_path: Path) -> None:
    plain = tmp_path / "file"
    plain.write_text("not a socket")
    assert sd_notify.notify("READY=1", {"NOTIFY_SOCKET": str(plain)}) is False
    with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as stream:
        stream.bind(str(tmp_path / "stream"))
        stream.listen(1)
        assert sd_notify.notify("READY=1", {"NOTIFY_SOCKET": str(tmp_path / "stream")}) is False


@settings(max_examples=200, deadline=None)
@given(address=st.text(max_size=120))
def test___any_unreachable_address___false_never_raises(address: str) -> None:
    assert sd_notify.notify("READY=1", {"NOTIFY_SOCKET": "/nonexistent-dir/" + address}) is False


@settings(max_examples=100, deadline=None)
@given(state=st.text(max_size=64))
def test___any_state___sent_as_utf8_or_false_never_raises(state: str) -> None:
    with tempfile.TemporaryDirectory() as directory:
        path = os.path.join(directory, "notify")
        with socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM) as sock:
            sock.bind(path)
            sock.settimeout(5.0)
            try:
                expected = state.encode()
            except UnicodeEncodeError:
                assert sd_notify.notify(state, {"NOTIFY_SOCKET": path}) is False
                return
            assert sd_notify.notify(state, {"NOTIFY_SOCKET": path}) is True
            assert sock.recv(4096) == expected


def test___watchdog_interval___from_watchdog_usec_for_this_pid() -> None:
    pid = str(os.getpid())
    assert sd_notify.watchdog_interval_s({"WATCHDOG_USEC": "2000000"}) == 2.0
    assert sd_notify.watchdog_interval_s({"WATCHDOG_USEC": "500000", "WATCHDOG_PID": pid}) == 0.5
    assert sd_notify.watchdog_interval_s({"WATCHDOG_USEC": "500000", "WATCHDOG_PID": "1"}) is None
    assert sd_notify.watchdog_interval_s({}) is None
    assert sd_notify.watchdog_interval_s({"WATCHDOG_USEC": "0"}) is None
    assert sd_notify.watchdog_interval_s({"WATCHDOG_USEC": "soon"}) is None
    assert sd_notify.watchdog_interval_s({"WATCHDOG_USEC": "1000", "WATCHDOG_PID": "me"}) is None
