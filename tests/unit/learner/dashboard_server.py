"""Serve a dashboard app on a free loopback port in a thread, and a tiny HTTP client for the tests."""

from __future__ import annotations

import json
import threading
import time
import urllib.error
import urllib.request
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

import uvicorn

from learner.dashboard.command import listen


@dataclass
class Answer:
    """One HTTP response."""

    status: int
    headers: dict[str, str]
    body: bytes

    @property
    def text(self) -> str:
        return self.body.decode()

    def json(self) -> Any:
        return json.loads(self.body)


class Client:
    """GET, POST and a server-sent event reader against one base URL (every call has a timeout)."""

    def __init__(self, base: str) -> None:
        self.base = base

    def _open(self, request: urllib.request.Request) -> Answer:
        try:
            with urllib.request.urlopen(request, timeout=30) as response:
                return Answer(
                    response.status, {k.lower(): v for k, v in response.headers.items()}, response.read()
                )
        except urllib.error.HTTPError as error:
            return Answer(error.code, {k.lower(): v for k, v in error.headers.items()}, error.read())

    def get(self, path: str, headers: dict[str, str] | None = None) -> Answer:
        return self._open(urllib.request.Request(self.base + path, headers=headers or {}))

    def post(self, path: str, headers: dict[str, str] | None = None) -> Answer:
        return self._open(
            urllib.request.Request(self.base + path, data=b"", headers=headers or {}, method="POST")
        )

    def events(self, path: str, count: int) -> list[tuple[str, Any]]:
        """The first ``count`` named events of a server-sent event stream."""
        found: list[tuple[str, Any]] = []
        with urllib.request.urlopen(self.base + path, timeout=30) as response:
            name = None
            while len(found) < count:
                line = response.readline().decode().rstrip("\n")
                if line.startswith("event: "):
                    name = line[7:]
                elif line.startswith("data: ") and name is not None:
                    found.append((name, json.loads(line[6:])))
                    name = None
        return found


@contextmanager
def serving(app: Any) -> Iterator[Client]:
    """Run ``app`` with uvicorn on 127.0.0.1:<free port> until the block ends."""
    sock = listen("127.0.0.1", 0)
    server = uvicorn.Server(
        uvicorn.Config(app, log_level="warning", access_log=False, lifespan="on", timeout_graceful_shutdown=1)
    )
    thread = threading.Thread(target=server.run, kwargs={"sockets": [sock]}, daemon=True)
    thread.start()
    deadline = time.monotonic() + 30
    while not server.started:
        if time.monotonic() > deadline or not thread.is_alive():
            raise AssertionError("the dashboard server did not start within 30 s")
        time.sleep(0.01)
    try:
        yield Client(f"http://127.0.0.1:{sock.getsockname()[1]}")
    finally:
        server.should_exit = True
        thread.join(30)
        sock.close()
