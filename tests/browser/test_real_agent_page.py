"""Browser test with the REAL RNR-Map agent (shipped weights, default scene): Play runs it past its look-around and
the Map tab's panels (latent-map PCA, F_loc heatmap, occupancy plan) change in the page. Screenshot:
tests/artifacts/app_rnr_agent_play.png."""

import io
from collections.abc import Iterator

import numpy as np
import pytest
from PIL import Image
from playwright.sync_api import Browser, Locator, Page, expect

from rnr_viz.viewer.app import AppConfig, build_app
from rnr_viz.viewer.controller import RnrVizApp
from rnr_viz.viewer.panels.images import HEATMAP_LABEL, PCA_LABEL, PLAN_LABEL

from rnr_viz.viewer import scene_nodes

from pagetools import (ARTIFACTS, HIDE_NOTIFICATIONS, VIEWPORT, choose, gui_input, poll, restarted_at_step0, wait_connected,
                       wait_rendered)

pytestmark = pytest.mark.browser
STEPS = 40
"""Past the agent's 36-step look-around: the graph, the heatmap and the path exist."""


@pytest.fixture(scope="module")
def real_viewer(tmp_path_factory: pytest.TempPathFactory) -> Iterator[RnrVizApp]:
    app = build_app(AppConfig(port=0, seed=0, agent="rnr", environment_map=False,
                              episodes=tmp_path_factory.mktemp("ep") / "none.json.gz"))
    yield app
    app.stop()


@pytest.fixture()
def real_page(browser: Browser, real_viewer: RnrVizApp) -> Iterator[Page]:
    context = browser.new_context(viewport=VIEWPORT)
    pg = context.new_page()
    wait_connected(pg, real_viewer.url)
    pg.add_style_tag(content=HIDE_NOTIFICATIONS)
    yield pg
    context.close()


def _pixels(img: Locator) -> np.ndarray:
    """The element's pixels, from a page screenshot clipped to its box (a locator screenshot waits for the element
    to be "stable", which a panel whose image the live loop keeps replacing may never be on a loaded machine)."""
    img.wait_for(state="visible", timeout=10_000)
    box = img.bounding_box()
    assert box is not None and box["width"] > 0 and box["height"] > 0, box
    png = img.page.screenshot(clip=box)
    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(np.float32)


def _mean_diff(a: np.ndarray, b: np.ndarray) -> float:
    """Mean absolute pixel difference on the common area (element boxes may differ by a sub-pixel row)."""
    h, w = min(a.shape[0], b.shape[0]), min(a.shape[1], b.shape[1])
    assert h > 0.9 * max(a.shape[0], b.shape[0]) and w > 0.9 * max(a.shape[1], b.shape[1]), (a.shape, b.shape)
    return float(np.abs(a[:h, :w] - b[:h, :w]).mean())


def _panel_image(page: Page, label: str) -> Locator:
    """The image right after its label in the docked panel."""
    return page.get_by_text(label, exact=True).locator("xpath=following::img[1]")


def test_play_real_agent_changes_the_map_panels(real_page: Page, real_viewer: RnrVizApp) -> None:
    page = real_page
    assert real_viewer.state.session.agent_name == "rnr" and real_viewer.state.step == 0
    page.get_by_role("tab", name="Map").click()
    pca, heat, plan = (_panel_image(page, label) for label in (PCA_LABEL, HEATMAP_LABEL, PLAN_LABEL))
    expect(pca).to_be_visible(timeout=10_000)
    page.wait_for_timeout(300)
    pca0, plan0 = _pixels(pca), _pixels(plan)
    expect(page.get_by_text(HEATMAP_LABEL, exact=True)).to_be_hidden()  # no heatmap before the agent's first graph
    real_viewer.set_speed(30.0)
    page.get_by_role("tab", name="Episode").click()
    page.get_by_role("button", name="Play", exact=True).click()
    # generous: a functional check, not a speed one (37 of 40 steps in 30 s on a loaded 2-core host once)
    assert poll(lambda: real_viewer.state.step >= STEPS, timeout_s=120.0), real_viewer.state.step
    page.get_by_role("button", name="Pause", exact=True).click()
    assert poll(lambda: not real_viewer.state.playing)
    rec = real_viewer.state.live
    assert rec.plan is not None and rec.plan.nodes_xz is not None and rec.heatmap is not None
    page.get_by_role("tab", name="Map").click()
    expect(page.get_by_text(HEATMAP_LABEL, exact=True)).to_be_visible(timeout=10_000)
    page.wait_for_timeout(500)
    pca1, heat1, plan1 = _pixels(pca), _pixels(heat), _pixels(plan)
    assert _mean_diff(pca1, pca0) > 2.0, "the PCA panel did not change"
    assert _mean_diff(plan1, plan0) > 2.0, "the plan panel did not change"
    assert heat1.std() > 5.0, "the heatmap panel is blank"
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(ARTIFACTS / "app_rnr_agent_play.png"))


def test_ablation_switches_in_the_page_pick_the_variants(real_page: Page, real_viewer: RnrVizApp) -> None:
    """Latent score / F_track checkboxes, clicked in the page, restart the episode with the named ablation."""
    page = real_page
    real_viewer.pause()
    real_viewer.select_agent("rnr")
    assert poll(lambda: real_viewer.state.session.agent_name == "rnr")
    latent = gui_input(page, "Latent score")
    expect(latent).to_be_enabled(timeout=10_000)
    expect(latent).to_be_checked(timeout=10_000)  # the page has the rnr agent's switches before the click
    latent.click()
    assert poll(lambda: real_viewer.state.session.agent_name == "rnr_no_latent", timeout_s=30.0)
    # the restarted episode (agent name first, then its first record)
    assert poll(restarted_at_step0(real_viewer), timeout_s=30.0)
    expect(latent).not_to_be_checked(timeout=10_000)
    latent.click()
    assert poll(lambda: real_viewer.state.session.agent_name == "rnr", timeout_s=30.0)
    # the restart syncs the switches to the new agent: a click before it has finished can be overwritten (CI, once)
    assert poll(restarted_at_step0(real_viewer), timeout_s=30.0)
    track = gui_input(page, "F_track")
    expect(latent).to_be_checked(timeout=10_000)
    expect(track).to_be_checked(timeout=10_000)
    track.click()
    assert poll(lambda: real_viewer.state.session.agent_name == "rnr_no_track", timeout_s=30.0)
    assert poll(restarted_at_step0(real_viewer), timeout_s=30.0)
    expect(track).not_to_be_checked(timeout=10_000)
    track.click()
    assert poll(lambda: real_viewer.state.session.agent_name == "rnr", timeout_s=30.0)


def test_scene_picker_in_the_page_loads_another_scene(real_page: Page, real_viewer: RnrVizApp) -> None:
    """Picking a shipped scene in the Scene dropdown loads it (new mesh drawn, the agent restarts there); picking the
    first one again brings it back."""
    page = real_page
    real_viewer.pause()
    name0 = real_viewer.state.scene.name
    choose(page, "Scene", "shipped/apartment_b")
    assert poll(lambda: real_viewer.state.scene.name != name0, timeout_s=60.0)
    assert poll(restarted_at_step0(real_viewer), timeout_s=30.0)
    wait_rendered(page, scene_nodes.MESH, timeout_ms=60_000)
    choose(page, "Scene", "shipped/apartment_a")
    assert poll(lambda: real_viewer.state.scene.name == name0, timeout_s=60.0)
