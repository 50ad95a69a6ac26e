"""Helpers of the dashboard's browser tests and bench/dashboard.py: headless Chromium, a dashboard
process, and a live campaign (a real unpaced loop process plus ``lgpc learn``)."""

from __future__ import annotations

import os
import select
import signal
import subprocess
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from tests.system.campaign_helpers import count_evaluations, lgpc_command
from tests.system.loop_process import loop_process

CHROMIUM = Path(os.environ.get("LGPC_CHROMIUM", "/usr/bin/chromium"))
"""Debian's chromium package (.ci/run installs it); Playwright drives it, never a browser of its own."""
CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]
LIVE_CAMPAIGN = """
[evolution]
population = {population}
tournament = 5
[timeline]
settle_s = 0.1
window_s = {window_s}
baseline_window_s = {window_s}
rest_s = 0.1
[refinements]
reevaluate_top = 3
reevaluations = 2
[stopping]
generations = {generations}
"""


def missing_browser() -> str | None:
    """Why the browser tests cannot run here, or None when they can."""
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        return "playwright is not installed (pip install -e '.[dev]')"
    if not CHROMIUM.is_file():
        return f"no Chromium at {CHROMIUM}: apt-get install -y chromium (.ci/run installs it)"
    return None


@contextmanager
def chromium() -> Iterator[Any]:
    """A headless Chromium browser driven by Playwright."""
    from playwright.sync_api import sync_playwright

    with sync_playwright() as playwright:
        browser = playwright.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS, headless=True)
        try:
            yield browser
        finally:
            browser.close()


@dataclass
class PageErrors:
    """Console errors and uncaught exceptions of one page."""

    messages: list[str] = field(default_factory=list)

    def watch(self, page: Any) -> None:
        page.on(
            "console", lambda m: self.messages.append(f"console: {m.text}") if m.type == "error" else None
        )
        page.on("pageerror", lambda e: self.messages.append(f"pageerror: {e}"))


@dataclass
class Dashboard:
    """A running ``lgpc dashboard``: its URL (with the token when there is one) and process."""

    url: str
    process: subprocess.Popen[bytes]
    log_path: Path

    def stop(self) -> int:
        """SIGTERM; the exit status (a dashboard stops with 0)."""
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGTERM)
            try:
                self.process.wait(30)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait(10)
        if self.process.stdout is not None:
            self.process.stdout.close()
        return int(self.process.returncode)


@contextmanager
def dashboard(store: Path, *args: str, folder: Path) -> Iterator[Dashboard]:
    """``lgpc dashboard --store STORE --port 0 ARGS``, until the block ends."""
    log_path = folder / "dashboard.log"
    with log_path.open("wb") as log:
        process = subprocess.Popen(
            lgpc_command("dashboard", "--store", str(store), "--port", "0", *args),
            stdout=subprocess.PIPE,
            stderr=log,
        )
    running = Dashboard("", process, log_path)
    try:
        assert process.stdout is not None
        ready, _, _ = select.select([process.stdout], [], [], 60.0)
        line = process.stdout.readline().decode() if ready else ""
        if " on http://" not in line:
            raise AssertionError(f"the dashboard did not start: {line!r}\n{log_path.read_text()}")
        running.url = line.split(" on ", 1)[1].split(" ", 1)[0]
        yield running
    finally:
        running.stop()


@dataclass
class LiveCampaign:
    """A loop process and ``lgpc learn`` writing ``store``."""

    endpoint: str
    store: Path
    learner: subprocess.Popen[bytes]


@contextmanager
def live_campaign(
    folder: Path, population: int = 10, generations: int = 500, window_s: float = 1.0
) -> Iterator[LiveCampaign]:
    """Start an unpaced simulated loop and a SIMFF campaign on it; yield once the store holds an
    evaluation; SIGTERM the learner (it is resumable) and stop the loop afterwards."""
    config = folder / "campaign.toml"
    config.write_text(LIVE_CAMPAIGN.format(population=population, generations=generations, window_s=window_s))
    store = folder / "campaign.sqlite"
    (folder / "loop").mkdir(exist_ok=True)
    with loop_process(folder / "loop", "--unpaced") as loop:
        learner_log = (folder / "learner.log").open("wb")
        learner = subprocess.Popen(
            lgpc_command(
                "learn",
                "--loop",
                loop.endpoint,
                "--preset",
                "SIMFF",
                "--config",
                str(config),
                "--store",
                str(store),
                "--no-progress",
                "--no-render",
            ),
            stdout=learner_log,
            stderr=subprocess.STDOUT,
        )
        try:
            deadline = time.monotonic() + 120
            while count_evaluations(store) < 1:
                if learner.poll() is not None:
                    raise AssertionError(f"lgpc learn exited with {learner.returncode}")
                if time.monotonic() > deadline:
                    raise AssertionError("no evaluation stored within 120 s")
                time.sleep(0.05)
            yield LiveCampaign(loop.endpoint, store, learner)
        finally:
            if learner.poll() is None:
                learner.send_signal(signal.SIGTERM)
                try:
                    learner.wait(60)
                except subprocess.TimeoutExpired:
                    learner.kill()
                    learner.wait(10)
            learner_log.close()
