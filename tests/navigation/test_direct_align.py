"""Direct planar alignment: recovers a known relative pose between two ray-cast views of a textured box room."""

import math

import numpy as np
import pytest

from rnr_viz.geometry.camera import Intrinsics
from rnr_viz.navigation.direct_align import DirectAlignConfig, DirectAligner, pose_costs, rot_y, GoalPoints

K = Intrinsics.from_hfov(128, 128)
# a box room in an OpenCV-like world frame (x right, y down, z forward): planes (axis, offset)
PLANES = [(2, 3.0), (2, -3.0), (0, -2.0), (0, 2.2), (1, 1.2), (1, -1.4)]


def _texture(a: np.ndarray, b: np.ndarray, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    out = np.full(a.shape, 128.0)
    for _ in range(6):
        fa, fb, ph = rng.uniform(1.0, 6.0), rng.uniform(1.0, 6.0), rng.uniform(0, 2 * math.pi)
        out += rng.uniform(10, 25) * np.sin(fa * a + fb * b + ph)
    return np.clip(out, 0, 255)


def _render(cx: float, cz: float, yaw: float, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Grey image and z-depth of a camera at (cx, 0, cz) turned by yaw about y (p_world = R_y(yaw) p_cam + C)."""
    v, u = np.mgrid[0:128, 0:128]
    d_cam = np.stack([(u + 0.5 - K.cx) / K.fx, (v + 0.5 - K.cy) / K.fy, np.ones_like(u, float)], -1)
    d = d_cam @ rot_y(yaw).T
    C = np.array([cx, 0.0, cz])
    best_t = np.full(u.shape, np.inf)
    grey = np.zeros(u.shape)
    for i, (axis, off) in enumerate(PLANES):
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (off - C[axis]) / d[..., axis]
        hit = (t > 0) & (t < best_t)
        p = C + t[..., None] * d
        others = [k for k in range(3) if k != axis]
        g = _texture(p[..., others[0]], p[..., others[1]], seed * 100 + i)
        best_t = np.where(hit, t, best_t)
        grey = np.where(hit, g, grey)
    return grey.astype(np.float32), best_t.astype(np.float32)  # d_cam has z = 1: t is the z-depth


def _relative(goal: tuple[float, float, float], cur: tuple[float, float, float]) -> tuple[np.ndarray, float]:
    """Goal camera centre in the current camera frame, and the relative yaw theta (p_c = R_y(theta) p_g + t)."""
    Rc = rot_y(cur[2])
    t = Rc.T @ (np.array([goal[0], 0.0, goal[1]]) - np.array([cur[0], 0.0, cur[1]]))
    return t, goal[2] - cur[2]


@pytest.mark.parametrize("cur", [(0.3, -0.8, math.radians(12)), (-0.4, -1.2, math.radians(-20)), (0.0, -0.3, 0.0)])
def test_direct_alignment_recovers_the_relative_pose(cur):
    goal = (0.2, 0.4, math.radians(5))
    gg, gd = _render(*goal)
    cg, cd = _render(*cur)
    res = DirectAligner(gg, gd, K).estimate(cg, cd)
    t, theta = _relative(goal, cur)
    assert res.ok, res.reason
    assert np.linalg.norm(res.goal_cam[[0, 2]] - t[[0, 2]]) < 0.1
    assert abs(res.theta - theta) < math.radians(3)
    assert res.ncc > 0.9  # the same texture where the points land
    np.testing.assert_allclose(res.R_goal_cur, rot_y(res.theta).T)


def test_cost_is_lowest_at_the_true_pose_and_rejects_another_room():
    goal, cur = (0.2, 0.4, 0.1), (0.3, -0.8, 0.2)
    gg, gd = _render(*goal)
    cg, cd = _render(*cur)
    t, theta = _relative(goal, cur)
    pts = GoalPoints(gg, gd, K, 4)
    cost, vis = pose_costs(pts, cg, cd, K, np.array([theta, theta + 0.2]), np.array([t[0], t[0]]),
                           np.array([t[2], t[2] + 0.5]), DirectAlignConfig())
    assert cost[0] < 0.05 and vis[0] > 0.9 and cost[1] > cost[0] + 0.1
    og, od = _render(*cur, seed=7)  # same geometry, other textures: depth agrees, grey levels do not
    res = DirectAligner(gg, gd, K).estimate(og, od)
    assert not res.ok
    loose = DirectAlignConfig(max_cost=1.0, min_visible=0.0, min_margin=-1.0, coarse_exit=1.0)  # NCC alone decides
    res = DirectAligner(gg, gd, K, loose).estimate(og, od)
    assert not res.ok and "NCC" in res.reason and res.ncc < 0.5


def test_goal_without_depth_is_refused():
    gg, _ = _render(0.0, 0.0, 0.0)
    res = DirectAligner(gg, np.zeros_like(gg), K).estimate(gg, np.ones_like(gg))
    assert not res.ok and "valid-depth" in res.reason
    with pytest.raises(ValueError):
        DirectAligner(gg, np.zeros((64, 64), np.float32), K)
    gd = np.ones_like(gg)
    with pytest.raises(ValueError):
        DirectAligner(gg, gd, K).estimate(gg[:64], gd[:64])


def test_pose_costs_do_not_depend_on_the_block_size(monkeypatch):
    """Poses are evaluated in cache-sized blocks: the costs must be bit-identical to one block."""
    import rnr_viz.navigation.direct_align as da

    gg, gd = _render(0.2, 0.4, 0.1)
    cg, cd = _render(0.3, -0.8, 0.2)
    aligner = DirectAligner(gg, gd, K)
    th, tx, tz = aligner.grid[:, 0], aligner.grid[:, 1], aligner.grid[:, 2]
    cost, vis = pose_costs(aligner.coarse, cg, cd, K, th, tx, tz, aligner.cfg)
    assert cost.shape == vis.shape == (len(aligner.grid),) and cost.dtype == np.float32
    for block in (1, 1000, 10 ** 9):  # one pose per block, a few poses, everything at once
        monkeypatch.setattr(da, "_BLOCK_ELEMENTS", block)
        c2, v2 = pose_costs(aligner.coarse, cg, cd, K, th, tx, tz, aligner.cfg)
        assert np.array_equal(c2, cost) and np.array_equal(v2, vis)


def test_grid_costs_equal_pose_costs_on_the_flattened_grid():
    """The coarse search's grid evaluation shares per-(yaw, tz) terms: its costs must be bit-identical."""
    from rnr_viz.navigation.direct_align import grid_costs

    gg, gd = _render(0.2, 0.4, 0.1)
    cg, cd = _render(0.3, -0.8, 0.2)
    aligner = DirectAligner(gg, gd, K)
    g = aligner.grid
    cost, vis = pose_costs(aligner.coarse, cg, cd, K, g[:, 0], g[:, 1], g[:, 2], aligner.cfg)
    gc, gv = grid_costs(aligner.coarse, cg, cd, K, *aligner.axes, aligner.cfg)
    assert np.array_equal(gc, cost) and np.array_equal(gv, vis)
    assert cost.min() < 0.2 and cost.max() == 1.0  # a pose that fits and poses that see nothing of the goal


def test_refinement_skips_only_poses_it_has_evaluated(monkeypatch):
    """The pattern search reuses its neighbours' costs: the estimate equals evaluating every neighbour anew."""
    gg, gd = _render(0.2, 0.4, 0.1)
    cg, cd = _render(0.3, -0.8, 0.2)
    fast = DirectAligner(gg, gd, K).estimate(cg, cd)
    calls = []

    def every_pose(self, gray, depth, cand, seen):
        calls.append(len(cand))
        return pose_costs(self.fine, gray, depth, self.K, cand[:, 0], cand[:, 1], cand[:, 2], self.cfg)

    monkeypatch.setattr(DirectAligner, "_costs_once", every_pose)
    slow = DirectAligner(gg, gd, K).estimate(cg, cd)
    assert calls and fast.ok and slow.ok
    assert (fast.cost, fast.visible, fast.margin, fast.theta, fast.ncc) == (slow.cost, slow.visible, slow.margin,
                                                                           slow.theta, slow.ncc)
    assert np.array_equal(fast.goal_cam, slow.goal_cam)
