"""Last mile: EPnP + RANSAC on synthetic correspondences recovers a known relative pose; the 20-match rule."""

import math

import numpy as np
import pytest

from rnr_viz.geometry.camera import Intrinsics, project
from rnr_viz.geometry.transforms import Pose2D
from rnr_viz.navigation.last_mile import (GoalMatcher, _integer_valued, ratio_test_matches, LastMileConfig, LastMileResult, goal_in_map, solve_goal_pose,
                                         warped_difference)


def _synthetic(n: int, seed: int = 0, outliers: int = 0):
    """Current keypoints on pixel centres with random depths; the goal camera 1.5 m ahead-left, turned 20 deg."""
    rng = np.random.default_rng(seed)
    K = Intrinsics.from_hfov(128, 128, 90.0)
    pix = rng.choice(128 * 128, n, replace=False)
    v, u = np.divmod(pix, 128)
    uv = np.stack([u + 0.5, v + 0.5], 1)
    depth = np.zeros((128, 128), np.float32)
    depth[v, u] = rng.uniform(2.5, 6.0, n)
    d = depth[v, u].astype(np.float64)
    p_cur = np.stack([(uv[:, 0] - K.cx) / K.fx * d, (uv[:, 1] - K.cy) / K.fy * d, d], 1)
    # goal camera: centre c (current camera frame), rotated by yaw a about the camera's vertical axis
    a = math.radians(20.0)
    c = np.array([-0.6, 0.0, 1.4])
    R = np.array([[math.cos(a), 0, -math.sin(a)], [0, 1, 0], [math.sin(a), 0, math.cos(a)]])
    p_goal = (p_cur - c) @ R.T
    goal_uv, _ = project(K, p_goal)
    if outliers:
        goal_uv[:outliers] = rng.uniform(0, 128, (outliers, 2))
    return K, uv, goal_uv, depth, c


def test_recovers_known_pose():
    K, uv, goal_uv, depth, c = _synthetic(60, outliers=10)
    res = solve_goal_pose(uv, goal_uv, depth, K)
    assert res.ok and res.inliers >= 45
    assert np.allclose(res.goal_cam, c, atol=0.02)
    assert res.distance == pytest.approx(math.hypot(c[0], c[2]), abs=0.02)


def test_fails_below_twenty_matches():
    K, uv, goal_uv, depth, _ = _synthetic(19)
    res = solve_goal_pose(uv, goal_uv, depth, K)
    assert not res.ok and res.matches == 19 and "matches" in res.reason


def test_fails_when_too_far():
    K, uv, goal_uv, depth, _ = _synthetic(40)
    res = solve_goal_pose(uv, goal_uv, depth, K, LastMileConfig(max_distance=1.0))
    assert not res.ok and "distance" in res.reason


def test_goal_in_map():
    # camera frame (x right, z forward) -> agent frame (x, -z): 1 m ahead of an agent at the origin is z_m = -1
    res = LastMileResult(True, 30, 30, "ok", np.array([0.5, 0.0, 1.0]), np.eye(3))
    assert np.allclose(goal_in_map(res, Pose2D.identity()), [0.5, -1.0])
    assert np.allclose(goal_in_map(res, Pose2D(1.0, 2.0, math.pi)), [0.5, 3.0])


def test_matcher_runs_on_rendered_views(box_room):
    from rnr_viz.scene.renderer import Renderer

    K = Intrinsics.from_hfov(128, 128, 90.0)
    r = Renderer(box_room, K)
    g = r.render(Pose2D(2.0, 2.5, 0.0).camera_matrix(0.0))
    m = GoalMatcher(g.rgb, K)
    cur_uv, goal_uv = m.match(g.rgb)  # the goal view against itself: many identical matches
    assert len(cur_uv) >= 20 and np.allclose(cur_uv, goal_uv, atol=1e-3)
    n = len(cur_uv)
    res = m.estimate(g.rgb, g.depth)
    assert res.ok and res.distance < 0.05
    strict = m.estimate(g.rgb, g.depth, min_inliers=n + 1)  # the per-call threshold overrides the config's
    assert not strict.ok and strict.reason == f"{n} matches < {n + 1}"
    assert m.estimate(g.rgb, g.depth, min_inliers=8).ok and m.cfg.min_inliers == 20  # the config is untouched


def _goal_depth_for(uv, goal_uv, depth, c, K):
    """The synthetic goal view's depth at its keypoints (the geometry of :func:`_synthetic`)."""
    a = math.radians(20.0)
    R = np.array([[math.cos(a), 0, -math.sin(a)], [0, 1, 0], [math.sin(a), 0, math.cos(a)]])
    v, u = np.floor(uv[:, 1]).astype(int), np.floor(uv[:, 0]).astype(int)
    p_goal = (np.stack([(uv[:, 0] - K.cx) / K.fx * depth[v, u], (uv[:, 1] - K.cy) / K.fy * depth[v, u],
                        depth[v, u]], 1) - c) @ R.T
    goal_depth = np.zeros((128, 128))
    gu = np.clip(np.floor(goal_uv).astype(int), 0, 127)
    inside = (goal_uv >= 0).all(1) & (goal_uv < 128).all(1)
    goal_depth[gu[inside, 1], gu[inside, 0]] = p_goal[inside, 2]
    return goal_depth, gu[inside]


def test_3d_agreement_with_goal_depth():
    K, uv, goal_uv, depth, c = _synthetic(60, outliers=10)
    res = solve_goal_pose(uv, goal_uv, depth, K)
    assert res.ok
    goal_depth, _ = _goal_depth_for(uv, goal_uv, depth, c, K)
    inside = (goal_uv >= 0).all(1) & (goal_uv < 128).all(1)
    from rnr_viz.navigation.last_mile import agreement_3d

    n_good = agreement_3d(res, uv, goal_uv, depth, goal_depth, K, 0.15)
    true_inside = int(inside[10:].sum())  # the 50 true correspondences whose goal pixel is in the goal image
    assert true_inside >= 15 and true_inside - 2 <= n_good <= true_inside + int(inside[:10].sum() > 0)
    assert agreement_3d(res, uv, goal_uv, depth, goal_depth + 1.0 * (goal_depth > 0), K, 0.15) == 0


def test_goal_voter_commits_only_when_estimates_agree():
    from rnr_viz.navigation.last_mile import GoalVoter, VoteConfig

    v = GoalVoter(VoteConfig(needed=2, radius=0.5, memory=10))
    assert v.add(np.array([1.0, 1.0]), step=0) is None  # a single estimate is only a candidate
    assert v.add(np.array([4.0, 0.0]), step=1) is None  # a far one does not confirm it
    got = v.add(np.array([1.2, 1.0]), step=2)
    assert got is not None and np.allclose(got, [1.1, 1.0])
    assert v.support(np.array([1.0, 1.0])) == 2
    # estimates older than the memory are forgotten
    assert v.add(np.array([4.1, 0.0]), step=20) is None
    assert GoalVoter(VoteConfig(needed=1)).add(np.array([0.0, 0.0]), 0) is not None


def test_matcher_rejects_poses_few_3d_points_confirm():
    """An estimate is refused when less than min_agree_fraction of its RANSAC inliers agree with the goal depth."""
    K, uv, goal_uv, depth, c = _synthetic(120)
    inside = (goal_uv >= 0).all(1) & (goal_uv < 128).all(1)  # real goal keypoints are detected in the goal image
    uv, goal_uv = uv[inside], goal_uv[inside]
    goal_depth, gpix = _goal_depth_for(uv, goal_uv, depth, c, K)

    def estimate(gd, frac):
        m = GoalMatcher(np.zeros((128, 128, 3), np.uint8), K, LastMileConfig(min_agree_fraction=frac, min_inliers=10),
                        gd)
        m.match = lambda rgb: (uv, goal_uv)  # synthetic correspondences instead of SIFT
        return m.estimate(np.zeros((128, 128, 3), np.uint8), depth)

    good = estimate(goal_depth, 0.5)
    assert good.ok and good.agree_3d >= 0.9 * good.inliers
    # the goal depth wrong (+1 m) at 70 % of the keypoints: 2-D inliers unchanged, few 3-D confirmations
    wrong = goal_depth.copy()
    bad_px = gpix[: int(0.7 * len(gpix))]
    wrong[bad_px[:, 1], bad_px[:, 0]] += 1.0
    loose, strict = estimate(wrong, 0.0), estimate(wrong, 0.5)
    assert loose.ok and loose.agree_3d < 0.5 * loose.inliers
    assert not strict.ok and "agree in 3-D" in strict.reason


def test_goal_yaw_in_map():
    """The synthetic goal camera is turned 20 deg to the right of the current one (R rotates +z towards +x)."""
    from rnr_viz.navigation.last_mile import goal_yaw_in_map

    K, uv, goal_uv, depth, c = _synthetic(60)
    res = solve_goal_pose(uv, goal_uv, depth, K)
    assert math.degrees(goal_yaw_in_map(res, Pose2D.identity())) == pytest.approx(-20.0, abs=0.5)
    assert math.degrees(goal_yaw_in_map(res, Pose2D(1.0, 2.0, math.radians(50.0)))) == pytest.approx(30.0, abs=0.5)


def _plane_views(offset_x: float):
    """A textured fronto-parallel wall 2 m ahead, seen by the goal camera and by a current camera whose centre is
    the goal camera's moved by -offset_x along x (so the goal camera sits at (offset_x, 0, 0) in the current frame)."""
    K = Intrinsics.from_hfov(64, 64, 90.0)
    v, u = np.mgrid[0:64, 0:64]
    x = (u + 0.5 - K.cx) / K.fx * 2.0
    y = (v + 0.5 - K.cy) / K.fy * 2.0

    def texture(px, py):
        return 127.5 + 100.0 * np.sin(9.0 * px) * np.cos(7.0 * py)

    depth = np.full((64, 64), 2.0)
    goal = texture(x, y)
    cur = texture(x - offset_x, y)  # the current pixel's wall point, in goal-camera x
    return K, cur, goal, depth


def test_warped_difference_separates_right_and_wrong_poses():
    K, cur, goal, depth = _plane_views(0.3)
    right = LastMileResult(True, 50, 50, "ok", np.array([0.3, 0.0, 0.0]), np.eye(3))
    wrong = LastMileResult(True, 50, 50, "ok", np.zeros(3), np.eye(3))  # a degenerate "identity" pose
    d_right, frac = warped_difference(right, cur, depth, goal, depth, K, stride=1)
    d_wrong, _ = warped_difference(wrong, cur, depth, goal, depth, K, stride=1)
    assert d_right < 8.0 and frac > 0.8  # nearest-pixel sampling only
    assert d_wrong > 40.0
    occluded = warped_difference(right, cur, depth, goal, depth + 1.0, K)  # the goal sees something else there
    assert occluded == (float("inf"), 0.0)
    failed = LastMileResult(False, 0, 0, "no pose")
    assert warped_difference(failed, cur, depth, goal, depth, K) == (float("inf"), 0.0)


def test_a_tilted_pose_is_rejected():
    """The agent's camera only turns about the vertical: a PnP pose pitched by 30 deg is a wrong solution."""
    rng = np.random.default_rng(3)
    K = Intrinsics.from_hfov(128, 128, 90.0)
    pix = rng.choice(128 * 128, 60, replace=False)
    v, u = np.divmod(pix, 128)
    uv = np.stack([u + 0.5, v + 0.5], 1)
    depth = np.zeros((128, 128), np.float32)
    depth[v, u] = rng.uniform(2.5, 6.0, 60)
    d = depth[v, u].astype(np.float64)
    p_cur = np.stack([(uv[:, 0] - K.cx) / K.fx * d, (uv[:, 1] - K.cy) / K.fy * d, d], 1)
    a = math.radians(30.0)
    R = np.array([[1, 0, 0], [0, math.cos(a), -math.sin(a)], [0, math.sin(a), math.cos(a)]])  # pitch
    goal_uv, _ = project(K, (p_cur - np.array([0.2, 0.0, 0.5])) @ R.T)
    res = solve_goal_pose(uv, goal_uv, depth, K)
    assert not res.ok and "tilted 30 deg" in res.reason
    assert solve_goal_pose(uv, goal_uv, depth, K, LastMileConfig(max_tilt_deg=180.0)).ok


def test_ratio_test_matches_are_the_brute_force_matchers(box_room):
    """The matrix-product ratio test keeps exactly the matches of cv2.BFMatcher(NORM_L2).knnMatch(k=2) + the ratio
    test on SIFT descriptors of rendered views (integer-valued, so its distances are exact)."""
    import cv2

    from rnr_viz.navigation.last_mile import _gray
    from rnr_viz.scene.renderer import Renderer

    K = Intrinsics.from_hfov(128, 128, 90.0)
    r = Renderer(box_room, K)
    sift = cv2.SIFT_create(nfeatures=1000, contrastThreshold=0.01)
    descs = []
    for x, z, yaw in [(2.0, 2.5, 0.0), (2.2, 2.3, 0.3), (1.8, 2.9, -0.4), (2.5, 2.0, 1.2)]:
        _, d = sift.detectAndCompute(_gray(r.render(Pose2D(x, z, yaw).camera_matrix(0.0)).rgb, 2.0), None)
        assert d is not None and len(d) >= 20 and _integer_valued(d)
        descs.append(d)
    bf = cv2.BFMatcher(cv2.NORM_L2)
    kept = 0
    for q in descs[1:]:
        for ratio in (0.6, 0.85, 1.0):
            good = [p[0] for p in bf.knnMatch(q, descs[0], k=2) if p[0].distance < ratio * p[1].distance]
            qi, ti = ratio_test_matches(q, descs[0], ratio)
            assert qi.tolist() == [m.queryIdx for m in good] and ti.tolist() == [m.trainIdx for m in good]
            kept += len(good)
    assert kept > 50
    dup = np.concatenate([descs[0][:5], descs[0][:5]])  # every nearest distance tied: the ratio test fails them all
    assert len(ratio_test_matches(descs[0][:5], dup, 0.85)[0]) == 0
    assert len(ratio_test_matches(descs[0][:0], descs[0], 0.85)[0]) == 0


def test_non_integer_descriptors_use_the_brute_force_matcher():
    rng = np.random.default_rng(0)
    assert not _integer_valued(rng.random((10, 128), dtype=np.float32))
    assert not _integer_valued(np.full((2, 128), 4096.0, np.float32))  # squared distances beyond float32's integers
    assert _integer_valued(np.rint(rng.random((10, 128)) * 255).astype(np.float32))


def test_matcher_brute_force_fallback_gives_the_same_matches(box_room):
    from rnr_viz.scene.renderer import Renderer

    K = Intrinsics.from_hfov(128, 128, 90.0)
    r = Renderer(box_room, K)
    m = GoalMatcher(r.render(Pose2D(2.0, 2.5, 0.0).camera_matrix(0.0)).rgb, K)
    view = r.render(Pose2D(2.2, 2.3, 0.3).camera_matrix(0.0)).rgb
    assert m._goal_exact
    fast = m.match(view)
    m._goal_exact = False  # as for descriptors that are not whole numbers: cv2.BFMatcher
    slow = m.match(view)
    assert len(fast[0]) >= 20 and all(np.array_equal(a, b) for a, b in zip(fast, slow))


def test_depth_consistency_rejects_a_pose_the_room_disagrees_with(box_room, monkeypatch):
    """The goal camera 0.5 m ahead of the current one in the box room: the right pose moves the current view onto the
    goal depth, a degenerate 'goal is here' pose does not; ``GoalMatcher.estimate`` fails such a near estimate."""
    from dataclasses import replace

    import rnr_viz.navigation.last_mile as lm
    from rnr_viz.navigation.last_mile import depth_consistency
    from rnr_viz.scene.renderer import Renderer

    K = Intrinsics.from_hfov(128, 128, 90.0)
    r = Renderer(box_room, K)
    g = r.render(Pose2D(2.0, 2.0, 0.0).camera_matrix(0.0))  # facing -z, the wall 2 m ahead
    c = r.render(Pose2D(2.0, 2.5, 0.0).camera_matrix(0.0))  # 0.5 m behind the goal camera
    right = LastMileResult(True, 50, 50, "ok", np.array([0.0, 0.0, 0.5]), np.eye(3))
    wrong = LastMileResult(True, 50, 50, "ok", np.zeros(3), np.eye(3))
    assert depth_consistency(right, c.depth, g.depth, K) > 0.95
    assert depth_consistency(wrong, c.depth, g.depth, K) < 0.7
    assert depth_consistency(LastMileResult(False, 0, 0, "no pose"), c.depth, g.depth, K) == 0.0

    cfg = LastMileConfig(max_3d_residual=100.0)  # the keypoint 3-D check passes both: only the dense one decides
    for res, ok in [(right, True), (wrong, False)]:
        monkeypatch.setattr(lm, "solve_goal_pose", lambda *a, _res=res, **k: replace(_res))
        out = GoalMatcher(g.rgb, K, cfg, g.depth).estimate(c.rgb, c.depth)
        assert out.ok == ok
        if not ok:
            assert out.reason.startswith("depth agrees at") and out.reason.endswith("< 90%")
    off = GoalMatcher(g.rgb, K, replace(cfg, min_depth_consistency=0.0), g.depth).estimate(c.rgb, c.depth)
    assert "depth agrees" not in off.reason  # disabled (the near-identity image check may still fail it)
    far = GoalMatcher(g.rgb, K, replace(cfg, consistency_distance=0.0), g.depth).estimate(c.rgb, c.depth)
    assert "depth agrees" not in far.reason  # not checked beyond consistency_distance
