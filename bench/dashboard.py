"""Dashboard latency: time from an evaluation stored to its point on the page, measured in the browser.

Runs a real unpaced loop process, ``lgpc learn`` on it and ``lgpc dashboard --loop``, opens
the page in headless Chromium and, for every law evaluation committed after the page was
ready, takes (when the page drew its point, ``window.lgpc.drawnAt``) minus (when the
campaign committed it, ``committed_utc`` in the store). Baseline in the same run: the same
delay seen by a plain event-stream client (``/api/events`` read from Python), i.e. the
store polling and the server without the browser. Also the loop's status requests per
second while the dashboard watches it (the dashboard's whole load on the loop).

    python bench/dashboard.py [--points 150]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import threading
import time
import urllib.request
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from learner.client import LoopClient
from tests.system.dashboard_helpers import chromium, dashboard, live_campaign, missing_browser


class StreamClock(threading.Thread):
    """Reads ``/api/events`` and notes when each evaluation arrived (ms since the epoch)."""

    def __init__(self, url: str) -> None:
        super().__init__(daemon=True)
        self.url = url
        self.arrived: dict[int, float] = {}
        self.committed: dict[int, float] = {}

    def run(self) -> None:
        with urllib.request.urlopen(self.url, timeout=600) as response:
            name = None
            for raw in response:
                line = raw.decode().rstrip("\n")
                if line.startswith("event: "):
                    name = line[7:]
                elif line.startswith("data: ") and name == "evaluations":
                    now = time.time() * 1e3
                    for row in json.loads(line[6:]):
                        if row["kind"] == "law" and row["j"] is not None:
                            self.arrived[row["idx"]] = now
                            self.committed[row["idx"]] = row["committed_ms"]


def status_requests(endpoint: str) -> int:
    """How many status requests the loop has handled so far."""
    with LoopClient("bench-dashboard", heartbeat=False, timeout_s=10) as client:
        client.connect(endpoint)
        return int(client.status().handle_count_by_type.get("status", 0))


def percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, round(q * (len(ordered) - 1)))]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, default=150, help="live points to time")
    args = parser.parse_args()
    missing = missing_browser()
    if missing is not None:
        print(f"bench/dashboard.py: {missing}", file=sys.stderr)
        return 2
    with tempfile.TemporaryDirectory(prefix="lgpc-bench-dashboard-") as name:
        folder = Path(name)
        with (
            live_campaign(folder, generations=10_000) as campaign,
            dashboard(campaign.store, "--loop", campaign.endpoint, folder=folder) as running,
            chromium() as browser,
        ):
            page = browser.new_page(viewport={"width": 1400, "height": 1300})
            page.goto(running.url)
            page.wait_for_function("window.lgpc.points > 0 && window.lgpc.loopsSeen > 0", timeout=120_000)
            ready_ms = time.time() * 1e3
            stream = StreamClock(running.url + "api/events")
            stream.start()
            requests_before, started = status_requests(campaign.endpoint), time.monotonic()
            target = page.evaluate("window.lgpc.points") + args.points
            page.wait_for_function(f"window.lgpc.points >= {target}", timeout=600_000)
            requests = status_requests(campaign.endpoint) - requests_before - 1
            elapsed_s = time.monotonic() - started
            drawn = {int(k): v for k, v in page.evaluate("window.lgpc.drawnAt").items()}
            draw_ms = page.evaluate("window.lgpc.drawMs")
            page.close()
    live = [idx for idx, at in stream.committed.items() if at > ready_ms + 500 and idx in drawn]
    browser_ms = [drawn[idx] - stream.committed[idx] for idx in live]
    stream_ms = [stream.arrived[idx] - stream.committed[idx] for idx in live]
    if not browser_ms:
        print("bench/dashboard.py: no point was committed while the page watched", file=sys.stderr)
        return 1
    print(f"dashboard_points_timed: {len(browser_ms)}")
    print(f"dashboard_update_ms: {percentile(browser_ms, 0.95):.0f}")
    print(f"dashboard_update_ms_p50: {statistics.median(browser_ms):.0f}")
    print(f"dashboard_update_ms_max: {max(browser_ms):.0f}")
    print(f"event_stream_update_ms (baseline, p95): {percentile(stream_ms, 0.95):.0f}")
    print(f"event_stream_update_ms_p50: {statistics.median(stream_ms):.0f}")
    ratio = percentile(browser_ms, 0.95) / max(1.0, percentile(stream_ms, 0.95))
    print(f"dashboard_over_event_stream_p95: {ratio:.2f}")
    for panel, spent in draw_ms.items():
        if spent:
            print(f"dashboard_draw_{panel}_ms_p50: {statistics.median(spent):.0f}")
    print(f"loop_status_requests_per_s: {requests / elapsed_s:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
