"""The viser camera -> T_world_cam conversion, tested against our renderer with a known pose, and floor picking."""

import numpy as np
import pytest

from rnr_viz.geometry.camera import Intrinsics
from rnr_viz.geometry.transforms import Pose2D, matrix_to_quat_wxyz
from rnr_viz.scene.renderer import Renderer
from rnr_viz.scene.simulator import Simulator
from rnr_viz.scene.types import SceneMesh
from rnr_viz.viewer.camera import CameraState, floor_hit, heading_of, quat_wxyz_to_matrix, viser_to_T_world_cam


def test_quaternion_roundtrip() -> None:
    rng = np.random.default_rng(0)
    for _ in range(20):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        R = quat_wxyz_to_matrix(q)
        np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
        np.testing.assert_allclose(quat_wxyz_to_matrix(matrix_to_quat_wxyz(R)), R, atol=1e-9)


def test_viser_camera_renders_the_agents_view(box_room: SceneMesh) -> None:
    """A browser camera placed at the agent's camera (wxyz / position as viser reports them) renders its image."""
    sim = Simulator(box_room)
    pose = Pose2D(2.8, 4.0, 0.4)
    obs = sim.reset(pose)
    T = pose.camera_matrix(box_room.floor_y, sim.cfg.camera_height)
    wxyz, position = matrix_to_quat_wxyz(T[:3, :3]), T[:3, 3]
    cam = CameraState(viser_to_T_world_cam(wxyz, position), fov_rad=np.pi / 2, aspect=1.0)
    K = cam.intrinsics(128)
    assert K == Intrinsics.from_hfov(128, 128, 90.0)
    out = Renderer(box_room, K).render(cam.T_world_cam)
    np.testing.assert_array_equal(out.rgb, obs.rgb)
    # the OpenCV look direction +Z_cam is the agent's forward
    np.testing.assert_allclose(cam.T_world_cam[:3, 2][[0, 2]], pose.forward_xz(), atol=1e-9)
    assert cam.intrinsics(32, max_width=20).width == 20


def test_floor_hit_plane_scene_and_skips(box_room: SceneMesh) -> None:
    r = Renderer(box_room, Intrinsics.from_hfov(8, 8))
    p = floor_hit(np.array([3.0, 2.0, 3.0]), np.array([0.0, -1.0, -0.5]), 0.0, r)
    assert p is not None and p[1] == pytest.approx(0.0, abs=1e-3) and p[2] == pytest.approx(2.0, abs=1e-3)
    assert floor_hit(np.array([3.0, 5.0, 3.0]), np.array([0.0, -1.0, 0.0]), 0.0, r) is None  # the ceiling first
    p2 = floor_hit(np.array([3.0, 5.0, 3.0]), np.array([0.0, -1.0, 0.0]), 0.0, r, skip_above=2.3)
    assert p2 is not None and p2[1] == pytest.approx(0.0, abs=1e-3)
    assert floor_hit(np.array([0.0, 1.0, 0.0]), np.array([0.0, 1.0, 0.0]), 0.0) is None
    assert heading_of(np.array([0.0, -1.0, -1.0])) == pytest.approx(0.0)
    assert heading_of(np.array([-1.0, 0.0, 0.0])) == pytest.approx(np.pi / 2)  # facing -X: turned left
