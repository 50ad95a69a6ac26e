"""The dashboard in a real headless Chromium (Debian's package, driven by Playwright).

Skipped with a clear message where Chromium is absent; .ci/run installs it. The live test's
screenshot is kept in the test's tmp folder; with LGPC_DOCS_SCREENSHOT=1 it is also copied to
docs/dashboard.png.
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from tests.system.dashboard_helpers import (
    PageErrors,
    chromium,
    dashboard,
    live_campaign,
    missing_browser,
)
from tests.unit.learner.campaign_fakes import run_campaign, small_config

pytestmark = [
    pytest.mark.system,
    pytest.mark.skipif(missing_browser() is not None, reason=f"browser tests skipped: {missing_browser()}"),
]
DOCS_SCREENSHOT = Path(__file__).resolve().parents[2] / "docs" / "dashboard.png"


@pytest.fixture(scope="module")
def browser() -> Iterator[Any]:
    with chromium() as running:
        yield running


@pytest.fixture(scope="module")
def finished_store(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("finished") / "campaign.sqlite"
    _, store, _ = run_campaign(small_config(), 2, path)
    try:
        laws = store.query("SELECT COUNT(*) AS n FROM evaluations WHERE kind = 'law' AND j IS NOT NULL")[0][
            "n"
        ]
        assert laws > 10
    finally:
        store.close()
    return path


def click_a_point(page: Any) -> int:
    """Click the latest point of the J plot; return the evaluation whose detail opened. While a campaign
    runs the axes may rescale between locating and clicking, so the click may land on a neighbour or
    between points: then it is tried again."""
    from playwright.sync_api import TimeoutError as PlaywrightTimeout

    for _ in range(5):
        page.evaluate("window.lgpc.detailShown = null")
        point = page.evaluate("window.lgpc.pointAt(-1)")
        page.mouse.click(point["x"], point["y"])
        try:
            page.wait_for_function("window.lgpc.detailShown !== null", timeout=10_000)
        except PlaywrightTimeout:
            continue
        return int(page.evaluate("window.lgpc.detailShown"))
    raise AssertionError("five clicks on the J plot opened no law detail")


def test___finished_campaign___page_loads_without_console_errors_and_shows_every_point(
    browser: Any, finished_store: Path, tmp_path: Path
) -> None:
    with dashboard(finished_store, folder=tmp_path) as running:
        page = browser.new_page(viewport={"width": 1400, "height": 1200})
        errors = PageErrors()
        errors.watch(page)
        page.goto(running.url, timeout=120_000)
        page.wait_for_function("window.lgpc.points > 0", timeout=30_000)
        page.wait_for_selector("#best-laws tbody tr", timeout=30_000)
        snapshot = page.evaluate("fetch('/api/snapshot').then(r => r.json())")
        expected = sum(1 for e in snapshot["evaluations"] if e["kind"] == "law" and e["j"] is not None)
        assert page.evaluate("window.lgpc.points") == expected
        assert "stopped after generation 3" in page.inner_text("#progress")
        assert page.inner_text("#connection") == "live"
        page.click("#best-laws tbody tr")
        page.wait_for_function("window.lgpc.detailShown !== null", timeout=30_000)
        assert page.inner_text("#detail-expression").startswith("H(")
        shown = click_a_point(page)
        assert any(e["idx"] == shown and e["kind"] == "law" for e in snapshot["evaluations"])
        assert f"evaluation {shown}:" in page.inner_text("#detail-note")
        page.close()
        assert errors.messages == []
    assert running.process.returncode == 0


def test___live_campaign___j_plot_gains_points_and_the_loop_panel_shows_its_state(
    browser: Any, tmp_path: Path
) -> None:
    with (
        live_campaign(tmp_path) as campaign,
        dashboard(campaign.store, "--loop", campaign.endpoint, "--allow-control", folder=tmp_path) as running,
    ):
        page = browser.new_page(viewport={"width": 1400, "height": 1300})
        errors = PageErrors()
        errors.watch(page)
        page.goto(running.url, timeout=120_000)
        page.wait_for_function("window.lgpc.loopsSeen >= 1", timeout=60_000)
        page.wait_for_function("window.lgpc.points > 0", timeout=60_000)
        first = page.evaluate("window.lgpc.points")
        page.wait_for_function(f"window.lgpc.points >= {first + 5}", timeout=120_000)
        page.wait_for_selector("#best-laws tbody tr", timeout=120_000)
        page.wait_for_function(
            "document.querySelector('#current-note').textContent.startsWith('evaluation')", timeout=60_000
        )
        badge = page.inner_text("#loops .badge")
        assert badge in {"IDLE", "REST", "BASELINE", "EVALUATING"}, badge
        assert campaign.endpoint in page.inner_text("#loops")
        assert campaign.learner.poll() is None, "the campaign ended before the page saw it run"
        click_a_point(page)
        page.evaluate("window.lgpc.detailShown = null")
        page.click("#best-laws tbody tr")
        page.wait_for_function("window.lgpc.detailShown !== null", timeout=30_000)
        screenshot = tmp_path / "dashboard.png"
        page.screenshot(path=str(screenshot), full_page=True)
        page.click("#loops button:text('abort')")
        page.wait_for_function(
            "document.querySelector('#loops .loop').textContent.includes('lease_held')", timeout=60_000
        )
        assert campaign.learner.poll() is None, (
            "an abort refused for the lease must leave the campaign running"
        )
        page.close()
        assert errors.messages == []
    assert screenshot.stat().st_size > 10_000
    if os.environ.get("LGPC_DOCS_SCREENSHOT") == "1":
        shutil.copyfile(screenshot, DOCS_SCREENSHOT)
