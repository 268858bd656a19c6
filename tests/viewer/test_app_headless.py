"""Headless tests of the viser app: build on port 0, drive every control's callback, check AppState and handles."""

import math
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from rnr_viz.geometry.transforms import Pose2D, wrap_angle
from rnr_viz.scene.mesh_io import save_scene_glb
from rnr_viz.scene.types import Action, SceneMesh
from rnr_viz.viewer import scene_nodes
from rnr_viz.viewer.app import AppConfig, build_app, main
from rnr_viz.viewer.controller import RnrVizApp
from rnr_viz.viewer.localization import QueryLocalizer
from rnr_viz.viewer.mesh_view import ceiling_mask, scene_to_glbs
from rnr_viz.viewer.query_image import encode_png
from rnr_viz.viewer.scenes import SceneFileError

from viewertools import FREE_START, click

REPO = Path(__file__).resolve().parents[2]


def wait_for(pred, timeout_s: float = 10.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if pred():
            return True
        time.sleep(0.02)
    return bool(pred())


def test_build_returns_running_server(app: RnrVizApp) -> None:
    assert app.port > 0 and app.url == f"http://127.0.0.1:{app.port}"
    assert app.state.step == 0 and app.drive.step == 0
    assert app.state.gt_path == [FREE_START]
    assert app.state.session.agent_name == "manual"
    assert app.images.goal.image is not None


def test_forward_moves_quarter_metre_and_updates_panels(app: RnrVizApp) -> None:
    rgb_before, pca_before = app.images.rgb_pair.image.copy(), app.images.pca.image.copy()
    click(app.drive.forward)
    p = app.state.pose
    assert app.state.step == 1 and app.drive.step == 1
    assert math.hypot(p.x - FREE_START.x, p.z - (FREE_START.z - 0.25)) < 1e-6  # forward = -Z at yaw 0
    assert not app.drive.collided.value
    assert not np.array_equal(app.images.rgb_pair.image, rgb_before)
    assert not np.array_equal(app.images.pca.image, pca_before)  # the map grew
    np.testing.assert_allclose(app.frustum.position, app.state.camera_matrix()[:3, 3])
    rec = app.state.live
    assert rec.odom_pose == pytest.approx(rec.gt_pose)  # noise off: odometry is exact
    assert app.state.session.mapper.frames == 2


def test_turns_and_collision(app: RnrVizApp) -> None:
    click(app.drive.turn_left)
    assert app.state.pose.yaw == pytest.approx(math.radians(10.0))
    click(app.drive.turn_right)
    click(app.drive.turn_right)
    assert app.state.pose.yaw == pytest.approx(wrap_angle(math.radians(-10.0)))
    assert [r.action for r in app.state.session.recording.records[1:]] == [2, 3, 3]
    app.reset(Pose2D(2.0, 0.3, 0.0))  # 0.3 m from the z = 0 wall, facing it
    for _ in range(3):
        app.act(Action.MOVE_FORWARD)
    assert app.state.live.collided and app.drive.collided.value


def test_restart_clears_history(app: RnrVizApp) -> None:
    for action in (Action.MOVE_FORWARD, Action.TURN_LEFT):
        app.act(action)
    click(app.episode_panel.restart)
    assert app.state.step == 0 and app.drive.step == 0
    assert app.state.gt_path == [app.state.session.episode.start]


def test_oracle_step_and_play(app: RnrVizApp) -> None:
    app.episode_panel.agent.value = "oracle"  # fires on_update like a browser edit
    assert app.state.session.agent_name == "oracle"
    assert all(box.disabled for box in app.episode_panel.ablations.values())  # the oracle has no ablations
    click(app.episode_panel.step)
    assert app.state.step == 1 and app.drive.step == 1
    app.episode_panel.speed.value = 30.0
    assert app.state.speed_sps == 30.0
    click(app.episode_panel.play)
    assert wait_for(lambda: app.state.session.done or app.state.step >= 4)
    click(app.episode_panel.pause)
    assert not app.state.playing
    with app.state.lock:
        n = app.state.step
    time.sleep(0.2)
    assert app.state.step == n  # paused
    app.play_step()  # the play loop's step that lost the race with Pause: not taken
    assert app.state.step == n


def test_oracle_reaches_goal_and_counts_sr(app: RnrVizApp) -> None:
    app.select_agent("oracle")
    for _ in range(200):
        if app.state.session.done:
            break
        app.step_once()
    assert app.state.session.done
    assert app.state.session.summary.mean("success_nrns") == 1.0
    assert "SR 100 %" in app.stats.numbers.content
    # the chart holds every step: step, distance to goal (falling to the goal), drift, tracking error (no tracker: NaN)
    steps, dist, drift, est = app.stats.plot.data
    n = len(app.state.session.recording.records)
    assert steps.tolist() == [float(r.step) for r in app.state.session.recording.records] and len(dist) == n
    assert dist[-1] < min(1.0, dist[0]) and np.allclose(drift, 0.0) and np.isnan(est).all()


def test_manual_play_and_unavailable_agent_notify(app: RnrVizApp) -> None:
    click(app.episode_panel.play)
    assert not app.state.playing and app.notifications[-1][0] == "Manual agent"
    app.select_agent("no_such_agent")
    assert app.state.session.agent_name == "manual" and "unavailable" in app.notifications[-1][0]
    from rnr_viz.viewer.agents import unavailable_reason

    if unavailable_reason("rnr") is None and not (REPO / "rnr_viz" / "weights" / "autoencoder.pt").is_file():
        app.episode_panel.agent.value = "rnr"  # registered, but its weights are missing
        assert app.notifications[-1][0] == "Cannot start the episode" and "could not be built" in app.notifications[-1][1]
        assert app.state.session.agent_name == "manual" and app.episode_panel.agent.value == "manual"


def test_episode_picker_and_noise(app: RnrVizApp) -> None:
    first = app.state.session.episode
    app.episode_panel.index.value = 3
    assert app.state.session.episode.episode_id == "random_3" and app.state.session.episode != first
    app.episode_panel.split.value = "straight_hard"  # the box room has no test episodes
    assert app.notifications[-1][0] == "No episodes" and app.state.split == "random"
    app.episode_panel.actuation_noise.value = True
    app.episode_panel.odometry_noise.value = True
    assert app.state.sim.noise == (True, True)
    for _ in range(4):
        app.act(Action.MOVE_FORWARD)
    rec = app.state.live
    assert math.dist(rec.odom_pose.xz, rec.gt_pose.xz) > 1e-4  # noisy odometry drifts from the ground truth


def test_view_settings_toggle_layers(app: RnrVizApp) -> None:
    assert app.ceiling_handle is not None and not app.ceiling_handle.visible
    app.view.show_ceiling.value = True
    assert app.state.settings.show_ceiling and app.ceiling_handle.visible
    app.view.boxes["show_latent_layer"].value = False
    assert not app.state.settings.show_latent_layer
    assert not app.server.scene._handle_from_node_name[scene_nodes.MAP_LATENT].visible


def test_timeline_shows_earlier_step(app: RnrVizApp) -> None:
    for _ in range(3):
        app.act(Action.MOVE_FORWARD)
    live_rgb = app.images.rgb_pair.image.copy()
    app.timeline.slider.value = 1
    assert app.state.view_index == 1 and app.drive.step == 1
    assert not np.array_equal(app.images.rgb_pair.image[:, :128], live_rgb[:, :128])
    app.timeline.follow.value = True
    assert app.state.view_index is None and app.drive.step == 3


def test_export_and_replay_roundtrip(app: RnrVizApp, tmp_path: Path) -> None:
    for a in (Action.MOVE_FORWARD, Action.TURN_LEFT, Action.MOVE_FORWARD):
        app.act(a)
    path = app.save_default(tmp_path / "ep.npz")
    app.reset(FREE_START)
    app.load_recording("ep.npz", path.read_bytes(), None)
    recs = app.state.session.recording.records
    assert [r.step for r in recs] == [0, 1, 2, 3] and app.state.view_index == 0
    app.show_step(3)
    assert app.drive.step == 3
    app.load_recording("x.npz", b"not a zip", None)
    assert app.notifications[-1][0] == "Not a recording"


def _rgbd_png(app: RnrVizApp) -> bytes:
    rgb, depth = app.state.sim.observe(FREE_START)
    alpha = np.clip(depth / 10.0 * 255, 1, 255).astype(np.uint8)
    return encode_png(np.concatenate([rgb, alpha[..., None]], -1))


def test_query_upload_localizes_and_bad_uploads_notify(app: RnrVizApp) -> None:
    for _ in range(3):
        app.act(Action.TURN_LEFT)
    before = app.images.query_heatmap.image.copy()
    app.upload_query("q.png", _rgbd_png(app), None)
    assert app.state.query.result is not None
    assert app.state.query.result.heatmap.shape == (128, 128)
    assert 0 <= app.state.query.result.peak < 3 and "**Localized**" in app.query.status.content
    assert not np.array_equal(app.images.query_heatmap.image, before)
    app.upload_query("notes.txt", b"hello", None)
    assert app.notifications[-1][0] == "Query image rejected"
    app.upload_query("gray.png", encode_png(np.full((64, 96), 120, np.uint8)), None)
    assert app.notifications[-2][0] == "Query image adjusted" and "grayscale" in app.notifications[-2][1]
    assert "centre-cropped" in app.notifications[-2][1]


def test_a_query_that_cannot_be_localized_says_why(app: RnrVizApp, monkeypatch: pytest.MonkeyPatch) -> None:
    def refuse(*_args, **_kwargs):
        raise ValueError("the map is empty: take a few steps before localizing")

    app.upload_query("q.png", _rgbd_png(app), None)
    monkeypatch.setattr(app.localizer, "localize", refuse)
    app.localize_query(None)
    assert app.notifications[-1][0] == "Not localized" and "map is empty" in app.notifications[-1][1]
    assert app.query.status.content.startswith("**Not localized:**")  # not left at "Localizing..."


def test_missing_localizer_gives_clear_notice(app: RnrVizApp) -> None:
    app.localizer, app.localizer_note = None, "localizer weights not found at /x/localizer.pt"
    app.upload_query("q.png", _rgbd_png(app), None)
    assert app.notifications[-1][0] == "Localizer unavailable" and "/x/localizer.pt" in app.notifications[-1][1]


class _Click:
    def __init__(self, origin, direction):
        self.ray_origin, self.ray_direction, self.client = origin, direction, None


def test_floor_click_captures_query_and_sets_goal(app: RnrVizApp) -> None:
    app.query.click_capture.value = True
    target = np.array([3.0, 0.0, 2.5])
    origin = np.array([3.0, 3.0, 3.5])
    app.on_scene_click(_Click(tuple(origin), tuple(target - origin)))
    pose = app.state.query.pose_world
    assert pose is not None and (pose.x, pose.z) == pytest.approx((3.0, 2.5), abs=1e-3)
    assert pose.yaw == pytest.approx(0.0, abs=1e-6)  # the ray runs along -Z: yaw 0
    assert app.state.query.image.depth is not None
    click(app.query.as_goal)
    ep = app.state.session.episode
    assert ep.episode_id == "query_goal" and (ep.goal.x, ep.goal.z) == pytest.approx((3.0, 2.5), abs=1e-3)
    app.on_scene_click(_Click((3.0, 1.0, 3.0), (0.0, 1.0, 0.0)))  # pointing up: no floor
    assert app.notifications[-1][0] == "No floor there"


def test_map_render_worker_fills_the_render_half(app: RnrVizApp) -> None:
    app.act(Action.MOVE_FORWARD)
    assert app.render_worker.idle(20.0)
    assert app.map_render_for(1) is not None
    right = app.images.rgb_pair.image[:, -100:]
    assert right.std() > 0  # the untrained decoder still renders something other than the blank grey


def test_scene_split_keeps_every_face(box_room: SceneMesh) -> None:
    glbs = scene_to_glbs(box_room)
    assert glbs.body[:4] == b"glTF" and glbs.ceiling is not None
    assert glbs.num_body_faces + glbs.num_ceiling_faces == box_room.num_faces
    assert ceiling_mask(box_room).sum() == 2


def test_path_segments_cover_the_trajectory() -> None:
    poses = [Pose2D(0.0, 0.0, 0.0), Pose2D(0.0, -0.25, 0.0), Pose2D(0.1, -0.5, 0.3)]
    seg = scene_nodes.path_segments(poses, y=0.03)
    assert seg.shape == (2, 2, 3)
    np.testing.assert_allclose(seg[1, 1], [0.1, 0.03, -0.5], atol=1e-6)
    with pytest.raises(ValueError):
        scene_nodes.path_segments([], y=0.0)


def test_scene_file_is_loaded_and_missing_is_clear(box_room: SceneMesh, rnr_model, tmp_path: Path,
                                                     capsys: pytest.CaptureFixture[str]) -> None:
    path = save_scene_glb(box_room, tmp_path / "box.glb")
    a = build_app(AppConfig(scene=path, port=0, agent="manual", episodes=tmp_path / "none.json.gz"), model=rnr_model)
    try:
        assert a.state.scene.num_faces == box_room.num_faces and a.scene_key == "cli/box"
        a.act(Action.TURN_LEFT)
        assert a.drive.step == 1
    finally:
        a.stop()
    missing = tmp_path / "nope.glb"
    with pytest.raises(SceneFileError, match="scene file not found"):
        build_app(AppConfig(scene=missing, port=0), model=rnr_model)
    assert main(["--scene", str(missing), "--port", "0"]) == 2
    err = capsys.readouterr().err
    assert "nope.glb" in err and "Traceback" not in err


def test_cli_errors_for_missing_files(tmp_path: Path) -> None:
    for args, msg in ((["--scene", str(tmp_path / "x.glb")], "scene file not found"),
                      (["--episode", str(tmp_path / "r.npz")], "episode recording not found"),
                      (["--weights", str(tmp_path / "w.pt")], "checkpoint not found")):
        proc = subprocess.run([sys.executable, str(REPO / "app.py"), *args, "--port", "0"], capture_output=True,
                              text=True, timeout=60, cwd=REPO)
        assert proc.returncode == 2, proc.stderr
        assert msg in proc.stderr and "Traceback" not in proc.stderr


def test_scene_picker_switches_and_bad_scene_notifies(app: RnrVizApp, box_room: SceneMesh, tmp_path: Path) -> None:
    from rnr_viz.viewer.app import switch_scene
    from rnr_viz.viewer.scenes import SceneEntry

    path = save_scene_glb(box_room, tmp_path / "box2.glb")
    app.scenes["cli/box2"] = SceneEntry("cli/box2", path)
    old_sim = app.state.sim
    switch_scene(app, "cli/box2")
    assert app.scene_key == "cli/box2" and app.state.sim is not old_sim and app.state.session.sim is app.state.sim
    assert app.state.step == 0 and app.state.session.episode is not None
    app.act(Action.TURN_LEFT)
    assert app.drive.step == 1
    app.scenes["cli/missing"] = SceneEntry("cli/missing", tmp_path / "missing.glb")
    app.select_scene("cli/missing")
    assert wait_for(lambda: any(n[0] == "Scene not loaded" for n in app.notifications))
    assert app.scene_key == "cli/box2" and "scene file not found" in app.notifications[-1][1]


def test_episode_flag_replays_in_the_recorded_scene(box_room: SceneMesh, rnr_model, tmp_path: Path) -> None:
    scene = save_scene_glb(box_room, tmp_path / "box.glb")
    cfg = AppConfig(scene=scene, port=0, agent="manual", episodes=tmp_path / "none.json.gz")
    a = build_app(cfg, model=rnr_model)
    try:
        a.reset(FREE_START)
        for act in (Action.MOVE_FORWARD, Action.MOVE_FORWARD):
            a.act(act)
        rec_path = a.save_default(tmp_path / "rec.npz")
    finally:
        a.stop()
    b = build_app(AppConfig(episode=rec_path, port=0, agent="manual", episodes=tmp_path / "none.json.gz"),
                  model=rnr_model)
    try:
        assert b.scene_key == "cli/box" and b.state.view_index == 0
        assert len(b.state.session.recording.records) == 3 and b.state.session.done
        b.show_step(2)
        assert b.drive.step == 2
    finally:
        b.stop()


def test_compile_flag_compiles_the_field_in_the_background(box_room: SceneMesh, tmp_path: Path) -> None:
    import threading

    from rnr_viz.model.rnr_map import RNRMap

    model = RNRMap().eval()
    started = threading.Event()
    model.renderer.compile_field = lambda: started.set() or True  # the real compile is tested in tests/model
    a = build_app(AppConfig(port=0, agent="manual", compile=True, episodes=tmp_path / "none.json.gz"),
                  scene=box_room, model=model)
    try:
        assert started.wait(10.0)
        assert any("compiling the decoder field" in n for n in a.notes)
    finally:
        a.stop()


def test_query_localizer_verifies_the_heatmaps_peaks_by_rendering(app: RnrVizApp) -> None:
    """The app's localizer render-checks F_loc's peaks and searches the pose by rendering; without the check it
    returns the argmax's position."""
    for _ in range(3):
        app.act(Action.TURN_LEFT)
    rgb, depth = app.state.sim.observe(FREE_START)
    state, K = app.state.session.mapper.state, app.state.sim.intrinsics
    assert app.localizer.verify
    checked = app.localizer.localize(state, rgb, depth, K)
    plain = QueryLocalizer(app.localizer.model, app.localizer.localizer, verify=False).localize(state, rgb, depth, K)
    assert plain.peak == 0 and 0 <= checked.peak < 3
    np.testing.assert_array_equal(checked.heatmap, plain.heatmap)
    assert checked.unrefined is not None and plain.unrefined is None  # the pose search ran from the chosen peak
    if checked.peak == 0:  # the argmax kept: the search starts at its position (the heading: its best rotation)
        assert (checked.unrefined.x, checked.unrefined.z) == pytest.approx((plain.pose_map.x, plain.pose_map.z))
    reach = sum(step for step, _ in app.localizer.verify_cfg.refine_stages)
    assert abs(checked.pose_map.x - checked.unrefined.x) <= reach + 1e-9
    assert abs(checked.pose_map.z - checked.unrefined.z) <= reach + 1e-9
