"""Browser tests of the drive page: it connects, the 3-D view shows the scene, and "Forward" advances the agent.

Screenshots are written to tests/artifacts/ on every run.
"""

import json
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from playwright.sync_api import Browser, Page, expect

from rnr_viz.scene.boxroom import make_box_room
from rnr_viz.scene.mesh_io import save_scene_glb
from rnr_viz.viewer import scene_nodes
from rnr_viz.viewer.app import DEFAULT_SCENE, RnrVizApp

from pagetools import (
    ARTIFACTS, HIDE_NOTIFICATIONS, JS_NODE_HIDDEN, START_POSE, VIEWPORT, canvas_pixels, gui_input, poll, wait_connected,
    wait_rendered,
)

pytestmark = pytest.mark.browser
REPO = Path(__file__).resolve().parents[2]
MIN_CANVAS_STD = 10.0
"""A blank (single-colour) canvas has pixel std ~0; a rendered room is far above this."""
MIN_MESH_DIFF = 8.0
"""Mean absolute RGB difference between the canvas with and without the mesh, 0-255."""


def test_page_connects(page: Page, viewer: RnrVizApp) -> None:
    expect(page.get_by_role("button", name="Forward")).to_be_visible()
    expect(page.get_by_label("Step", exact=True)).to_have_value("0")
    assert poll(lambda: len(viewer.server.get_clients()) >= 1, timeout_s=5.0)


def test_canvas_shows_the_scene(page: Page, viewer: RnrVizApp) -> None:
    wait_rendered(page, scene_nodes.MESH)
    wait_rendered(page, scene_nodes.AGENT_FRUSTUM)
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(ARTIFACTS / "drive_page.png"))
    with_mesh = canvas_pixels(page).astype(np.float32)
    assert with_mesh.std() > MIN_CANVAS_STD, f"canvas looks blank (pixel std {with_mesh.std():.1f})"
    viewer.mesh_handle.visible = False
    try:
        page.wait_for_function(JS_NODE_HIDDEN, arg=scene_nodes.MESH, timeout=10_000)
        page.evaluate("() => new Promise(r => requestAnimationFrame(() => requestAnimationFrame(r)))")
        without_mesh = canvas_pixels(page).astype(np.float32)
    finally:
        viewer.mesh_handle.visible = True
    diff = float(np.abs(with_mesh - without_mesh).mean())
    assert diff > MIN_MESH_DIFF, f"hiding the scene mesh barely changes the canvas (mean |diff| {diff:.1f})"


def test_forward_button_advances_step(page: Page, viewer: RnrVizApp) -> None:
    step_field = page.get_by_label("Step", exact=True)
    expect(step_field).to_have_value("0")
    page.get_by_role("button", name="Forward").click()
    expect(step_field).to_have_value("1", timeout=10_000)
    page.get_by_role("button", name="Turn left").click()
    expect(step_field).to_have_value("2", timeout=10_000)
    with viewer.state.lock:
        assert viewer.state.step == 2
        pose = viewer.state.pose
    assert pose.z == pytest.approx(START_POSE.z - 0.25, abs=1e-6)
    assert np.degrees(pose.yaw) == pytest.approx(10.0)
    expect(gui_input(page, "Pose")).to_have_value(re.compile(r"yaw \+10°"))
    page.wait_for_timeout(300)  # let the new frustum image arrive before the artifact screenshot
    page.screenshot(path=str(ARTIFACTS / "drive_page_after_forward.png"))


def test_startup_time(browser: Browser, tmp_path: Path) -> None:
    """``python app.py`` until the page has drawn the scene: recorded in tests/artifacts/startup.json.

    Uses ``$RNR_STARTUP_SCENE``, else the default scene, else (before the demo scenes exist) the box room.
    """
    if os.environ.get("RNR_STARTUP_SCENE"):
        scene = Path(os.environ["RNR_STARTUP_SCENE"])
    elif DEFAULT_SCENE.is_file():
        scene = DEFAULT_SCENE
    else:
        scene = save_scene_glb(make_box_room(), tmp_path / "box.glb")
    t0 = time.perf_counter()
    proc = subprocess.Popen([sys.executable, str(REPO / "app.py"), "--scene", str(scene), "--port", "0"],
                            cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        url = _read_url(proc)
        t_server = time.perf_counter() - t0
        context = browser.new_context(viewport=VIEWPORT)
        pg = context.new_page()
        wait_connected(pg, url)
        t_connected = time.perf_counter() - t0
        wait_rendered(pg, scene_nodes.MESH)
        t_rendered = time.perf_counter() - t0
        pg.add_style_tag(content=HIDE_NOTIFICATIONS)
        pg.screenshot(path=str(ARTIFACTS / "startup.png"))
        context.close()
    finally:
        proc.terminate()
        proc.wait(timeout=20)
    result = {"scene": scene.name, "server_up_s": round(t_server, 2), "page_connected_s": round(t_connected, 2),
              "scene_drawn_s": round(t_rendered, 2)}
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    (ARTIFACTS / "startup.json").write_text(json.dumps(result, indent=2))
    print(f"start-up: {result}")
    assert t_rendered < 30.0, f"page took {t_rendered:.1f} s to become usable: {result}"


def _read_url(proc: subprocess.Popen, timeout_s: float = 60.0) -> str:
    """Read the app's stdout until it prints its URL."""
    assert proc.stdout is not None
    deadline = time.monotonic() + timeout_s
    lines = []
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if not line:
            if proc.poll() is not None:
                break
            continue
        lines.append(line)
        match = re.search(r"ready in .* at (http://\S+)", line)
        if match:
            return match.group(1)
    raise AssertionError("app.py did not print its URL:\n" + "".join(lines))
