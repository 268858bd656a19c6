"""Fixtures for browser tests: Debian's headless Chromium driven by Playwright, and a viewer on a free port.

Chromium must be at ``/usr/bin/chromium`` (Debian package ``chromium``; ``.ci/run`` installs it) or at
``$RNR_CHROMIUM``. A missing browser FAILS these tests: it is never a reason to skip them. Flags that give working
software WebGL on a CPU-only machine come from ``shared/notes/viser-and-browser.md``.
"""

from collections.abc import Iterator
from pathlib import Path

import pytest
from playwright.sync_api import Browser, Page, sync_playwright

import torch

from rnr_viz.model import RNRMap
from rnr_viz.scene.boxroom import make_box_room
from rnr_viz.viewer.app import AppConfig, build_app
from rnr_viz.viewer.controller import RnrVizApp
from rnr_viz.viewer.localization import random_query_localizer

from pagetools import ARTIFACTS, CHROMIUM, CHROMIUM_ARGS, HIDE_NOTIFICATIONS, START_POSE, VIEWPORT, wait_connected


@pytest.fixture(scope="session")
def chromium_path() -> Path:
    if not CHROMIUM.is_file():
        pytest.fail(f"Chromium not found at {CHROMIUM}: install Debian's package (apt-get install chromium) "
                    "or point RNR_CHROMIUM at a Chromium binary; browser tests do not skip", pytrace=False)
    return CHROMIUM


@pytest.fixture(scope="session")
def browser(chromium_path: Path) -> Iterator[Browser]:
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=str(chromium_path), headless=True, args=CHROMIUM_ARGS)
        yield b
        b.close()


@pytest.fixture(scope="session")
def viewer(tmp_path_factory: pytest.TempPathFactory) -> Iterator[RnrVizApp]:
    """One box-room viewer for the session with an untrained RNR-Map and F_loc (tests reset it to START_POSE)."""
    torch.set_num_threads(1)
    torch.manual_seed(0)
    model = RNRMap().eval()
    cfg = AppConfig(port=0, seed=0, agent="manual", environment_map=False,
                    episodes=tmp_path_factory.mktemp("ep") / "none.json.gz")
    app = build_app(cfg, scene=make_box_room(), model=model, localizer=random_query_localizer(model))
    app.reset(START_POSE)
    yield app
    app.stop()


@pytest.fixture()
def page(browser: Browser, viewer: RnrVizApp, request: pytest.FixtureRequest) -> Iterator[Page]:
    """A fresh tab connected to the session viewer (agent reset to START_POSE); artifacts saved on failure."""
    viewer.pause()
    if viewer.state.session.agent_name != "manual":
        viewer.select_agent("manual")
    viewer.reset(START_POSE)
    context = browser.new_context(viewport=VIEWPORT)
    pg = context.new_page()
    wait_connected(pg, viewer.url)
    pg.add_style_tag(content=HIDE_NOTIFICATIONS)
    yield pg
    report = getattr(request.node, "rep_call", None)
    if report is not None and report.failed:
        ARTIFACTS.mkdir(parents=True, exist_ok=True)
        pg.screenshot(path=str(ARTIFACTS / f"FAILED_{request.node.name}.png"))
        (ARTIFACTS / f"FAILED_{request.node.name}.html").write_text(pg.content())
    context.close()


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item: pytest.Item, call: pytest.CallInfo) -> Iterator[None]:
    """Expose each phase's report on the test item (``rep_call``) so fixtures know whether the test failed."""
    outcome = yield
    rep = outcome.get_result()
    setattr(item, f"rep_{rep.when}", rep)
