"""Encoder shapes/norms, F_reg on hand-made inputs, F_map equation."""

import math

import numpy as np
import torch

from rnr_viz.geometry.camera import Intrinsics
from rnr_viz.geometry.transforms import Pose2D, pose2d_to_cam_torch
from rnr_viz.model.configs import EncoderConfig
from rnr_viz.model.encoder import Encoder
from rnr_viz.model.registration import fuse, fuse_frame, register_frame


def test_encoder_shape_and_unit_norm():
    torch.manual_seed(0)
    enc = Encoder(EncoderConfig())
    f = enc(torch.rand(2, 3, 32, 32), torch.rand(2, 32, 32) * 5)
    assert f.shape == (2, 32, 16, 16)
    assert torch.allclose(f.norm(dim=1), torch.ones(2, 16, 16), atol=1e-5)
    fb = enc(torch.rand(2, 3, 32, 32, generator=torch.Generator().manual_seed(1)),
             torch.rand(2, 32, 32, generator=torch.Generator().manual_seed(2)) * 5, bf16=True)
    f32 = enc(torch.rand(2, 3, 32, 32, generator=torch.Generator().manual_seed(1)),
              torch.rand(2, 32, 32, generator=torch.Generator().manual_seed(2)) * 5)
    assert fb.dtype == torch.float32 and torch.allclose(fb.norm(dim=1), torch.ones(2, 16, 16), atol=1e-5)
    assert float((fb * f32).sum(1).min().detach()) > 0.98 and not torch.equal(fb, f32)  # opt-in bf16: close, not equal


def _identity_cam(n: int = 1) -> torch.Tensor:
    return pose2d_to_cam_torch(torch.zeros(n, 3))


def test_point_lands_in_known_cell():
    # 2x2 feature image, camera at origin looking along -Z_m; pixel (0,0) at depth 2 m.
    K = Intrinsics.from_hfov(2, 2)  # fx = 1, rays (+-0.5, +-0.5, 1)
    feat = torch.zeros(1, 3, 2, 2)
    feat[0, :, 0, 0] = torch.tensor([1.0, 2.0, 3.0])
    depth = torch.zeros(1, 2, 2)
    depth[0, 0, 0] = 2.0
    m, n = register_frame(feat, depth, K, _identity_cam(), cells=16, cell_size=0.25)
    # camera x = -0.5*2 = -1 -> map x = -1 (R_map_cam diag(1,-1,-1)); camera z = 2 -> map z = -2
    row, col = round(-2.0 / 0.25) + 8, round(-1.0 / 0.25) + 8
    assert n.sum() == 1 and n[0, row, col] == 1
    assert torch.equal(m[0, :, row, col], torch.tensor([1.0, 2.0, 3.0]))


def test_two_pixels_average_and_invalid_ignored():
    K = Intrinsics.from_hfov(2, 2)
    feat = torch.zeros(1, 2, 2, 2)
    feat[0, :, 0, 0] = torch.tensor([1.0, 0.0])
    feat[0, :, 1, 0] = torch.tensor([0.0, 3.0])  # same column, other image row -> same (x, z)
    feat[0, :, 0, 1] = 7.0
    feat[0, :, 1, 1] = 9.0
    depth = torch.tensor([[[2.0, 0.0], [2.0, float("nan")]]])
    m, n = register_frame(feat, depth, K, _identity_cam(), cells=16, cell_size=0.25)
    assert n.sum() == 2
    row, col = 0 + 8 - 8, 4  # z = -2 -> row 0, x = -1 -> col 4
    assert n[0, row, col] == 2
    assert torch.allclose(m[0, :, row, col], torch.tensor([0.5, 1.5]))
    # depth >= max_depth is not registered either; points outside the map are dropped
    m2, n2 = register_frame(feat, torch.full((1, 2, 2), 10.0), K, _identity_cam(), cells=16, cell_size=0.25)
    assert n2.sum() == 0 and m2.abs().sum() == 0
    _, n3 = register_frame(feat, torch.full((1, 2, 2), 5.0), K, _identity_cam(), cells=16, cell_size=0.25)
    assert n3.sum() == 0  # z = -5 m is outside a 4 m map


def test_register_pose_rotation_matches_numpy_pose():
    K = Intrinsics.from_hfov(4, 4)
    pose = Pose2D(0.5, -0.25, math.radians(90))
    feat = torch.ones(1, 1, 4, 4)
    depth = torch.full((1, 4, 4), 1.0)
    _, n = register_frame(feat, depth, K, pose2d_to_cam_torch(torch.from_numpy(pose.as_array()[None].astype(np.float32))),
                          cells=32, cell_size=0.25)
    # the forward direction of yaw 90 deg is -X: all points lie at x ~ 0.5 - 1 = -0.5
    cols = n[0].sum(0).nonzero().squeeze(1)
    assert set(cols.tolist()) == {round(-0.5 / 0.25) + 16}
    assert int(n.sum()) == 16


def test_fuse_equals_fmap_equation():
    g = torch.Generator().manual_seed(0)
    m0, ml = torch.randn(3, 4, 4, generator=g), torch.randn(3, 4, 4, generator=g)
    n0 = torch.tensor([[0, 1, 2, 0], [3, 0, 0, 1], [0, 0, 0, 0], [5, 5, 0, 1]], dtype=torch.float32)
    nl = torch.tensor([[0, 2, 0, 1], [1, 0, 4, 0], [0, 0, 0, 0], [0, 1, 0, 1]], dtype=torch.float32)
    m0 = m0 * (n0 > 0)
    ml = ml * (nl > 0)
    m, n = fuse(m0, n0, ml, nl)
    assert torch.equal(n, n0 + nl)
    for r in range(4):
        for c in range(4):
            tot = n0[r, c] + nl[r, c]
            exp = (ml[:, r, c] * nl[r, c] + m0[:, r, c] * n0[r, c]) / tot if tot > 0 else torch.zeros(3)
            assert torch.allclose(m[:, r, c], exp, atol=1e-6)
    assert (n[2] == 0).all() and (m[:, 2] == 0).all()  # never-seen cells: count 0, value 0


def test_joint_registration_equals_sequential_fuse():
    g = torch.Generator().manual_seed(1)
    K = Intrinsics.from_hfov(8, 8)
    feat = torch.randn(3, 4, 8, 8, generator=g, requires_grad=True)
    depth = torch.rand(3, 8, 8, generator=g) * 3 + 0.5
    poses = torch.tensor([[0, 0, 0], [0.3, -0.2, 0.4], [-0.5, 0.1, -1.0]])
    T = pose2d_to_cam_torch(poses)
    lm, lc = register_frame(feat, depth, K, T, cells=32)
    m, n = lm[0], lc[0]
    for i in (1, 2):
        m, n = fuse(m, n, lm[i], lc[i])
    jm, jn = register_frame(feat, depth, K, T, cells=32, map_ids=torch.zeros(3, dtype=torch.long), num_maps=1)
    assert torch.equal(jn[0], n)
    assert torch.allclose(jm[0], m, atol=1e-6)
    jm.sum().backward()  # differentiable w.r.t. the features
    assert feat.grad is not None and feat.grad.abs().sum() > 0


def test_sparse_fuse_frame_equals_dense_register_and_fuse():
    g = torch.Generator().manual_seed(2)
    K = Intrinsics.from_hfov(8, 8)
    feat = torch.randn(3, 4, 8, 8, generator=g)
    depth = torch.rand(3, 8, 8, generator=g) * 3 + 0.5
    depth[1, :2] = 0.0  # invalid pixels
    depth[2, 3, 3] = 50.0  # beyond max_depth
    T = pose2d_to_cam_torch(torch.tensor([[0, 0, 0], [0.3, -0.2, 0.4], [-0.5, 0.1, -1.0]]))
    m, n = torch.zeros(4, 32, 32), torch.zeros(32, 32)
    sm, sn = m, n
    for i in range(3):
        lm, lc = register_frame(feat[i : i + 1], depth[i : i + 1], K, T[i : i + 1], cells=32)
        m, n = fuse(m, n, lm[0], lc[0])
        old, before = sm, sm.clone()
        sm, sn = fuse_frame(sm, sn, feat[i], depth[i], K, T[i])
        assert torch.equal(old, before) and not torch.equal(sm, before)  # a new state; the old one is untouched
    assert torch.equal(sn, n)
    assert torch.allclose(sm, m, atol=1e-6) and bool((sm[:, n == 0] == 0).all())
    # inputs untouched (states are kept by the app's timeline); a frame with no valid depth changes nothing
    m2, n2 = fuse_frame(sm, sn, feat[0], torch.zeros(8, 8), K, T[0])
    assert torch.equal(m2, sm) and torch.equal(n2, sn) and m2 is not sm


def test_pixel_height_matches_unprojection_and_camera_mount():
    from rnr_viz.geometry.camera import depth_to_points
    from rnr_viz.geometry.transforms import T_agent_cam
    from rnr_viz.model.encoder import pixel_height

    K = Intrinsics.from_hfov(12, 16, 90.0)
    depth = np.random.default_rng(0).uniform(0.5, 6.0, (12, 16))
    p_cam = depth_to_points(K, depth).reshape(-1, 3)
    p_agent = p_cam @ T_agent_cam(1.25)[:3, :3].T + T_agent_cam(1.25)[:3, 3]
    h = pixel_height(torch.from_numpy(depth)[None], 90.0, 1.25)[0].numpy()
    assert np.allclose(h.reshape(-1), p_agent[:, 1], atol=1e-9)  # agent +Y up, origin on the floor


def test_height_input_encoder_uses_the_height_channel():
    torch.manual_seed(0)
    enc = Encoder(EncoderConfig(height_input=True))
    assert enc.stem.in_channels == 5
    rgb = torch.rand(1, 3, 32, 32)
    depth = torch.rand(1, 32, 32) * 5 + 0.5
    f = enc(rgb, depth)
    assert f.shape == (1, 32, 16, 16) and torch.allclose(f.norm(dim=1), torch.ones(1, 16, 16), atol=1e-5)
    # the same image seen by a camera mounted higher: only the height channel changes, so must the features
    higher = Encoder(EncoderConfig(height_input=True, camera_height=2.0))
    higher.load_state_dict(enc.state_dict())
    assert not torch.allclose(higher(rgb, depth), f, atol=1e-4)
    # invalid depth gives height 0 (not the camera height): a zero-depth image is independent of the mount
    zero = torch.zeros(1, 32, 32)
    assert torch.allclose(higher(rgb, zero), enc(rgb, zero), atol=1e-6)
