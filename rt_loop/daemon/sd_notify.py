"""sd_notify(3): READY, STOPPING, WATCHDOG to systemd; a no-op outside it, and never raises."""

from __future__ import annotations

import os
import socket
from collections.abc import Mapping


def notify(state: str, environ: Mapping[str, str] | None = None) -> bool:
    """Send ``state`` (e.g. ``"READY=1"``) to ``$NOTIFY_SOCKET``; False if unset or it failed."""
    address = (os.environ if environ is None else environ).get("NOTIFY_SOCKET", "")
    if not address:
        return False
    if address.startswith("@"):
        address = "\0" + address[1:]
    try:
        with socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM | socket.SOCK_CLOEXEC) as sock:
            sock.connect(address)
            sock.sendall(state.encode())
    except (OSError, ValueError):
        return False
    return True


def ready(status: str = "") -> bool:
    """READY=1: the DAQ is open and the sockets are bound (optionally with a STATUS line)."""
    return notify("READY=1" + (f"\nSTATUS={status}" if status else ""))


def stopping() -> bool:
    """STOPPING=1: shutdown has begun."""
    return notify("STOPPING=1")


def watchdog_ping() -> bool:
    """WATCHDOG=1: send only while the loop meets its deadlines."""
    return notify("WATCHDOG=1")


def status(text: str) -> bool:
    """STATUS=...: one line shown by ``systemctl status``."""
    return notify(f"STATUS={text}")


def watchdog_interval_s(environ: Mapping[str, str] | None = None) -> float | None:
    """systemd's WatchdogSec for this process (ping at least twice per interval), else None."""
    env = os.environ if environ is None else environ
    pid = env.get("WATCHDOG_PID")
    try:
        usec = int(env.get("WATCHDOG_USEC", ""))
        if pid is not None and int(pid) != os.getpid():
            return None
    except ValueError:
        return None
    return usec / 1e6 if usec > 0 else None
