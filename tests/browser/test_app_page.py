"""Browser tests of the issue-6 controls: Step / Play with an agent, query upload, timeline, bad upload, camera
convention, novel views, several browsers. Screenshots are written to tests/artifacts/."""

import io

import numpy as np
import pytest
from PIL import Image
from playwright.sync_api import Browser, Page, expect

from rnr_viz.geometry.transforms import Pose2D
from rnr_viz.viewer.camera import viser_to_T_world_cam
from rnr_viz.viewer.controller import RnrVizApp
from rnr_viz.viewer.query_image import encode_png

from rnr_viz.viewer import scene_nodes

from pagetools import (
    ARTIFACTS, JS_NODE_HIDDEN, JS_NODE_VISIBLE, START_POSE, VIEWPORT, choose, gui_input, poll, show_notifications, step_field,
    wait_connected,
)

pytestmark = pytest.mark.browser


def _rgbd_png(viewer: RnrVizApp, path) -> None:
    rgb, depth = viewer.state.sim.observe(START_POSE)
    alpha = np.clip(depth / 10.0 * 255, 1, 255).astype(np.uint8)
    path.write_bytes(encode_png(np.concatenate([rgb, alpha[..., None]], -1)))


def test_step_and_play_advance_the_counter(page: Page, viewer: RnrVizApp) -> None:
    choose(page, "Agent", "oracle")
    assert poll(lambda: viewer.state.session.agent_name == "oracle")
    page.get_by_role("button", name="Step", exact=True).click()
    expect(step_field(page)).to_have_value("1", timeout=10_000)
    # 1 step/s: the short box-room episode must still be running when Pause is clicked (at 3 steps/s a CI run on a
    # slow machine found the episode over and Pause disabled)
    viewer.set_speed(1.0)
    page.get_by_role("button", name="Play", exact=True).click()
    assert poll(lambda: viewer.state.step >= 2, timeout_s=20.0)
    page.get_by_role("button", name="Pause", exact=True).click()
    assert poll(lambda: not viewer.state.playing)
    n = viewer.state.step
    expect(step_field(page)).to_have_value(str(n), timeout=10_000)
    page.wait_for_timeout(400)
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(ARTIFACTS / "app_after_play.png"))


def test_query_upload_updates_heatmap(page: Page, viewer: RnrVizApp, tmp_path) -> None:
    for _ in range(3):
        viewer.act(__import__("rnr_viz.scene.types", fromlist=["Action"]).Action.TURN_LEFT)
    before = viewer.images.query_heatmap.image.copy()
    png = tmp_path / "query.png"
    _rgbd_png(viewer, png)
    page.get_by_role("tab", name="Inspect").click()
    page.locator("input[type=file][accept='image/*']").set_input_files(str(png))
    assert poll(lambda: viewer.state.query.result is not None, timeout_s=15.0)
    assert poll(lambda: not np.array_equal(viewer.images.query_heatmap.image, before), timeout_s=5.0)
    page.get_by_role("tab", name="Query").click()
    page.wait_for_timeout(500)
    page.screenshot(path=str(ARTIFACTS / "app_query.png"))


def test_timeline_shows_an_earlier_step(page: Page, viewer: RnrVizApp) -> None:
    for _ in range(3):
        page.get_by_role("button", name="Forward").click()
    expect(step_field(page)).to_have_value("3", timeout=10_000)
    panel_img = page.locator("img").first
    page.wait_for_timeout(300)
    live = np.asarray(Image.open(io.BytesIO(panel_img.screenshot())).convert("RGB")).astype(np.float32)
    page.get_by_role("tab", name="Inspect").click()
    slider = page.get_by_role("slider").first
    slider.focus()
    slider.press("ArrowLeft")
    slider.press("ArrowLeft")
    page.get_by_role("tab", name="Episode").click()
    expect(step_field(page)).to_have_value("1", timeout=10_000)
    page.wait_for_timeout(300)
    past = np.asarray(Image.open(io.BytesIO(panel_img.screenshot())).convert("RGB")).astype(np.float32)
    assert past.shape == live.shape and np.abs(past - live).mean() > 1.0, "the observation image did not change"


def test_bad_upload_shows_error_and_server_still_answers(page: Page, viewer: RnrVizApp, tmp_path) -> None:
    show_notifications(page)
    bad = tmp_path / "not_an_image.png"
    bad.write_bytes(b"this is not a PNG")
    page.get_by_role("tab", name="Inspect").click()
    page.locator("input[type=file][accept='image/*']").set_input_files(str(bad))
    expect(page.get_by_text("Query image rejected")).to_be_visible(timeout=10_000)
    page.get_by_role("tab", name="Episode").click()
    page.get_by_role("button", name="Forward").click()
    expect(step_field(page)).to_have_value("1", timeout=10_000)


def test_browser_camera_is_opencv_world_from_camera(page: Page, viewer: RnrVizApp) -> None:
    """viser reports camera poses as T_world_cam with the OpenCV axes: a level camera looking along -Z has the
    rotation of our agent camera at yaw 0, and +Z_cam points at look_at for an oblique one."""
    assert poll(lambda: len(viewer._clients) >= 1, timeout_s=10.0)
    client = next(iter(viewer.server.get_clients().values()))

    def camera_matrix() -> np.ndarray:
        return viser_to_T_world_cam(client.camera.wxyz, client.camera.position)

    client.camera.position, client.camera.look_at = np.array([3.0, 1.0, 6.0]), np.array([3.0, 1.0, 2.0])
    R_agent = Pose2D(3.0, 6.0, 0.0).camera_matrix(0.0, 1.0)[:3, :3]
    assert poll(lambda: np.allclose(camera_matrix()[:3, :3], R_agent, atol=1e-3), timeout_s=10.0), camera_matrix()
    position, target = np.array([3.0, 4.0, 6.0]), np.array([2.0, 0.0, 2.0])
    client.camera.position, client.camera.look_at = position, target
    forward = (target - position) / np.linalg.norm(target - position)
    assert poll(lambda: np.allclose(camera_matrix()[:3, 2], forward, atol=1e-2), timeout_s=10.0), camera_matrix()
    assert camera_matrix()[1, 1] < 0  # +Y_cam (image down) has a downward world component
    worker = viewer._clients[client.client_id]
    assert poll(lambda: 128 in worker.renders, timeout_s=20.0)  # full-resolution novel view once the camera rests
    assert viewer._client_images[client.client_id].image.std() > 0


def test_two_browsers_and_one_leaving_mid_episode(browser: Browser, page: Page, viewer: RnrVizApp) -> None:
    ctx = browser.new_context(viewport=VIEWPORT)
    other = ctx.new_page()
    wait_connected(other, viewer.url)
    assert poll(lambda: len(viewer.server.get_clients()) >= 2)
    viewer.select_agent("oracle")
    viewer.set_speed(20.0)
    viewer.play()
    assert poll(lambda: viewer.state.step >= 2 or viewer.state.session.done, timeout_s=15.0)
    ctx.close()  # leaves mid-episode
    n = viewer.state.step
    assert poll(lambda: viewer.state.step > n or viewer.state.session.done, timeout_s=15.0)
    viewer.pause()
    expect(step_field(page)).to_have_value(str(viewer.state.step), timeout=10_000)


def test_episode_and_view_controls_through_the_page(page: Page, viewer: RnrVizApp, tmp_path) -> None:
    """The remaining Episode / View / Inspect controls, clicked in the page: noise switches, episode number,
    Restart, a path layer, and Export -> Load of the episode."""
    # noise switches
    gui_input(page, "Actuation noise").click()
    assert poll(lambda: viewer.state.sim.noise == (True, False)), viewer.state.sim.noise
    gui_input(page, "Odometry noise").click()
    assert poll(lambda: viewer.state.sim.noise == (True, True)), viewer.state.sim.noise
    gui_input(page, "Actuation noise").click()
    gui_input(page, "Odometry noise").click()
    assert poll(lambda: viewer.state.sim.noise == (False, False)), viewer.state.sim.noise
    # episode number (random split in the box room: a seed offset) starts another episode
    viewer.select_episode("random", 0)
    start0 = viewer.state.session.episode.start
    field = gui_input(page, "Episode")
    field.fill("3")
    field.press("Enter")
    assert poll(lambda: viewer.state.episode_index == 3), viewer.state.episode_index
    assert viewer.state.session.episode.start != start0
    # Restart after two steps
    viewer.select_agent("manual")
    page.get_by_role("button", name="Forward").click()
    page.get_by_role("button", name="Turn left").click()
    expect(step_field(page)).to_have_value("2", timeout=10_000)
    page.get_by_role("button", name="Restart", exact=True).click()
    expect(step_field(page)).to_have_value("0", timeout=10_000)
    page.get_by_role("button", name="Turn left").click()
    expect(step_field(page)).to_have_value("1", timeout=10_000)
    # a View layer hides its scene node
    page.get_by_role("tab", name="View").click()
    gui_input(page, "Ground-truth path").click()
    page.wait_for_function(JS_NODE_HIDDEN, arg=scene_nodes.GT_PATH, timeout=10_000)
    assert poll(lambda: not viewer.state.settings.show_gt_path)
    gui_input(page, "Ground-truth path").click()
    page.wait_for_function(JS_NODE_VISIBLE, arg=scene_nodes.GT_PATH, timeout=10_000)
    # Export downloads the recording; loading that file replays it on the timeline
    page.get_by_role("tab", name="Inspect").click()
    with page.expect_download(timeout=20_000) as dl:
        page.get_by_role("button", name="Export episode").click()
    saved = tmp_path / dl.value.suggested_filename
    dl.value.save_as(saved)
    assert saved.suffix == ".npz" and saved.stat().st_size > 0
    page.get_by_role("tab", name="Episode").click()
    page.get_by_role("button", name="Forward").click()
    expect(step_field(page)).to_have_value("2", timeout=10_000)
    page.get_by_role("tab", name="Inspect").click()
    page.locator("input[type=file][accept='*/*']").set_input_files(str(saved))
    assert poll(lambda: viewer.state.session.done and len(viewer.state.session.recording.records) == 2,
                timeout_s=15.0), len(viewer.state.session.recording.records)
    assert viewer.state.view_index == 0


def test_click_on_the_floor_captures_a_query(page: Page, viewer: RnrVizApp) -> None:
    """With "Click floor to capture" on, a click in the 3-D view where the agent stands (camera looking down at it)
    captures a query there, localizes it, and "Use as goal" makes it the episode's goal."""
    assert poll(lambda: len(viewer.server.get_clients()) >= 1, timeout_s=10.0)
    viewer.look_from_above(None)
    page.wait_for_timeout(1500)  # the camera move reaches the page
    page.get_by_role("tab", name="Inspect").click()
    gui_input(page, "Click floor to capture").click()
    assert poll(lambda: viewer.query.capture_on_click, timeout_s=10.0)
    box = page.locator("canvas").first.bounding_box()
    assert box is not None
    page.mouse.click(box["x"] + box["width"] / 2, box["y"] + box["height"] / 2)
    assert poll(lambda: viewer.state.query.pose_world is not None, timeout_s=20.0)
    hit = viewer.state.query.pose_world
    assert np.hypot(hit.x - START_POSE.x, hit.z - START_POSE.z) < 1.5, hit  # the floor around the agent
    assert poll(lambda: viewer.state.query.result is not None, timeout_s=20.0)
    page.get_by_role("button", name="Use as goal").click()
    assert poll(lambda: viewer.state.session.episode is not None
                and np.hypot(viewer.state.session.episode.goal.x - hit.x,
                             viewer.state.session.episode.goal.z - hit.z) < 1e-6, timeout_s=20.0)
    gui_input(page, "Click floor to capture").click()
