"""The dashboard's state: polls the store and the loop watchers, wakes every event stream on a change.

One poller serves all browsers: the store is read once per change (``PRAGMA data_version``),
never once per client, and loops are only asked by their watchers. Each event stream keeps
its own cursor and gets what changed since it last looked.
"""

from __future__ import annotations

import asyncio
import math
from typing import Any

from learner.dashboard.campaign import CampaignReader
from learner.dashboard.loops import LoopWatcher
from learner.dashboard.views import current_evaluation, lateness_histogram

STORE_POLL_S = 0.1
"""Interval between two looks at the store (a change reaches the page within about this plus a frame)."""


def clean(value: Any) -> Any:
    """JSON-safe copy: non-finite floats become None (JSON has no NaN)."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: clean(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [clean(v) for v in value]
    return value


class Cursor:
    """What one event stream has already sent."""

    def __init__(self) -> None:
        self.evaluations = 0
        self.versions: dict[str, int] = {}


class Hub:
    """Latest campaign summary, evaluations, current evaluation and loop views, with change versions."""

    def __init__(
        self, reader: CampaignReader, watchers: list[LoopWatcher], store_poll_s: float = STORE_POLL_S
    ) -> None:
        self.reader = reader
        self.watchers = watchers
        self.store_poll_s = store_poll_s
        self.evaluations: list[dict[str, Any]] = []
        self.summary: dict[str, Any] = {}
        self.current: dict[str, Any] | None = None
        self.lateness: dict[str, dict[str, Any] | None] = {w.endpoint: None for w in watchers}
        self.versions = {"campaign": 0, "current": 0, "loops": 0}
        self._watcher_versions = [-1] * len(watchers)
        self._changed: asyncio.Event | None = None
        self.closing = False
        """Set when the server stops: every event stream then ends."""

    def refresh_store(self) -> bool:
        """Read what the store committed since the last call; True if anything changed."""
        if not self.reader.changed():
            return False
        last = self.evaluations[-1]["idx"] if self.evaluations else -1
        new = self.reader.evaluations_after(last)
        self.evaluations.extend(clean(new))
        summary = clean(self.reader.summary())
        if summary != self.summary:
            self.summary = summary
            self.versions["campaign"] += 1
        if any(row["kind"] == "law" for row in new) or (self.current is None and new):
            self.current = clean(current_evaluation(self.reader))
            self.versions["current"] += 1
            for watcher in self.watchers:
                self.lateness[watcher.endpoint] = clean(lateness_histogram(self.reader, watcher.endpoint))
            self.versions["loops"] += 1
        return True

    def refresh_loops(self) -> bool:
        """True when a watcher heard something new since the last call."""
        versions = [w.version for w in self.watchers]
        if versions == self._watcher_versions:
            return False
        self._watcher_versions = versions
        self.versions["loops"] += 1
        return True

    def loops(self) -> list[dict[str, Any]]:
        """Every watched loop's latest status with its last window's lateness histogram."""
        return [clean(w.view() | {"lateness": self.lateness.get(w.endpoint)}) for w in self.watchers]

    def delta(self, cursor: Cursor) -> list[tuple[str, Any]]:
        """The events a stream at ``cursor`` has not seen yet; advances the cursor."""
        events: list[tuple[str, Any]] = []
        if cursor.evaluations < len(self.evaluations):
            events.append(("evaluations", self.evaluations[cursor.evaluations :]))
            cursor.evaluations = len(self.evaluations)
        for name, build in (
            ("campaign", lambda: self.summary),
            ("current", lambda: self.current),
            ("loops", self.loops),
        ):
            if cursor.versions.get(name) != self.versions[name]:
                cursor.versions[name] = self.versions[name]
                events.append((name, build()))
        return events

    def changed_event(self) -> asyncio.Event:
        """An event set at the next change (take it before reading ``delta``, so none is missed)."""
        if self._changed is None:
            self._changed = asyncio.Event()
        return self._changed

    def _notify(self) -> None:
        event = self.changed_event()
        self._changed = asyncio.Event()
        event.set()

    async def run(self) -> None:
        """Poll forever (cancelled at shutdown)."""
        while True:
            store_changed = await asyncio.to_thread(self.refresh_store)
            if self.refresh_loops() or store_changed:
                self._notify()
            await asyncio.sleep(self.store_poll_s)
