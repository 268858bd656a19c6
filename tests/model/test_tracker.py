"""F_track: recovers a perturbed pose with an analytic differentiable renderer; mapper loop and skip rule."""

import math

import numpy as np
import pytest
import torch

from rnr_viz.geometry.camera import Intrinsics
from rnr_viz.geometry.transforms import Pose2D, pose2d_to_cam_torch
from rnr_viz.model.configs import DecoderConfig, RNRMapConfig
from rnr_viz.model.decoder import camera_rays_map
from rnr_viz.model.rnr_map import RNRMap
from rnr_viz.model.tracker import (OdometryCalibrator, TrackedMapper, Tracker, TrackerConfig, calibrated_track,
                                  motion_class, new_calibrator, photometric_loss)
from rnr_viz.scene.renderer import Renderer

K = Intrinsics.from_hfov(32, 32)
ROOM = (-2.0, 3.0, -3.0, 2.5)  # x0, x1, z0, z1 walls of an analytic room


def room_render(pose: torch.Tensor, pix: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Differentiable ray casting of four textured walls: (rgb (N,3), z-depth (N,))."""
    o, d = camera_rays_map(pose2d_to_cam_torch(pose), K, pix)
    x0, x1, z0, z1 = ROOM
    big = torch.full_like(d[:, 0], 1e3)
    ts = []
    for axis, plane in ((0, x0), (0, x1), (2, z0), (2, z1)):
        t = (plane - o[:, axis]) / d[:, axis]
        ts.append(torch.where(t > 0, t, big))
    t = torch.stack(ts, 1)
    tmin, wall = t.min(1)
    p = o + tmin[:, None] * d
    u = torch.where(wall < 2, p[:, 2], p[:, 0])  # coordinate along the wall
    phase = wall.float()
    rgb = torch.stack([0.5 + 0.4 * torch.sin(3.0 * u + phase), 0.5 + 0.4 * torch.cos(2.0 * u + 2 * phase),
                       0.5 + 0.3 * torch.sin(1.5 * p[:, 1] + u)], 1)
    return rgb, tmin


def test_tracking_recovers_perturbed_pose():
    true = torch.tensor([0.3, -0.2, 0.4])
    all_pix = torch.arange(32 * 32)
    gt_rgb, gt_depth = room_render(true, all_pix)
    rng = np.random.default_rng(0)
    tracker = Tracker(None, TrackerConfig(iterations=30, lr=0.02))
    for _ in range(4):
        dxz = rng.normal(size=2)
        init = true + torch.tensor([*(0.2 * dxz / np.linalg.norm(dxz)), math.radians(5.0) * rng.choice([-1, 1])],
                                   dtype=torch.float32)
        pix = tracker.sample_pixels(gt_depth.view(32, 32))
        pose, loss, info = tracker.optimise(room_render, gt_rgb[pix], gt_depth[pix], pix, init)
        e0 = float(torch.linalg.norm(init[:2] - true[:2]))
        e1 = float(torch.linalg.norm(pose[:2] - true[:2]))
        assert e1 < 0.5 * e0, (e0, e1)
        assert abs(float(pose[2] - true[2])) < math.radians(2.5)
        assert loss <= info.init_loss and loss == min(info.losses)


def test_cosine_schedule_shrinks_the_last_steps_and_still_recovers_the_pose():
    true = torch.tensor([0.3, -0.2, 0.4])
    all_pix = torch.arange(32 * 32)
    gt_rgb, gt_depth = room_render(true, all_pix)
    init = true + torch.tensor([0.14, 0.1, math.radians(-5.0)])
    out = {}
    for schedule in ("constant", "cosine"):
        tracker = Tracker(None, TrackerConfig(iterations=30, lr=0.02, lr_schedule=schedule))
        pix = tracker.sample_pixels(gt_depth.view(32, 32))
        trail = []

        def render(pose, idx, trail=trail):
            trail.append(pose.detach().clone())
            return room_render(pose, idx)

        pose, _, _ = tracker.optimise(render, gt_rgb[pix], gt_depth[pix], pix, init)
        assert float(torch.linalg.norm(pose[:2] - true[:2])) < 0.5 * float(torch.linalg.norm(init[:2] - true[:2]))
        out[schedule] = float(torch.linalg.norm(trail[-1] - trail[-2]))  # the last Adam step
    assert out["cosine"] < 0.1 * out["constant"]  # annealed: the last step is a small fraction of lr
    with pytest.raises(ValueError, match="lr_schedule"):
        Tracker(None, TrackerConfig(lr_schedule="step")).optimise(room_render, gt_rgb[:10], gt_depth[:10],
                                                                   all_pix[:10], init)


def test_tail_mean_keeps_the_mean_of_the_last_iterates_and_recovers_the_pose():
    true = torch.tensor([0.3, -0.2, 0.4])
    all_pix = torch.arange(32 * 32)
    gt_rgb, gt_depth = room_render(true, all_pix)
    init = true + torch.tensor([0.14, 0.1, math.radians(-5.0)])
    tracker = Tracker(None, TrackerConfig(iterations=30, lr=0.02, select="tail_mean", tail=4))
    pix = tracker.sample_pixels(gt_depth.view(32, 32))
    trail = []

    def render(pose, idx):
        trail.append(pose.detach().clone())
        return room_render(pose, idx)

    pose, loss, info = tracker.optimise(render, gt_rgb[pix], gt_depth[pix], pix, init)
    assert len(trail) == 30 + 1 + 1  # every iterate, then the kept mean once more for its loss
    assert torch.allclose(pose, torch.stack(trail[-5:-1]).mean(0))
    assert torch.equal(trail[-1], pose) and info.best_iter == -1
    with torch.no_grad():
        assert loss == pytest.approx(float(photometric_loss(*room_render(pose, pix), gt_rgb[pix], gt_depth[pix],
                                                            1.0, 10.0)))
    assert float(torch.linalg.norm(pose[:2] - true[:2])) < 0.5 * float(torch.linalg.norm(init[:2] - true[:2]))
    for bad in (dict(select="median"), dict(select="tail_mean", tail=0)):
        with pytest.raises(ValueError, match="select"):
            Tracker(None, TrackerConfig(**bad)).optimise(room_render, gt_rgb[:10], gt_depth[:10], all_pix[:10], init)


def test_adam_betas_reach_the_optimiser():
    """With betas (0, 0) Adam's step is exactly lr * sign(gradient) per parameter (yaw: times yaw_scale)."""
    true = torch.tensor([0.3, -0.2, 0.4])
    all_pix = torch.arange(32 * 32)
    gt_rgb, gt_depth = room_render(true, all_pix)
    tracker = Tracker(None, TrackerConfig(iterations=4, lr=0.01, yaw_scale=0.5, adam_betas=(0.0, 0.0)))
    pix = tracker.sample_pixels(gt_depth.view(32, 32))
    trail = []

    def render(pose, idx):
        trail.append(pose.detach().clone())
        return room_render(pose, idx)

    tracker.optimise(render, gt_rgb[pix], gt_depth[pix], pix, true + torch.tensor([0.1, -0.1, 0.05]))
    steps = torch.stack([b - a for a, b in zip(trail[:-1], trail[1:])]).abs()  # (4, 3)
    assert torch.allclose(steps, torch.tensor([0.01, 0.01, 0.005]).expand(4, 3), atol=1e-6)


def test_agent_frame_steps_along_the_odometry_poses_forward_and_left_axes():
    """agent_frame: Adam's sign-sized steps are lr along forward and side_scale * lr along left of the start pose."""
    true = torch.tensor([0.3, -0.2, 0.4])
    all_pix = torch.arange(32 * 32)
    gt_rgb, gt_depth = room_render(true, all_pix)
    init = true + torch.tensor([0.1, -0.1, 0.05])
    tracker = Tracker(None, TrackerConfig(iterations=4, lr=0.01, agent_frame=True, side_scale=2.0,
                                          adam_betas=(0.0, 0.0)))
    pix = tracker.sample_pixels(gt_depth.view(32, 32))
    trail = []

    def render(pose, idx):
        trail.append(pose.detach().clone())
        return room_render(pose, idx)

    tracker.optimise(render, gt_rgb[pix], gt_depth[pix], pix, init)
    start = Pose2D(*map(float, init))
    for a, b in zip(trail[:-1], trail[1:]):
        forward, left, dyaw = Pose2D(float(b[0]), float(b[1]), float(init[2])).relative_to(
            Pose2D(float(a[0]), float(a[1]), start.yaw)).to_odometry()
        assert abs(forward) == pytest.approx(0.01, abs=1e-5) and abs(left) == pytest.approx(0.02, abs=1e-5)
        assert abs(float(b[2] - a[2])) == pytest.approx(0.01, abs=1e-5)
    tracker = Tracker(None, TrackerConfig(iterations=30, lr=0.02, agent_frame=True))
    pose, _, _ = tracker.optimise(room_render, gt_rgb[pix], gt_depth[pix], pix, init)
    assert float(torch.linalg.norm(pose[:2] - true[:2])) < 0.5 * float(torch.linalg.norm(init[:2] - true[:2]))


def test_levenberg_marquardt_recovers_the_pose_and_stays_put_at_the_true_one():
    true = torch.tensor([0.3, -0.2, 0.4])
    all_pix = torch.arange(32 * 32)
    gt_rgb, gt_depth = room_render(true, all_pix)
    rng = np.random.default_rng(1)
    tracker = Tracker(None, TrackerConfig(optimizer="lm", iterations=8))
    pix = tracker.sample_pixels(gt_depth.view(32, 32))
    for _ in range(4):
        dxz = rng.normal(size=2)
        init = true + torch.tensor([*(0.1 * dxz / np.linalg.norm(dxz)), math.radians(3.0) * rng.choice([-1, 1])],
                                   dtype=torch.float32)
        pose, loss, info = tracker.optimise(room_render, gt_rgb[pix], gt_depth[pix], pix, init)
        assert float(torch.linalg.norm(pose[:2] - true[:2])) < 0.2 * float(torch.linalg.norm(init[:2] - true[:2]))
        assert abs(float(pose[2] - true[2])) < math.radians(0.6)
        assert len(info.losses) == 9 and loss == min(info.losses) <= info.init_loss
        assert loss == pytest.approx(float(photometric_loss(*room_render(pose, pix), gt_rgb[pix], gt_depth[pix],
                                                            1.0, 10.0)), rel=1e-4)
    # from the true pose the damped Gauss-Newton step is (almost) nothing: no fixed-size jitter
    pose, _, _ = tracker.optimise(room_render, gt_rgb[pix], gt_depth[pix], pix, true.clone())
    assert float(torch.linalg.norm(pose[:2] - true[:2])) < 1e-3 and abs(float(pose[2] - true[2])) < 1e-3
    with pytest.raises(ValueError, match="optimizer"):
        TrackerConfig(optimizer="sgd")
    with pytest.raises(ValueError, match="lm"):
        TrackerConfig(optimizer="lm", trim=0.2)


def test_tracker_keeps_initial_pose_when_it_is_best():
    true = torch.tensor([0.0, 0.0, 0.0])
    pix = torch.arange(0, 32 * 32, 5)
    gt_rgb, gt_depth = room_render(true, pix)
    pose, loss, info = Tracker(None, TrackerConfig(iterations=3, lr=0.05)).optimise(room_render, gt_rgb, gt_depth,
                                                                                     pix, true)
    assert info.best_iter == 0 and torch.equal(pose, true) and loss < 1e-6


def test_tracked_mapper_loop_and_skip_rule(box_room):
    torch.manual_seed(0)
    model = RNRMap(RNRMapConfig(decoder=DecoderConfig(width=16, layers=2, samples=8))).eval()
    r = Renderer(box_room, K)
    start = Pose2D(2.0, 2.0, 0.3)
    poses = [start, start.compose(Pose2D.from_odometry(0.25, 0.0, 0.0)),
             start.compose(Pose2D.from_odometry(0.25, 0.0, math.radians(10)))]
    obs = [r.render(p.camera_matrix(box_room.floor_y)) for p in poses]
    tracker = Tracker(model, TrackerConfig(pixels=50, iterations=2))
    empty = model.new_map()
    _, _, info = tracker.track(empty, obs[0].rgb, obs[0].depth, np.zeros(3))
    assert info.skipped and info.coverage == 0.0
    mapper = TrackedMapper(model, tracker)
    mapper.reset(obs[0].rgb, obs[0].depth)
    assert float((mapper.state.counts > 0).sum()) > 0
    odo = poses[1].relative_to(poses[0]).to_odometry()
    p = mapper.step(obs[1].rgb, obs[1].depth, odo)
    assert mapper.last_info is not None and not mapper.last_info.skipped
    assert math.hypot(p.x - (-0.0), p.z + 0.25) < 0.2 and mapper.steps == 1


def test_sample_pixels_respects_allowed_mask():
    depth = torch.full((32, 32), 2.0)
    depth[0, :] = 0.0  # invalid row
    allowed = torch.zeros(32 * 32, dtype=torch.bool)
    allowed[::3] = True
    pix = Tracker(None, TrackerConfig(pixels=100)).sample_pixels(depth, allowed)
    assert pix.numel() == 100 and bool(allowed[pix].all()) and bool((pix >= 32).all())
    assert Tracker(None).sample_pixels(depth, torch.zeros_like(allowed)).numel() == 0


def test_observed_only_tracking_samples_observed_cells_and_no_weight_grads(box_room):
    torch.manual_seed(0)
    model = RNRMap(RNRMapConfig(decoder=DecoderConfig(width=16, layers=2, samples=8))).eval()
    r = Renderer(box_room, K)
    start = Pose2D(2.0, 2.0, 0.3)
    nxt = start.compose(Pose2D.from_odometry(0.0, 0.0, math.radians(30)))  # half the view is new
    obs0, obs1 = (r.render(p.camera_matrix(box_room.floor_y)) for p in (start, nxt))
    mapper = TrackedMapper(model, None)
    mapper.reset(obs0.rgb, obs0.depth)
    tracker = Tracker(model, TrackerConfig(pixels=1000, iterations=2, observed_only=True))
    guess = nxt.relative_to(start).as_array()
    d1 = torch.from_numpy(obs1.depth.astype(np.float32))
    every = torch.arange(d1.numel())
    mask = tracker.observed_mask(mapper.state, d1, every, torch.tensor(guess, dtype=torch.float32), K)
    assert 0.0 < float(mask.float().mean()) < 1.0  # the turn brings unobserved space into view
    pix = tracker.sample_pixels(d1, mask)
    assert bool(mask[pix].all())
    _, _, info = tracker.track(mapper.state, obs1.rgb, obs1.depth, guess)
    assert not info.skipped and len(info.losses) == 3
    assert all(p.grad is None for p in model.parameters())  # pose-only gradients


def test_yaw_scan_starts_adam_from_the_best_offset():
    true = torch.tensor([0.3, -0.2, 0.4])
    pix = torch.arange(0, 32 * 32, 2)
    gt_rgb, gt_depth = room_render(true, pix)
    init = true + torch.tensor([0.0, 0.0, math.radians(3.0)])
    tracker = Tracker(None, TrackerConfig(iterations=0, yaw_scan_deg=(1.5, 3.0)))
    pose, loss, info = tracker.optimise(room_render, gt_rgb, gt_depth, pix, init)
    assert abs(float(pose[2] - true[2])) < 1e-5 and loss < 1e-6 < info.init_loss  # the -3 deg candidate is exact
    no_scan, _, _ = Tracker(None, TrackerConfig(iterations=0)).optimise(room_render, gt_rgb, gt_depth, pix, init)
    assert torch.equal(no_scan, init)


def test_edge_pixels_prefer_high_gradient_and_stay_valid():
    h = w = 32
    rgb = torch.zeros(h, w, 3)
    rgb[:, 16:] = 1.0  # one vertical edge at column 16
    depth = torch.full((h, w), 2.0)
    depth[:4] = 0.0  # invalid rows
    tracker = Tracker(None, TrackerConfig(pixels=40, edge_frac=0.5, edge_quantile=0.05))
    pix = tracker.sample_edge_pixels(rgb, depth)
    assert pix.numel() == 40 and pix.unique().numel() == 40
    rows, cols = pix // w, pix % w
    assert bool((rows >= 4).all())  # valid depth only
    near_edge = ((cols - 15.5).abs() <= 1.5).sum()
    assert int(near_edge) >= 20  # the edge half, plus whatever the uniform half hits


def test_min_gain_keeps_odometry_and_blend_damps():
    true = torch.tensor([0.3, -0.2, 0.4])
    all_pix = torch.arange(32 * 32)
    gt_rgb, gt_depth = room_render(true, all_pix)
    init = true + torch.tensor([0.15, -0.1, 0.05])
    pix = all_pix[::3]
    full, _, _ = Tracker(None, TrackerConfig(iterations=30, lr=0.02)).optimise(room_render, gt_rgb[pix],
                                                                              gt_depth[pix], pix, init)
    half, _, _ = Tracker(None, TrackerConfig(iterations=30, lr=0.02, blend=0.5)).optimise(
        room_render, gt_rgb[pix], gt_depth[pix], pix, init)
    assert torch.allclose(half, init + 0.5 * (full - init), atol=1e-6)
    kept, loss, info = Tracker(None, TrackerConfig(iterations=30, lr=0.02, min_gain=0.999)).optimise(
        room_render, gt_rgb[pix], gt_depth[pix], pix, init)
    assert torch.equal(kept, init) and loss == info.init_loss


def test_trimmed_loss_drops_the_worst_pixels_only():
    """trim 0 is the plain L1 sum of means; trim 0.25 on 4 pixels leaves out the one outlier, and its gradient
    reaches only the kept pixels."""
    from rnr_viz.model.tracker import photometric_loss

    gt_rgb, gt_d = torch.zeros(4, 3), torch.ones(4)
    rgb = torch.tensor([[0.1] * 3, [0.2] * 3, [0.1] * 3, [0.9] * 3], requires_grad=True)
    d = torch.tensor([1.0, 1.5, 1.0, 5.0])
    with torch.no_grad():
        plain = float(photometric_loss(rgb, d, gt_rgb, gt_d, 1.0, 10.0))
        assert math.isclose(plain, float((rgb - gt_rgb).abs().mean() + ((d - gt_d).abs() / 10).mean()), rel_tol=1e-6)
        assert math.isclose(float(photometric_loss(rgb, d, gt_rgb, gt_d, 1.0, 10.0, trim=0.0)), plain)
    trimmed = photometric_loss(rgb, d, gt_rgb, gt_d, 1.0, 10.0, trim=0.25)
    assert math.isclose(float(trimmed.detach()), (0.1 + (0.2 + 0.05) + 0.1) / 3, rel_tol=1e-6)
    (g,) = torch.autograd.grad(trimmed, [rgb])
    assert float(g[3].abs().sum()) == 0.0 and bool((g[:3] != 0).all())


def test_motion_class_from_the_reported_step():
    assert motion_class((0.25, 0.0, 0.0)) == "forward"
    assert motion_class((0.0, 0.02, math.radians(10))) == "left"
    assert motion_class((0.0, -0.02, math.radians(-10))) == "right"
    assert motion_class((0.01, 0.0, 0.0)) is None  # blocked step
    assert motion_class((0.0, 0.0, 0.0)) is None


def test_odometry_calibrator_learns_a_planted_bias_per_motion():
    rng = np.random.default_rng(0)
    bias = {"forward": np.array([0.004, -0.002, 0.0]), "left": np.array([0.002, 0.02, math.radians(0.2)]),
            "right": np.array([0.002, -0.02, 0.0])}
    nominal = {"forward": (0.25, 0.0, 0.0), "left": (0.0, 0.0, math.radians(10)), "right": (0.0, 0.0, math.radians(-10))}
    cal = OdometryCalibrator(prior_steps=5.0)
    pose, n = Pose2D(1.0, -2.0, 0.7), 95
    for i in range(3 * n):
        m = ("forward", "left", "right")[i % 3]
        true = np.asarray(nominal[m]) + rng.normal(0, [0.003, 0.003, 0.003])
        reported = tuple(true + bias[m])
        nxt = pose.compose(Pose2D.from_odometry(*true))
        cal.update(reported, pose, nxt)  # a perfect tracker: the tracked pose is the true one
        pose = nxt
    for m in ("forward", "left", "right"):
        assert cal.counts[m] == n
        np.testing.assert_allclose(cal.bias(m), -bias[m] * n / (n + 5.0), atol=1e-3)
    fixed = cal.correct((0.0, 0.05, math.radians(10.2)))
    np.testing.assert_allclose(fixed, np.array([0.0, 0.05, math.radians(10.2)]) + cal.bias("left"))
    assert cal.correct((0.0, 0.0, 0.0)) == (0.0, 0.0, 0.0)  # unclassified: unchanged


def test_odometry_calibrator_clips_outlier_corrections_and_starts_at_zero():
    cal = OdometryCalibrator(prior_steps=0.0, clip=(0.05, 0.05, math.radians(3)))
    np.testing.assert_array_equal(cal.bias("left"), np.zeros(3))
    assert cal.correct((0.25, 0.0, 0.0)) == (0.25, 0.0, 0.0)  # nothing learned yet: no correction (prior 0, n 0)
    p0 = Pose2D.identity()
    cal.update((0.25, 0.0, 0.0), p0, p0.compose(Pose2D.from_odometry(1.25, 0.0, 0.0)))  # a 1 m jump: a wrong minimum
    np.testing.assert_allclose(cal.bias("forward"), [0.05, 0.0, 0.0])


def test_odometry_calibrator_restricted_to_turns_leaves_forward_steps_alone():
    cal = OdometryCalibrator(prior_steps=0.0, motions=("left", "right"))
    p0 = Pose2D.identity()
    cal.update((0.25, 0.0, 0.0), p0, p0.compose(Pose2D.from_odometry(0.24, 0.01, 0.0)))  # forward: not learned
    cal.update((0.0, 0.02, math.radians(10)), p0, p0.compose(Pose2D.from_odometry(0.0, 0.0, math.radians(10))))
    assert cal.counts["forward"] == 0 and cal.counts["left"] == 1
    assert cal.correct((0.25, 0.0, 0.0)) == (0.25, 0.0, 0.0)
    np.testing.assert_allclose(cal.correct((0.0, 0.02, math.radians(10))), [0.0, 0.0, math.radians(10)], atol=1e-9)
    with pytest.raises(ValueError, match="unknown motion"):
        OdometryCalibrator(motions=("backward",))
    sideways = OdometryCalibrator(prior_steps=0.0, motions=("left",), axes=("left",))  # learns all, corrects one axis
    sideways.update((0.0, 0.02, math.radians(10)), p0, p0.compose(Pose2D.from_odometry(0.01, 0.0, math.radians(9))))
    np.testing.assert_allclose(sideways.correct((0.0, 0.02, math.radians(10))), [0.0, 0.0, math.radians(10)],
                               atol=1e-9)
    with pytest.raises(ValueError, match="unknown step axes"):
        OdometryCalibrator(axes=("up",))


def test_calibrated_track_composes_tracks_and_learns_only_from_tracked_steps():
    p0, odo = Pose2D(1.0, 2.0, 0.5), (0.25, 0.01, 0.0)
    guess = p0.compose(Pose2D.from_odometry(*odo))
    assert calibrated_track(p0, odo, None, None) == guess  # odometry only
    cal = new_calibrator(TrackerConfig(), enabled=True)
    assert cal is not None and new_calibrator(TrackerConfig()) is None  # off unless asked
    seen: list[Pose2D] = []
    truth = p0.compose(Pose2D.from_odometry(0.25, 0.0, 0.0))
    out = calibrated_track(p0, odo, cal, lambda g: (seen.append(g) or truth, True))  # skipped: teaches nothing
    assert out == truth and seen == [guess] and cal.counts["forward"] == 0
    calibrated_track(p0, odo, cal, lambda g: (truth, False))
    assert cal.counts["forward"] == 1
    np.testing.assert_allclose(cal.bias("forward"), [0.0, -0.01 / 6.0, 0.0], atol=1e-9)  # 1 step, 5 prior steps


def test_self_calibrating_mapper_only_learns_from_tracked_steps(box_room):
    torch.manual_seed(0)
    model = RNRMap(RNRMapConfig(decoder=DecoderConfig(width=16, layers=2, samples=8))).eval()
    r = Renderer(box_room, K)
    start = Pose2D(2.0, 2.0, 0.3)
    poses = [start, start.compose(Pose2D.from_odometry(0.25, 0.0, 0.0))]
    obs = [r.render(p.camera_matrix(box_room.floor_y)) for p in poses]
    mapper = TrackedMapper(model, Tracker(model, TrackerConfig(pixels=50, iterations=2, self_calibrate=True)))
    mapper.reset(obs[0].rgb, obs[0].depth)
    assert mapper.calibrator is not None and mapper.calibrator.counts["forward"] == 0
    mapper.step(obs[1].rgb, obs[1].depth, poses[1].relative_to(poses[0]).to_odometry())
    assert mapper.calibrator.counts["forward"] == int(not mapper.last_info.skipped) == 1
    mapper.reset(obs[0].rgb, obs[0].depth)  # a new map forgets the calibration
    assert mapper.calibrator.counts["forward"] == 0
    assert TrackedMapper(model, Tracker(model, TrackerConfig())).calibrator is None  # off by default


def test_reseed_restarts_the_pixel_stream():
    """A tracker shared across episodes (the agent factory caches one) samples the same pixels for an episode
    whatever ran before it, once reseeded with that episode's seed."""
    depth = torch.full((32, 32), 2.0)
    fresh, used = Tracker(None, TrackerConfig(pixels=64)), Tracker(None, TrackerConfig(pixels=64))
    for _ in range(3):
        used.sample_pixels(depth)  # an earlier episode's draws
    fresh.reseed([0, 7]), used.reseed([0, 7])
    a, b = fresh.sample_pixels(depth), used.sample_pixels(depth)
    assert torch.equal(a, b)
    used.reseed([0, 8])
    assert not torch.equal(used.sample_pixels(depth), fresh.sample_pixels(depth))
