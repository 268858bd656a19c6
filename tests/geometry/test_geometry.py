"""Property tests for the frames of rnr_viz.conventions: pose composition, camera round trips, grid round trips."""

import math

import numpy as np
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from rnr_viz.geometry.camera import Intrinsics, camera_rays, depth_to_points, project, unproject
from rnr_viz.geometry.grid import cell_to_map_xz, cell_to_world_xz, map_xz_to_cell, world_xz_to_cell
from rnr_viz.geometry.transforms import (
    Pose2D,
    invert_se3,
    matrix_to_quat_wxyz,
    pose2d_to_cam_torch,
    quat_wxyz_to_yaw,
    wrap_angle,
    yaw_to_quat_wxyz,
)

coord = st.floats(-50, 50, allow_nan=False)
angle = st.floats(-3 * math.pi, 3 * math.pi, allow_nan=False)
poses = st.builds(Pose2D, coord, coord, angle)


def close(a: Pose2D, b: Pose2D, tol: float = 1e-8) -> bool:
    return abs(a.x - b.x) < tol and abs(a.z - b.z) < tol and abs(wrap_angle(a.yaw - b.yaw)) < tol


@given(poses, poses, poses)
def test_composition_is_associative(a, b, c):
    assert close(a.compose(b).compose(c), a.compose(b.compose(c)), 1e-6)


@given(poses)
def test_inverse(a):
    assert close(a.compose(a.inverse()), Pose2D.identity(), 1e-7)
    assert close(a.inverse().compose(a), Pose2D.identity(), 1e-7)


@given(poses, poses)
def test_relative_to_round_trip(a, b):
    assert close(a.compose(b.relative_to(a)), b, 1e-6)


@given(poses, poses)
def test_planar_matches_4x4(a, b):
    Tab = a.to_matrix() @ b.to_matrix()
    np.testing.assert_allclose(a.compose(b).to_matrix(), Tab, atol=1e-8)


def test_forward_left_and_yaw_conventions():
    p = Pose2D(0.0, 0.0, 0.0)
    np.testing.assert_allclose(p.forward_xz(), [0.0, -1.0])  # yaw 0 looks along -Z
    q = p.compose(Pose2D.from_odometry(0.0, 1.0, 0.0))
    np.testing.assert_allclose(q.xz, [-1.0, 0.0], atol=1e-12)  # left is -X
    left = Pose2D(0.0, 0.0, math.pi / 2)  # turning left by 90 deg looks along -X
    np.testing.assert_allclose(left.forward_xz(), [-1.0, 0.0], atol=1e-12)
    # camera: OpenCV z axis = agent forward, image down = -Y (world down)
    T = left.camera_matrix(floor_y=0.3)
    np.testing.assert_allclose(T[:3, 2], [-1.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(T[:3, 1], [0.0, -1.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(T[:3, 3], [0.0, 1.55, 0.0], atol=1e-12)


@given(poses)
def test_odometry_round_trip(a):
    f, l, y = a.to_odometry()
    assert close(Pose2D.from_odometry(f, l, y), a)


@given(angle)
def test_quaternion_yaw_round_trip(yaw):
    q = yaw_to_quat_wxyz(yaw)
    assert abs(wrap_angle(quat_wxyz_to_yaw(q) - yaw)) < 1e-9
    R = Pose2D(0, 0, yaw).to_matrix()[:3, :3]
    qm = matrix_to_quat_wxyz(R)
    assert min(np.abs(qm - q).max(), np.abs(qm + q).max()) < 1e-9


@given(poses)
def test_torch_camera_matches_numpy(a):
    T = pose2d_to_cam_torch(torch.tensor([a.x, a.z, a.yaw], dtype=torch.float64)).numpy()
    np.testing.assert_allclose(T, a.camera_matrix(), atol=1e-9)


def test_torch_camera_is_differentiable():
    p = torch.tensor([0.5, -1.0, 0.3], dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(lambda q: pose2d_to_cam_torch(q), (p,))


@settings(max_examples=50)
@given(st.integers(4, 200), st.integers(4, 200), st.floats(30, 120))
def test_project_unproject_round_trip(h, w, fov):
    K = Intrinsics.from_hfov(h, w, fov)
    rng = np.random.default_rng(h * w)
    p = np.column_stack([rng.uniform(-3, 3, 50), rng.uniform(-3, 3, 50), rng.uniform(0.1, 9, 50)])
    uv, z = project(K, p)
    np.testing.assert_allclose(unproject(K, uv, z), p, rtol=1e-9, atol=1e-9)


def test_pixel_centres_and_depth_points():
    K = Intrinsics.from_hfov(128, 128, 90.0)
    assert K.fx == 64.0 and K.cx == 64.0
    rays = camera_rays(K)
    # pixel (0, 0) centre is half a pixel in from the corner; 90 deg HFOV reaches x/z = 1 at the image border
    np.testing.assert_allclose(rays[0, 0], [(0.5 - 64) / 64, (0.5 - 64) / 64, 1.0])
    pts = depth_to_points(K, np.full((128, 128), 2.0))
    assert np.allclose(pts[..., 2], 2.0)
    T = invert_se3(Pose2D(1, 2, 0.4).camera_matrix())
    np.testing.assert_allclose(T @ Pose2D(1, 2, 0.4).camera_matrix(), np.eye(4), atol=1e-12)


@given(st.floats(-15.9, 15.9), st.floats(-15.9, 15.9))
def test_map_cell_round_trip(x, z):
    rc = map_xz_to_cell(np.array([x, z]))
    centre = cell_to_map_xz(rc)
    assert np.all(np.abs(centre - [x, z]) <= 0.125 + 1e-9)  # within half a cell of its cell centre
    np.testing.assert_array_equal(map_xz_to_cell(centre), rc)


@given(poses, st.integers(0, 127), st.integers(0, 127))
def test_world_cell_round_trip(anchor, r, c):
    xz = cell_to_world_xz(np.array([r, c]), anchor)
    np.testing.assert_array_equal(world_xz_to_cell(xz, anchor), [r, c])


def test_map_orientation():
    # the anchor looks towards row 0; +X_m is +col
    assert map_xz_to_cell(np.array([0.0, -1.0])).tolist() == [60, 64]
    assert map_xz_to_cell(np.array([0.5, 0.0])).tolist() == [64, 66]
