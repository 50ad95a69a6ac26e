"""Watch loops with read-only ``status`` requests (no lease), a few times per second at most.

Each watcher owns one ``LoopClient`` (a DEALER socket, no heartbeat thread) on its own
thread and keeps the latest reply. ``status`` needs no lease, so watching never disturbs
the learner that holds it; the poll interval is bounded below so the dashboard adds at
most a few requests per second to a loop.
"""

from __future__ import annotations

import threading
import time
from typing import Any

from learner.client import LoopClient, LoopClientError, LoopTimeoutError
from learner.errors import LearnerError

MIN_POLL_S = 0.25
"""Shortest interval between two status requests to one loop (at most 4 per second)."""


class LoopUnreachableError(LearnerError):
    """A loop named with --loop did not answer a status request."""


def probe(endpoint: str, timeout_s: float) -> None:
    """One status request to ``endpoint``; a clear LoopUnreachableError when it does not answer."""
    client = LoopClient("lgpc-dashboard", timeout_s=timeout_s, heartbeat=False)
    try:
        client.connect(endpoint)
        client.status()
    except LoopTimeoutError:
        raise LoopUnreachableError(
            f"loop {endpoint} did not answer a status request within {timeout_s:g} s; "
            "is `lgpc loop` running there (or give a longer --loop-timeout)?"
        ) from None
    except (LoopClientError, OSError, ValueError) as exc:
        raise LoopUnreachableError(f"loop {endpoint}: {exc}") from None
    finally:
        client.close()


class LoopWatcher(threading.Thread):
    """Polls one loop's ``status`` every ``poll_s`` seconds and keeps the latest answer."""

    def __init__(self, endpoint: str, poll_s: float = 0.5, timeout_s: float = 2.0) -> None:
        super().__init__(name=f"lgpc-dashboard-{endpoint}", daemon=True)
        self.endpoint = endpoint
        self.poll_s = max(MIN_POLL_S, poll_s)
        self.timeout_s = timeout_s
        self.requests = 0
        self._stop_event = threading.Event()
        self._lock = threading.Lock()
        self._view: dict[str, Any] = {"endpoint": endpoint, "answering": None, "status": None, "error": None}
        self.version = 0

    def view(self) -> dict[str, Any]:
        """The latest status (JSON data) or why there is none, with when it was heard."""
        with self._lock:
            return dict(self._view)

    def run(self) -> None:
        client = LoopClient("lgpc-dashboard", timeout_s=self.timeout_s, heartbeat=False)
        client.connect(self.endpoint)
        try:
            while not self._stop_event.is_set():
                started = time.monotonic()
                self._poll(client)
                self._stop_event.wait(max(0.0, self.poll_s - (time.monotonic() - started)))
        finally:
            client.close()

    def _poll(self, client: LoopClient) -> None:
        self.requests += 1
        try:
            status = client.status()
        except LoopClientError as exc:
            self._set({"answering": False, "error": str(exc)})
            return
        self._set(
            {
                "answering": True,
                "status": status.model_dump(mode="json"),
                "error": None,
                "heard_ms": time.time() * 1e3,
            }
        )

    def _set(self, update: dict[str, Any]) -> None:
        with self._lock:
            self._view.update(update)
            self.version += 1

    def stop(self) -> None:
        """Ask the thread to finish (it closes its socket)."""
        self._stop_event.set()
