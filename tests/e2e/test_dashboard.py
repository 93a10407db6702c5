"""The dashboard in headless Chromium against the real `runway-tracker serve` (simulated camera):
the track, the needles and the video update, and the page logs no console errors.

Set RUNWAY_TRACKER_SCREENSHOT=PATH to also write the screenshot there (docs/img/dashboard.png
is made this way).
"""

from __future__ import annotations

import os
import shutil
import time
from pathlib import Path

import httpx
import pytest
from playwright.sync_api import Page, sync_playwright

from tests.e2e.station_server import free_port, serve_subprocess

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
]

pytestmark = pytest.mark.e2e


def _wait(page: Page, js: str, timeout_s: float = 60.0) -> None:
    page.wait_for_function(js, timeout=timeout_s * 1000)


def test_dashboard_updates_live_without_console_errors(tmp_path: Path) -> None:
    port = free_port()
    cfg = tmp_path / "station.yaml"
    # The approach from 800 m: the chain holds a track within a few seconds (from the
    # scenario's 3 km it rightly sees nothing for the first tens of seconds).
    cfg.write_text(
        f"recorder:\n  path: {tmp_path / 'rec.sqlite'}\n"
        "camera:\n  sim_seed: 1\n  sim_start_range_m: 800\n",
        encoding="utf-8",
    )
    with serve_subprocess(["--config", str(cfg)], port, tmp_path), sync_playwright() as pw:
        ctx = pw.chromium.launch_persistent_context(
            str(tmp_path / "chromium-profile"),  # a fresh user data dir
            executable_path=CHROMIUM,
            headless=True,
            args=CHROMIUM_ARGS,
            viewport={"width": 1400, "height": 1000},
        )
        try:
            page = ctx.new_page()
            errors: list[str] = []
            page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
            page.on("pageerror", lambda e: errors.append(f"page error: {e}"))
            page.on(
                "response",
                lambda r: errors.append(f"HTTP {r.status} {r.url}") if r.status >= 400 else None,
            )
            page.goto(f"http://127.0.0.1:{port}/")

            # the track: websocket updates arrive and the frame sequence advances
            _wait(page, "Number(document.body.dataset.updates || 0) >= 3")
            seq0 = int(page.evaluate("document.body.dataset.seq"))
            _wait(page, f"Number(document.body.dataset.seq) > {seq0 + 3}")
            assert page.locator("#v-range").inner_text() != "–"
            banner = page.locator("#banner")
            assert banner.get_attribute("class") in ("banner valid", "banner invalid")
            if "invalid" in (banner.get_attribute("class") or ""):
                assert "GUIDANCE INVALID" in banner.inner_text()

            # the needles: they move as the deviations change
            _wait(page, "document.getElementById('loc-needle').dataset.deviationDeg !== ''")
            loc0 = page.locator("#loc-needle").get_attribute("data-deviation-deg")
            gs0 = page.locator("#gs-needle").get_attribute("data-deviation-deg")
            _wait(
                page,
                "document.getElementById('loc-needle').dataset.deviationDeg !== "
                f"'{loc0}' || document.getElementById('gs-needle').dataset.deviationDeg "
                f"!== '{gs0}'",
            )
            assert page.locator("#loc-needle").get_attribute("transform") is not None

            # the video: the MJPEG <img> shows new frames (the overlay's frame number moves)
            _wait(page, "document.getElementById('video').naturalWidth > 0")
            video = page.locator("#video")
            shot0 = video.screenshot()
            changed = False
            end = time.monotonic() + 20
            while not changed and time.monotonic() < end:
                page.wait_for_timeout(500)
                changed = video.screenshot() != shot0
            assert changed, "the video did not update"

            # camera status from /api/health
            _wait(page, "document.getElementById('pill-camera').textContent.includes('fps')")
            # the sun the span model uses (the simulated camera's own sun: known, above)
            _wait(page, "document.getElementById('pill-sun').textContent.startsWith('SUN az')")
            sun = httpx.get(f"http://127.0.0.1:{port}/api/health", timeout=10).json()["sun"]
            pill = page.locator("#pill-sun").text_content() or ""
            assert f"az {sun['azimuth_deg']:.0f}°" in pill, (pill, sun)
            page.wait_for_timeout(1500)  # let the plan/profile views gather some history
            shot = tmp_path / "dashboard.png"
            page.screenshot(path=str(shot), full_page=True)
            assert shot.stat().st_size > 20_000
            target = os.environ.get("RUNWAY_TRACKER_SCREENSHOT")
            if target:
                shutil.copyfile(shot, target)
            print(f"screenshot: {shot}")
            assert not errors, errors
        finally:
            ctx.close()
