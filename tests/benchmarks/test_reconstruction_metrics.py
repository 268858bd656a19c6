"""Metrics and the reprojection baseline of the reconstruction benchmark."""

import numpy as np

from rnr_viz.benchmarks.reconstruction import depth_mae, nearest_frame, psnr, reproject
from rnr_viz.geometry.camera import Intrinsics
from rnr_viz.geometry.transforms import Pose2D
from rnr_viz.scene.renderer import Renderer


def test_psnr_and_depth_mae_by_hand():
    a = np.zeros((4, 4, 3))
    assert psnr(a + 0.1, a) == np.float64(10 * np.log10(1 / 0.01))
    gt = np.array([[0.0, 2.0], [3.0, 4.0]])
    assert depth_mae(np.array([[9.0, 2.5], [3.0, 3.0]]), gt) == (0.5 + 0.0 + 1.0) / 3  # invalid GT ignored


def test_reprojection_to_the_same_pose_is_identity_and_moves_correctly(box_room):
    K = Intrinsics.from_hfov(64, 64)
    r = Renderer(box_room, K)
    p0, p1 = Pose2D(2.0, 4.0, 0.0), Pose2D(2.1, 3.8, 0.1)
    o0, o1 = r.render(p0.camera_matrix()), r.render(p1.camera_matrix())
    rgb0 = o0.rgb.astype(np.float32) / 255
    same_rgb, same_d = reproject(rgb0, o0.depth, p0.camera_matrix(), p0.camera_matrix(), K)
    # 2x2 splatting moves depth edges by up to a pixel; everywhere else the identity warp is exact
    assert np.mean(np.abs(same_d - o0.depth) < 1e-4) > 0.85
    assert np.median(np.abs(same_rgb - rgb0)) <= 1 / 255 + 1e-6
    warped_rgb, warped_d = reproject(rgb0, o0.depth, p0.camera_matrix(), p1.camera_matrix(), K)
    # the warp predicts the new view's depth far better than the unwarped frame does
    assert depth_mae(warped_d, o1.depth) < 0.5 * depth_mae(o0.depth, o1.depth)


def test_nearest_frame():
    poses = np.array([[0, 0, 0], [1, 0, 0], [1, 0, 3.0]])
    assert nearest_frame(poses, np.array([0.9, 0.1, 0.1])) == 1
    assert nearest_frame(poses, np.array([1.0, 0.0, 3.1])) == 2
