"""Headless tests of the viser app: build on port 0, drive through the panel callbacks, check AppState and handles."""

import math
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import viser

from rnr_viz.geometry.transforms import Pose2D, wrap_angle
from rnr_viz.scene.mesh_io import save_scene_glb
from rnr_viz.scene.types import Action, SceneMesh
from rnr_viz.viewer import scene_nodes
from rnr_viz.viewer.app import AppConfig, RnrVizApp, SceneFileError, build_app, main
from rnr_viz.viewer.mesh_view import ceiling_mask, scene_to_glbs

REPO = Path(__file__).resolve().parents[2]
FREE_START = Pose2D(2.8, 4.0, 0.0)
"""A box-room pose with > 2 m of free floor ahead (looking -Z, the obstacle lies at x < 1.6)."""


@pytest.fixture()
def app(box_room: SceneMesh) -> Iterator[RnrVizApp]:
    a = build_app(AppConfig(port=0, seed=0), scene=box_room)
    a.reset(FREE_START)
    yield a
    a.stop()


def click(handle: viser.GuiButtonHandle) -> None:
    """Run a button's registered callbacks as a browser click would (viser has no public 'click' helper)."""
    callbacks = list(handle._impl.update_cb)
    assert callbacks, f"button {handle.label!r} has no callback"
    for cb in callbacks:
        cb(viser.GuiEvent(client=None, client_id=None, target=handle))


def test_build_returns_running_server(app: RnrVizApp) -> None:
    assert app.port > 0
    assert app.url == f"http://127.0.0.1:{app.port}"
    assert app.state.step == 0 and app.drive.step == 0
    assert app.state.gt_path == [FREE_START]


def test_forward_moves_quarter_metre_and_updates_panel(app: RnrVizApp) -> None:
    rgb_before, depth_before = app.drive.rgb.image.copy(), app.drive.depth.image.copy()
    click(app.drive.forward)
    p = app.state.pose
    assert app.state.step == 1 and app.drive.step == 1
    assert math.hypot(p.x - FREE_START.x, p.z - (FREE_START.z - 0.25)) < 1e-6  # forward = -Z at yaw 0
    assert not app.state.obs.collided and not app.drive.collided.value
    assert len(app.state.gt_path) == 2
    assert not np.array_equal(app.drive.rgb.image, rgb_before)
    assert not np.array_equal(app.drive.depth.image, depth_before)
    assert app.drive.rgb.image.shape[1] >= 256  # upscaled for display
    np.testing.assert_allclose(app.frustum.position, app.state.camera_matrix()[:3, 3])


def test_turns_change_yaw_by_ten_degrees(app: RnrVizApp) -> None:
    click(app.drive.turn_left)
    assert app.state.pose.yaw == pytest.approx(math.radians(10.0))
    click(app.drive.turn_right)
    click(app.drive.turn_right)
    assert app.state.pose.yaw == pytest.approx(wrap_angle(math.radians(-10.0)))
    assert (app.state.pose.x, app.state.pose.z) == pytest.approx((FREE_START.x, FREE_START.z))
    assert app.state.step == 3 and app.drive.step == 3
    assert app.state.actions == [Action.TURN_LEFT, Action.TURN_RIGHT, Action.TURN_RIGHT]


def test_wall_collision_is_flagged(app: RnrVizApp) -> None:
    app.reset(Pose2D(2.0, 0.3, 0.0))  # 0.3 m from the z = 0 wall, facing it
    for _ in range(3):
        app.act(Action.MOVE_FORWARD)
    assert app.state.obs.collided and app.drive.collided.value
    assert app.state.num_collisions >= 1
    assert app.state.pose.z >= 0.1 - 1e-6  # the body stays off the wall


def test_reset_button_clears_history(app: RnrVizApp) -> None:
    for action in (Action.MOVE_FORWARD, Action.TURN_LEFT, Action.MOVE_FORWARD):
        app.act(action)
    click(app.drive.reset)
    assert app.state.step == 0 and app.drive.step == 0
    assert app.state.pose == FREE_START and app.state.gt_path == [FREE_START]


def test_view_settings_toggle_ceiling(app: RnrVizApp) -> None:
    assert app.ceiling_handle is not None and not app.ceiling_handle.visible
    app.view.show_ceiling.value = True  # fires on_update as a browser edit would
    assert app.state.settings.show_ceiling and app.ceiling_handle.visible


def test_scene_split_keeps_every_face(box_room: SceneMesh) -> None:
    glbs = scene_to_glbs(box_room)
    assert glbs.body[:4] == b"glTF" and glbs.ceiling is not None and glbs.ceiling[:4] == b"glTF"
    assert glbs.num_ceiling_faces == 2  # the box room's ceiling quad; the 0.8 m obstacle top stays
    assert glbs.num_body_faces + glbs.num_ceiling_faces == box_room.num_faces
    assert ceiling_mask(box_room).sum() == 2


def test_path_segments_cover_the_trajectory() -> None:
    poses = [Pose2D(0.0, 0.0, 0.0), Pose2D(0.0, -0.25, 0.0), Pose2D(0.1, -0.5, 0.3)]
    seg = scene_nodes.path_segments(poses, y=0.03)
    assert seg.shape == (2, 2, 3)
    np.testing.assert_allclose(seg[1, 1], [0.1, 0.03, -0.5], atol=1e-6)
    assert scene_nodes.path_segments(poses[:1], y=0.0).shape == (1, 2, 3)
    with pytest.raises(ValueError):
        scene_nodes.path_segments([], y=0.0)


def test_scene_file_is_loaded_through_mesh_io(box_room: SceneMesh, tmp_path: Path) -> None:
    path = save_scene_glb(box_room, tmp_path / "box.glb")
    a = build_app(AppConfig(scene=path, port=0))
    try:
        assert a.state.scene.num_faces == box_room.num_faces
        a.act(Action.TURN_LEFT)
        assert a.drive.step == 1
    finally:
        a.stop()


def test_missing_scene_is_a_clear_error(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    missing = tmp_path / "nope.glb"
    with pytest.raises(SceneFileError, match="scene file not found"):
        build_app(AppConfig(scene=missing, port=0))
    assert main(["--scene", str(missing), "--port", "0"]) == 2
    err = capsys.readouterr().err
    assert "nope.glb" in err and "Traceback" not in err


def test_cli_exit_code_for_missing_scene(tmp_path: Path) -> None:
    proc = subprocess.run([sys.executable, str(REPO / "app.py"), "--scene", str(tmp_path / "x.glb")],
                          capture_output=True, text=True, timeout=60, cwd=REPO)
    assert proc.returncode == 2
    assert "scene file not found" in proc.stderr and "Traceback" not in proc.stderr
