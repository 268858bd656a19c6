"""Page helpers for the browser tests: connect, wait for a rendered node, grab canvas pixels."""

import io
import os
import re
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from PIL import Image
from playwright.sync_api import Locator, Page

from rnr_viz.geometry.transforms import Pose2D

CHROMIUM = Path(os.environ.get("RNR_CHROMIUM", "/usr/bin/chromium"))
CHROMIUM_ARGS = [
    "--no-sandbox", "--disable-gpu", "--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--disable-quic",
    "--no-first-run", "--disable-background-networking", "--disable-component-update", "--disable-sync",
]
ARTIFACTS = Path(__file__).resolve().parents[1] / "artifacts"
"""Screenshots (and page HTML of failed tests) land here; the folder is gitignored."""
VIEWPORT = {"width": 1440, "height": 900}
START_POSE = Pose2D(2.8, 4.0, 0.0)
"""Box-room start pose of the browser tests: free floor ahead, the obstacle and two walls in view."""

JS_NODE_VISIBLE = """(name) => {
  const m = window.__viserMutable; const o = m && m.nodeRefFromName ? m.nodeRefFromName[name] : null;
  return o != null && o.visible; }"""
JS_NODE_HIDDEN = """(name) => {
  const m = window.__viserMutable; const o = m && m.nodeRefFromName ? m.nodeRefFromName[name] : null;
  return o != null && !o.visible; }"""
HIDE_NOTIFICATIONS = ".mantine-Notifications-root { display: none !important; }"


def wait_connected(page: Page, url: str, timeout_ms: int = 30_000) -> None:
    """Open ``url`` and wait until viser's "Connecting..." text is gone."""
    page.goto(url)
    page.wait_for_function("() => !document.body.innerText.includes('Connecting...')", timeout=timeout_ms)


def wait_rendered(page: Page, node: str, timeout_ms: int = 30_000) -> None:
    """Wait until a scene node exists and is visible in the three.js graph, then for two animation frames."""
    page.wait_for_function(JS_NODE_VISIBLE, arg=node, timeout=timeout_ms)
    page.evaluate("() => new Promise(r => requestAnimationFrame(() => requestAnimationFrame(r)))")


def canvas_pixels(page: Page) -> np.ndarray:
    """RGB screenshot of the 3-D canvas as a (H, W, 3) uint8 array."""
    png = page.locator("canvas").first.screenshot()
    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB"))


def poll(predicate: Callable[[], bool], timeout_s: float = 10.0, interval_s: float = 0.05) -> bool:
    """Wait until ``predicate()`` is true; returns its last value."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(interval_s)
    return bool(predicate())


def restarted_at_step0(app) -> Callable[[], bool]:
    """A ``poll`` predicate: the app's running episode has its step-0 record. Read under the state lock, because a
    restart (``Session.start``) makes the new recording before it appends that record."""

    def check() -> bool:
        with app.state.lock:
            return app.state.session.last is not None and app.state.step == 0

    return check


def gui_input(page: Page, label: str) -> Locator:
    """The ``<input>`` in the GUI row whose label reads ``label`` (Mantine text inputs lack a ``for`` link)."""
    row = page.locator("label", has_text=re.compile(f"^{re.escape(label)}$"))
    return row.locator("xpath=ancestor::div[contains(@class, 'Flex-root')][1]").locator("input:not([type='hidden'])")


def step_field(page: Page) -> Locator:
    """The drive panel's read-only "Step" number."""
    return page.get_by_label("Step", exact=True)


def choose(page: Page, label: str, option: str) -> None:
    """Pick ``option`` in the dropdown labelled ``label``."""
    page.get_by_role("combobox", name=label).click()
    page.get_by_role("option", name=option, exact=True).click()


def show_notifications(page: Page) -> None:
    """Undo HIDE_NOTIFICATIONS (tests that read notifications)."""
    page.add_style_tag(content=".mantine-Notifications-root { display: block !important; }")
