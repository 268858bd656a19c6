"""Direct planar alignment of the goal RGB-D view to the current RGB-D view (our last-mile fallback).

The keypoint last mile (``last_mile.GoalMatcher``, SIFT + PnP) needs 20 inlier matches, which our 128 px views of
low-contrast procedural textures often lack even 0.3 m from the goal. Both views have depth and the agent's camera
only moves in the floor plane, so the goal camera's pose relative to the current camera has 3 unknowns
(x, z, yaw): this module searches them directly. Goal pixels (valid depth, a regular grid) are back-projected with
the goal depth, moved by a candidate pose into the current camera and compared with the current view where they land:
grey level and depth. A coarse grid over the poses, then a finer local grid around the best few, on more pixels.

Frames (OpenCV cameras, ``rnr_viz.conventions``): a goal-camera point ``p_g`` is ``p_c = R_y(theta) p_g + t`` in the
current camera, ``t = (tx, 0, tz)`` the goal camera centre in the current camera frame (the same as
``LastMileResult.goal_cam``) and ``R_goal_cur = R_y(theta)^T``.

Per point the cost is ``0.5 min(|grey diff| / grey_scale, 1) + 0.5 min(|depth diff| / depth_scale, 1)`` where it lands
in the current view with valid depth, else 1; a pose's cost is the mean over the goal points. An estimate is
accepted when its cost is at most ``max_cost``, at least ``min_visible`` of the points land in view and agree in
depth, and the best pose farther than ``distinct_radius`` / ``distinct_yaw_deg`` costs ``min_margin`` more.
"""

import math
from dataclasses import dataclass

import cv2
import numpy as np
from jaxtyping import Float, UInt8

from rnr_viz.geometry.camera import Intrinsics, unproject


@dataclass(frozen=True)
class DirectAlignConfig:
    """Search ranges, pixel sampling, cost scales and acceptance thresholds."""

    yaw_range_deg: float = 60.0
    """Relative yaw searched: +- this, degrees."""
    yaw_step_deg: float = 5.0
    x_range: tuple[float, float] = (-2.0, 2.0)
    """Goal camera centre, current camera x (right), metres."""
    z_range: tuple[float, float] = (-0.6, 3.6)
    """... and z (forward), metres."""
    xz_step: float = 0.25
    coarse_stride: int = 10
    """Goal pixels on this grid for the coarse search (128 px: 144 points). With a 4 deg / 0.2 m grid on 256 points
    the val pairs gave the same estimates at 2.3x the time (``benchmarks/diagnostics/direct_align_check.py``)."""
    fine_stride: int = 4
    """... and for the refinement (1,024 points)."""
    coarse_exit: float = 0.45
    """No refinement (a failure) when the coarse grid's best cost exceeds this (accepted val pairs: at most 0.39;
    most negatives above: `benchmarks/diagnostics/direct_align_check.py`)."""
    refine_top: int = 6
    """Coarse minima refined (local minima, at least ``distinct_radius`` apart)."""
    refine_levels: int = 3
    """Refinement step sizes, from half the coarse step, each half the previous (pattern search, :meth:`_refine`)."""
    refine_moves: int = 4
    """Moves per step size."""
    grey_scale: float = 40.0
    """Grey-level difference that costs the maximum (0-255)."""
    depth_scale: float = 0.3
    """Depth difference (relative to max(1, z)) that costs the maximum, metres."""
    max_cost: float = 0.35
    """Largest accepted mean cost."""
    min_visible: float = 0.4
    """Least fraction of the goal points seen in the current view with agreeing depth."""
    distinct_radius: float = 0.5
    """Alternative poses at least this far (metres) ..."""
    distinct_yaw_deg: float = 15.0
    """... or turned at least this much (degrees) must cost ``min_margin`` more than the best one."""
    min_margin: float = 0.05
    """Cost margin of the best pose over the best distinct alternative."""
    max_distance: float = 3.5
    """Estimates this far or farther are not accepted, metres."""
    min_ncc: float = 0.5
    """Least :attr:`AlignResult.ncc` accepted (-1: no check). Accepted true estimates on 80 val pairs: NCC >= 0.58
    (median 0.89); the accepted wrong ones on 80 val negatives: -0.12 and -0.01
    (``benchmarks/diagnostics/direct_align_check.py 20``). Without it, places that look like the goal's (same
    materials, similar geometry) were accepted and confirmed again and again (``direct_align_calls.py``)."""


@dataclass
class AlignResult:
    """Outcome of one direct alignment."""

    ok: bool
    reason: str
    cost: float
    visible: float
    margin: float
    goal_cam: Float[np.ndarray, "3"] | None = None
    """Goal camera centre in the current OpenCV camera frame, metres."""
    R_goal_cur: Float[np.ndarray, "3 3"] | None = None
    """Rotation mapping current-camera points into the goal camera frame."""
    theta: float = 0.0
    """Relative yaw (radians) of the pose found."""
    coarse_cost: float = 1.0
    """Lowest cost on the coarse grid."""
    ncc: float = -1.0
    """Zero-mean normalised cross-correlation of the grey levels of the fine points that land in view with agreeing
    depth, at the pose found (texture agreement, whatever the brightness)."""

    @property
    def distance(self) -> float:
        if self.goal_cam is None:
            return float("inf")
        return float(np.hypot(self.goal_cam[0], self.goal_cam[2]))


def gray_image(rgb: UInt8[np.ndarray, "H W 3"]) -> Float[np.ndarray, "H W"]:
    """Grey levels (0-255, float32) of an RGB image."""
    return cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2GRAY).astype(np.float32)


def rot_y(theta: float) -> Float[np.ndarray, "3 3"]:
    """Rotation about the camera's y axis (down): ``p_c = R_y(theta) p_g``."""
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


class GoalPoints:
    """The goal view's back-projected grid pixels (goal camera frame) with their grey levels."""

    def __init__(self, gray: Float[np.ndarray, "H W"], depth: Float[np.ndarray, "H W"], K: Intrinsics, stride: int
                 ) -> None:
        H, W = depth.shape
        v, u = np.mgrid[stride // 2:H:stride, stride // 2:W:stride]
        v, u = v.ravel(), u.ravel()
        d = depth[v, u].astype(np.float64)
        ok = (d > 0) & np.isfinite(d)
        self.p = unproject(K, np.stack([u[ok] + 0.5, v[ok] + 0.5], -1), d[ok]).astype(np.float32)  # (P, 3)
        self.g = gray[v[ok], u[ok]].astype(np.float32)  # (P,)


_BLOCK_ELEMENTS = 32768
"""Poses x points evaluated at once by :func:`pose_costs`: blocks that stay in the cache (the 7,225-pose coarse grid
at once was 2x slower; it now goes one yaw at a time through :func:`grid_costs`, 41,616 elements); each pose's row is
computed the same way whatever the block, so the costs are identical."""


def pose_costs(pts: GoalPoints, gray: Float[np.ndarray, "H W"], depth: Float[np.ndarray, "H W"], K: Intrinsics,
               theta: Float[np.ndarray, "N"], tx: Float[np.ndarray, "N"], tz: Float[np.ndarray, "N"],
               cfg: DirectAlignConfig) -> tuple[Float[np.ndarray, "N"], Float[np.ndarray, "N"]]:
    """(mean cost, visible fraction) of N candidate poses; see the module docstring.

    The goal points are rotated once per distinct yaw (a refinement step has 3 for 26 poses): every pose's float32
    arithmetic is the same as rotating them per pose, so are its costs."""
    P = pts.p.shape[0]
    if P == 0:
        return np.ones(len(theta)), np.zeros(len(theta))
    f32 = np.float32
    theta_u, which_n = np.unique(np.asarray(theta, np.float64), return_inverse=True)
    rx_up, rz_up = _rotated(pts, theta_u)
    tx_n, tz_n = np.asarray(tx).astype(f32)[:, None], np.asarray(tz).astype(f32)[:, None]
    cost_n, agree_n = np.empty(len(theta), f32), np.empty(len(theta))
    rows = max(1, _BLOCK_ELEMENTS // P)
    for a in range(0, len(theta), rows):
        b = min(len(theta), a + rows)
        xc = rx_up[which_n[a:b]]
        xc += tx_n[a:b]
        zc = rz_up[which_n[a:b]]
        zc += tz_n[a:b]
        cost_n[a:b], agree_n[a:b] = _landing_costs(pts, gray, depth, K, xc, zc, *_depth_terms(pts, zc, K, depth.shape),
                                                   cfg)
    return cost_n, agree_n


def grid_costs(pts: GoalPoints, gray: Float[np.ndarray, "H W"], depth: Float[np.ndarray, "H W"], K: Intrinsics,
               theta_t: Float[np.ndarray, "T"], tx_x: Float[np.ndarray, "X"], tz_z: Float[np.ndarray, "Z"],
               cfg: DirectAlignConfig) -> tuple[Float[np.ndarray, "TXZ"], Float[np.ndarray, "TXZ"]]:
    """:func:`pose_costs` of the poses of a regular grid, flattened in (theta, tx, tz) order (``meshgrid`` "ij"),
    bit-identical to it: a point's depth, inverse depth and image row depend on (theta, tz) only, so they are
    computed once per pair and broadcast over tx."""
    P, n = pts.p.shape[0], len(theta_t) * len(tx_x) * len(tz_z)
    if P == 0:
        return np.ones(n), np.zeros(n)
    f32 = np.float32
    rx_tp, rz_tp = _rotated(pts, np.asarray(theta_t, np.float64))
    tx_x1, tz_z1 = np.asarray(tx_x).astype(f32)[:, None], np.asarray(tz_z).astype(f32)[:, None]
    cost, agree = [], []
    for rx_p, rz_p in zip(rx_tp, rz_tp):
        zc = (rz_p[None] + tz_z1)[None]  # (1, Z, P)
        xc = (rx_p[None] + tx_x1)[:, None]  # (X, 1, P)
        c, g = _landing_costs(pts, gray, depth, K, xc, zc, *_depth_terms(pts, zc, K, depth.shape), cfg)
        cost.append(c)
        agree.append(g)
    return np.concatenate(cost), np.concatenate(agree)


def _rotated(pts: GoalPoints, theta_u: Float[np.ndarray, "U"]) -> tuple[np.ndarray, np.ndarray]:
    """The goal points' x and z in the current camera before the translation, per yaw: (U, P) float32 each."""
    f32 = np.float32
    cos_u, sin_u = np.cos(theta_u).astype(f32)[:, None], np.sin(theta_u).astype(f32)[:, None]
    x, z = pts.p[:, 0][None], pts.p[:, 2][None]
    return cos_u * x + sin_u * z, -sin_u * x + cos_u * z


def _depth_terms(pts: GoalPoints, zc: np.ndarray, K: Intrinsics, hw: tuple[int, int]
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """From the points' current-camera z (float32, (..., P)): in front of the camera with the image row inside,
    1 / z (1 in front of nothing), min(1 / z, 1) and the row times the image width (int32)."""
    H, W = hw
    f32 = np.float32
    front = zc > 0.1
    inv = np.where(front, zc, f32(1.0))
    np.divide(f32(1.0), inv, out=inv)
    t = pts.p[:, 1] * inv
    t *= f32(K.fy)
    t += f32(K.cy)
    v = np.floor(t, out=t).astype(np.int32)
    front &= v.view(np.uint32) < H  # 0 <= v < H
    v *= W
    return front, inv, np.minimum(inv, f32(1.0)), v


def _landing_costs(pts: GoalPoints, gray: Float[np.ndarray, "H W"], depth: Float[np.ndarray, "H W"], K: Intrinsics,
                   xc: np.ndarray, zc: np.ndarray, row_ok: np.ndarray, inv: np.ndarray, inv_max1: np.ndarray,
                   row_w: np.ndarray, cfg: DirectAlignConfig) -> tuple[Float[np.ndarray, "B"], Float[np.ndarray, "B"]]:
    """Costs of poses from their points' current-camera x and z and :func:`_depth_terms` (float32, broadcasting
    to (..., P)): per pose (the leading axes flattened) the mean cost and the visible fraction. In-place float32
    operations, in the order of the module docstring's formula."""
    W = depth.shape[1]
    f32 = np.float32
    t = xc * inv
    t *= f32(K.fx)
    t += f32(K.cx)
    u = np.floor(t, out=t).astype(np.int32)
    inside = row_ok & (u.view(np.uint32) < W)  # and 0 <= u < W
    u += row_w
    idx = np.where(inside, u, 0)
    dd = np.take(depth.reshape(-1), idx)  # the current depth where each point lands
    gcost = np.take(gray.reshape(-1), idx)
    valid = inside & (dd > 0)
    dd -= zc
    np.abs(dd, out=dd)
    dd *= inv_max1  # |depth difference| / max(1, z)
    gcost -= pts.g
    np.abs(gcost, out=gcost)
    gcost *= f32(1.0 / cfg.grey_scale)
    np.minimum(gcost, f32(1.0), out=gcost)
    dcost = dd * f32(1.0 / cfg.depth_scale)
    np.minimum(dcost, f32(1.0), out=dcost)
    gcost += dcost
    gcost *= f32(0.5)
    cost = np.where(valid, gcost, f32(1.0))
    agree = valid & (dd < cfg.depth_scale)
    P = cost.shape[-1]
    return cost.reshape(-1, P).mean(1), np.count_nonzero(agree.reshape(-1, P), axis=1) / P


def point_ncc(pts: GoalPoints, gray: Float[np.ndarray, "H W"], depth: Float[np.ndarray, "H W"], K: Intrinsics,
              pose: Float[np.ndarray, "3"], cfg: DirectAlignConfig) -> float:
    """Zero-mean NCC of the goal points' grey levels with the current view's where they land with agreeing depth
    at ``pose`` (theta, tx, tz); -1 with fewer than 8 such points."""
    H, W = depth.shape
    c, s = math.cos(pose[0]), math.sin(pose[0])
    x, y, z = pts.p[:, 0], pts.p[:, 1], pts.p[:, 2]
    xc, zc = c * x + s * z + pose[1], -s * x + c * z + pose[2]
    front = zc > 0.1
    zs = np.where(front, zc, 1.0)
    u = np.floor(K.fx * xc / zs + K.cx).astype(np.int64)
    v = np.floor(K.fy * y / zs + K.cy).astype(np.int64)
    ok = front & (u >= 0) & (u < W) & (v >= 0) & (v < H)
    dc = np.where(ok, depth[np.clip(v, 0, H - 1), np.clip(u, 0, W - 1)], 0.0)
    ok &= (dc > 0) & (np.abs(dc - zc) / np.maximum(1.0, zc) < cfg.depth_scale)
    if ok.sum() < 8:
        return -1.0
    a = pts.g[ok] - pts.g[ok].mean()
    b = gray[v[ok], u[ok]] - gray[v[ok], u[ok]].mean()
    den = float(np.sqrt((a * a).sum() * (b * b).sum()))
    return float((a * b).sum() / den) if den > 1e-6 else -1.0


class DirectAligner:
    """Goal view prepared once per episode; :meth:`estimate` aligns it to each current view."""

    def __init__(self, goal_gray: Float[np.ndarray, "H W"], goal_depth: Float[np.ndarray, "H W"], K: Intrinsics,
                 cfg: DirectAlignConfig = DirectAlignConfig()) -> None:
        if goal_gray.shape != goal_depth.shape or goal_gray.shape != K.hw:
            raise ValueError(f"goal grey {goal_gray.shape} / depth {goal_depth.shape} / intrinsics {K.hw} differ")
        self.cfg, self.K = cfg, K
        self.coarse = GoalPoints(goal_gray, goal_depth, K, cfg.coarse_stride)
        self.fine = GoalPoints(goal_gray, goal_depth, K, cfg.fine_stride)
        c = cfg
        th = np.radians(np.arange(-c.yaw_range_deg, c.yaw_range_deg + 1e-6, c.yaw_step_deg))
        xs = np.arange(c.x_range[0], c.x_range[1] + 1e-6, c.xz_step)
        zs = np.arange(c.z_range[0], c.z_range[1] + 1e-6, c.xz_step)
        self.axes = (th, xs, zs)
        T, X, Z = np.meshgrid(th, xs, zs, indexing="ij")
        self.grid = np.stack([T.ravel(), X.ravel(), Z.ravel()], 1)  # (N, 3): theta, tx, tz

    def _refine(self, gray: np.ndarray, depth: np.ndarray, start: np.ndarray) -> tuple[np.ndarray, float, float]:
        """Pattern search on the fine points: move to the best of the 3 x 3 x 3 neighbours until the centre is
        best (at most ``refine_moves`` moves), then halve the step; ``refine_levels`` step sizes. Neighbours of the
        previous centre that are bit-identical poses are not evaluated again (their costs are the same)."""
        c = self.cfg
        best = start.copy()
        step = np.array([math.radians(c.yaw_step_deg), c.xz_step, c.xz_step]) / 2.0
        cost, vis = pose_costs(self.fine, gray, depth, self.K, best[:1], best[1:2], best[2:3], c)
        best_cost, best_vis = float(cost[0]), float(vis[0])
        seen: dict[bytes, tuple[float, float]] = {best.tobytes(): (best_cost, best_vis)}
        offs = np.stack(np.meshgrid([-1, 0, 1], [-1, 0, 1], [-1, 0, 1], indexing="ij"), -1).reshape(-1, 3)
        offs = offs[np.any(offs != 0, axis=1)]
        for _ in range(c.refine_levels):
            for _ in range(c.refine_moves):
                cand = best[None] + offs * step[None]
                cost, vis = self._costs_once(gray, depth, cand, seen)
                i = int(np.argmin(cost))
                if cost[i] >= best_cost:
                    break
                best, best_cost, best_vis = cand[i], float(cost[i]), float(vis[i])
            step = step / 2.0
        return best, best_cost, best_vis

    def _costs_once(self, gray: np.ndarray, depth: np.ndarray, cand: Float[np.ndarray, "N 3"],
                    seen: dict[bytes, tuple[float, float]]) -> tuple[np.ndarray, np.ndarray]:
        """:func:`pose_costs` of the fine points at ``cand``, evaluating only the poses not in ``seen`` (which it
        extends)."""
        keys = [p.tobytes() for p in cand]
        new = [i for i, k in enumerate(keys) if k not in seen]
        if new:
            nc = cand[new]
            cost, vis = pose_costs(self.fine, gray, depth, self.K, nc[:, 0], nc[:, 1], nc[:, 2], self.cfg)
            for i, cs, vs in zip(new, cost.tolist(), vis.tolist()):
                seen[keys[i]] = (cs, vs)
        cv = np.array([seen[k] for k in keys])
        return cv[:, 0], cv[:, 1]

    def estimate(self, gray: Float[np.ndarray, "H W"], depth: Float[np.ndarray, "H W"]) -> AlignResult:
        """Align the goal view to the current grey image and z-depth (metres)."""
        c = self.cfg
        gray = np.asarray(gray, np.float32)
        depth = np.asarray(depth, np.float32)
        if gray.shape != self.K.hw or depth.shape != self.K.hw:
            raise ValueError(f"current grey {gray.shape} / depth {depth.shape} differ from the goal view {self.K.hw}")
        if self.coarse.p.shape[0] < 16:
            return AlignResult(False, "goal view has too few valid-depth pixels", 1.0, 0.0, 0.0)
        g = self.grid
        cost, _ = grid_costs(self.coarse, gray, depth, self.K, *self.axes, c)
        order = np.argsort(cost)
        coarse_best = float(cost[order[0]])
        if coarse_best > c.coarse_exit:
            return AlignResult(False, f"coarse cost {coarse_best:.2f} > {c.coarse_exit}", coarse_best, 0.0, 0.0,
                               coarse_cost=coarse_best)
        seeds: list[np.ndarray] = []
        for i in order:
            if all(not _close(g[i], s, c) for s in seeds):
                seeds.append(g[i])
            if len(seeds) >= c.refine_top:
                break
        refined = [self._refine(gray, depth, s) for s in seeds]
        refined.sort(key=lambda r: r[1])
        best, best_cost, best_vis = refined[0]
        # the best alternative: refined seeds and coarse poses distinct from the winner
        alt = [r[1] for r in refined[1:] if not _close(r[0], best, c)]
        far = np.array([not _close(p, best, c) for p in g[order[:200]]])
        coarse_alt = cost[order[:200]][far]
        alt_cost = min(alt + ([float(coarse_alt.min())] if coarse_alt.size else []), default=1.0)
        margin = alt_cost - best_cost
        theta, tx, tz = map(float, best)
        R = rot_y(theta)
        ncc = point_ncc(self.fine, gray, depth, self.K, best, c)
        res = AlignResult(False, "", best_cost, best_vis, margin, np.array([tx, 0.0, tz]), R.T, theta, coarse_best, ncc)
        if best_cost > c.max_cost:
            res.reason = f"cost {best_cost:.2f} > {c.max_cost}"
        elif best_vis < c.min_visible:
            res.reason = f"overlap {best_vis:.2f} < {c.min_visible}"
        elif margin < c.min_margin:
            res.reason = f"ambiguous: margin {margin:.3f} < {c.min_margin}"
        elif res.distance >= c.max_distance:
            res.reason = f"distance {res.distance:.2f} m >= {c.max_distance}"
        elif ncc < c.min_ncc:
            res.reason = f"texture disagrees: NCC {ncc:.2f} < {c.min_ncc}"
        else:
            res.ok, res.reason = True, f"aligned: cost {best_cost:.2f}, overlap {best_vis:.2f}"
        return res


def _close(a: np.ndarray, b: np.ndarray, cfg: DirectAlignConfig) -> bool:
    """Poses (theta, tx, tz) within the distinctness radius and yaw of each other."""
    dyaw = abs((a[0] - b[0] + math.pi) % (2 * math.pi) - math.pi)
    return bool(np.hypot(a[1] - b[1], a[2] - b[2]) < cfg.distinct_radius and dyaw < math.radians(cfg.distinct_yaw_deg))
