"""Last-mile goal estimation (RNR-Map supp. "Stopper Module", after SLING, Wasserman et al. 2022): keypoints matched
between the current view and the goal image, the current ones back-projected with depth, the goal camera's pose by
Perspective-n-Point (EPnP) inside RANSAC, and the goal camera centre ``-R^T t`` in the current camera frame.

This is the **OpenCV SIFT variant** of SLING's last mile: SLING and RNR-Map used SuperGlue matches; here SIFT
(``cv2.SIFT_create``) with Lowe's ratio test on images up-sampled ``upscale`` times (128 px views give too few
keypoints otherwise) and a low contrast threshold (our procedural textures are low-contrast), a known weaker matcher.
Failure (back to exploration) when fewer than ``min_inliers`` (20) RANSAC inliers remain, when the estimated distance
is ``>= max_distance`` (4 m), or - when the goal's depth is known (our goals are RGB-D) - when fewer than
``min_inliers`` matches agree in 3-D: both keypoints back-projected with their own depth, the current ones moved by
the PnP pose, within ``max_3d_residual`` of the goal ones, or when an estimate closer than ``consistency_distance``
moves too little of the current view onto the goal depth (``depth_consistency``). Measured on 160 view/goal pairs
0.3-1.5 m apart in 4 val apartments (``python -m rnr_viz.bench last_mile``).
"""

import math
from dataclasses import dataclass, replace

import cv2
import numpy as np
import torch
from jaxtyping import Float, UInt8

from rnr_viz.geometry.camera import Intrinsics, project, unproject
from rnr_viz.geometry.transforms import Pose2D, T_agent_cam, wrap_angle


@dataclass(frozen=True)
class LastMileConfig:
    """Matching and PnP parameters."""

    ratio: float = 0.85
    """Lowe ratio-test threshold."""
    contrast_threshold: float = 0.01
    """SIFT detector contrast threshold (OpenCV default 0.04 finds too few keypoints on our textures)."""
    max_3d_residual: float = 0.25
    """3-D check (with the goal depth): a match agrees when its points are within this after the PnP pose, metres."""
    min_agree_fraction: float = 0.5
    """... and at least this fraction of the RANSAC inliers must agree in 3-D (a pose that many 2-D inliers support
    but few 3-D points confirm is a wrong one: measured in false-STOP episodes, e.g. 117 inliers / 23 agreeing)."""
    min_matches: int = 20
    """Fewer ratio-test matches (with valid depth) than this fail before PnP."""
    min_inliers: int = 20
    """Fewer RANSAC inliers than this fail (the paper's threshold)."""
    max_distance: float = 4.0
    """Estimates this far or farther fail, metres."""
    upscale: float = 2.0
    """Images are resized by this factor before SIFT."""
    reprojection_error: float = 8.0
    """RANSAC inlier threshold in goal-image pixels (of the original resolution); 8 px recovered 6 of 16 apartment
    pairs 0.5-2 m apart vs 2 of 16 at 4 px (measured, NAVIGATION.md)."""
    ransac_iterations: int = 200
    """RANSAC iterations."""
    n_features: int = 1000
    """SIFT features per image."""
    seed: int = 0
    """Seeds OpenCV's RNG before RANSAC (deterministic estimates)."""
    max_tilt_deg: float = 15.0
    """Largest angle between the two cameras' vertical axes: the agent's level camera only turns about the vertical,
    so a pose tilted more is a wrong PnP solution (in two false-STOP test episodes: 18 to 178 deg, i.e. flipped;
    true estimates: median 1.2 deg, 99th percentile 11.5 deg within 0.5 m of the goal, 206 views; 22 deg within
    3 m, 68 views; ``benchmarks/diagnostics/near_check.py``). 180 disables the check (other cameras' goal images)."""
    near_distance: float = 0.5
    """Consistency check: an estimate closer than this (metres) and turned less than ``near_angle_deg`` ..."""
    near_angle_deg: float = 15.0
    """... must come with near-identical images (repetitive textures give such degenerate 'identity' poses)."""
    max_near_difference: float = 20.0
    """Largest mean absolute grey-level difference (0-255) accepted for such a near-identity estimate, between the
    current view warped into the goal camera by the estimated pose (``warped_difference``, with the goal depth) and
    the goal image. Comparing the raw images instead rejected 54 % of true estimates 0-0.5 m from the goal (their
    raw difference: median 20.9, 95th percentile 29.7; warped: 7.1 / 13.0; ``benchmarks/diagnostics/near_check.py``)."""
    min_depth_consistency: float = 0.9
    """With the goal depth: an estimate closer than ``consistency_distance`` fails when less than this fraction of
    the current view's pixels that its pose moves into the goal image agree there with the goal depth
    (``depth_consistency``). Wrong PnP poses on repeated floor / wall textures put the goal under the agent while
    it is 1-3.6 m away, and the 3-D check at the keypoints passes them (the matched points lie on the same plane):
    NAVIGATION.md. 0 disables the check."""
    consistency_distance: float = 0.6
    """Estimates at least this far are not depth-checked, metres."""


@dataclass
class LastMileResult:
    """Outcome of one estimation."""

    ok: bool
    matches: int
    inliers: int
    reason: str
    """"ok" or why it failed."""
    goal_cam: Float[np.ndarray, "3"] | None = None
    """Goal camera centre in the current OpenCV camera frame, metres."""
    R_goal_cur: Float[np.ndarray, "3 3"] | None = None
    """Rotation mapping current-camera points into the goal camera frame."""
    agree_3d: int = -1
    """Matches consistent in 3-D with the goal depth (-1: not checked)."""

    @property
    def distance(self) -> float:
        """Horizontal distance to the goal camera, metres (inf when unknown)."""
        if self.goal_cam is None:
            return float("inf")
        return float(np.hypot(self.goal_cam[0], self.goal_cam[2]))


def _gray(rgb: UInt8[np.ndarray, "H W 3"], scale: float) -> np.ndarray:
    g = cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2GRAY)
    if scale != 1.0:
        g = cv2.resize(g, None, fx=scale, fy=scale, interpolation=cv2.INTER_LINEAR)
    return g


_EXACT_INT_LIMIT = 2.0 ** 24
"""float32 holds every integer below this exactly."""


def _integer_valued(desc: Float[np.ndarray, "N D"]) -> bool:
    """Whether descriptors are whole numbers small enough that their squared distances are exact in float32
    (OpenCV's SIFT writes whole numbers 0-255, L2 norm ~512)."""
    d = np.asarray(desc, np.float32)
    return bool(np.array_equal(d, np.rint(d))) and float((d.astype(np.float64) ** 2).sum(1).max(initial=0.0)) * 4 \
        < _EXACT_INT_LIMIT


def ratio_test_matches(desc_q: Float[np.ndarray, "Nq D"], desc_t: Float[np.ndarray, "Nt D"], ratio: float
                       ) -> tuple[np.ndarray, np.ndarray]:
    """Lowe's ratio test on each query descriptor's two nearest train descriptors (L2): (query, train) indices of
    the kept matches, in query order. For integer-valued descriptors (:func:`_integer_valued`) every squared
    distance ``|q|^2 + |t|^2 - 2 q.t`` is a whole number below 2^24, so one float32 matrix product gives it exactly,
    whatever order the sums run in; its float32 square root is then the distance ``cv2.BFMatcher(cv2.NORM_L2)``
    reports, and the kept matches are those of ``knnMatch(k=2)`` + the ratio test (a tie for the nearest fails the
    test either way), several times faster (``tests/navigation/test_last_mile.py`` checks the two agree)."""
    if len(desc_q) == 0 or len(desc_t) < 2:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    q = torch.from_numpy(np.ascontiguousarray(desc_q, np.float32))
    t = torch.from_numpy(np.ascontiguousarray(desc_t, np.float32))
    sq_q, sq_t = (q * q).sum(1), (t * t).sum(1)
    d2_qt = torch.addmm(sq_q[:, None] + sq_t[None, :], q, t.T, alpha=-2.0)  # (Nq, Nt) |q - t|^2, exact
    d2_two, nearest = torch.topk(d2_qt, 2, dim=1, largest=False)  # (Nq, 2), ascending
    d_two = torch.sqrt(d2_two).numpy().astype(np.float64)
    keep = d_two[:, 0] < ratio * d_two[:, 1]
    return np.flatnonzero(keep).astype(np.int64), nearest[:, 0].numpy()[keep].astype(np.int64)


WARP_STRIDE = 2
"""Every n-th pixel of the current view is moved into the goal camera by the two warp checks."""
WARP_DEPTH_TOLERANCE = 0.15
"""Depth agreement of a warped pixel with the goal depth, metres (scaled by max(1, z))."""


class GoalMatcher:
    """SIFT features of the goal image, computed once per episode, matched against each current view.

    Args:
        goal_rgb: the goal image.
        K: intrinsics of the goal and current images (same camera).
        cfg: parameters.
    """

    def __init__(self, goal_rgb: UInt8[np.ndarray, "H W 3"], K: Intrinsics, cfg: LastMileConfig = LastMileConfig(),
                 goal_depth: Float[np.ndarray, "H W"] | None = None) -> None:
        if goal_rgb.shape[:2] != K.hw:
            raise ValueError(f"goal image is {goal_rgb.shape[:2]} but intrinsics are for {K.hw}")
        if goal_depth is not None and goal_depth.shape != goal_rgb.shape[:2]:
            raise ValueError(f"goal depth is {goal_depth.shape} but the goal image is {goal_rgb.shape[:2]}")
        self.cfg, self.K = cfg, K
        self._goal_depth = None if goal_depth is None else np.asarray(goal_depth, np.float64)
        self._sift = cv2.SIFT_create(nfeatures=cfg.n_features, contrastThreshold=cfg.contrast_threshold)
        self._matcher = cv2.BFMatcher(cv2.NORM_L2)
        kp, self._goal_desc = self._sift.detectAndCompute(_gray(goal_rgb, cfg.upscale), None)
        self._goal_exact = self._goal_desc is not None and _integer_valued(self._goal_desc)
        self._goal_gray = _gray(goal_rgb, 1.0).astype(np.float32)
        self._goal_uv = np.array([k.pt for k in kp], np.float64).reshape(-1, 2) / cfg.upscale

    def match(self, rgb: UInt8[np.ndarray, "H W 3"]) -> tuple[np.ndarray, np.ndarray]:
        """Ratio-test matches: current (u, v) and goal (u, v) image coordinates, (M, 2) each."""
        kp, desc = self._sift.detectAndCompute(_gray(rgb, self.cfg.upscale), None)
        if desc is None or self._goal_desc is None or len(kp) < 2 or len(self._goal_desc) < 2:
            return np.zeros((0, 2)), np.zeros((0, 2))
        cur_uv = np.array([k.pt for k in kp], np.float64) / self.cfg.upscale
        if self._goal_exact and _integer_valued(desc):
            qi, ti = ratio_test_matches(desc, self._goal_desc, self.cfg.ratio)
        else:  # not OpenCV SIFT's integer-valued descriptors: the brute-force matcher itself
            pairs = self._matcher.knnMatch(desc, self._goal_desc, k=2)
            good = [p[0] for p in pairs if len(p) == 2 and p[0].distance < self.cfg.ratio * p[1].distance]
            qi = np.array([m.queryIdx for m in good], np.int64)
            ti = np.array([m.trainIdx for m in good], np.int64)
        if not len(qi):
            return np.zeros((0, 2)), np.zeros((0, 2))
        return cur_uv[qi], self._goal_uv[ti]

    def estimate(self, rgb: UInt8[np.ndarray, "H W 3"], depth: Float[np.ndarray, "H W"],
                 min_inliers: int | None = None) -> LastMileResult:
        """Goal camera pose relative to the current camera from one RGB-D view. ``min_inliers`` overrides the
        configured match and inlier thresholds (``min_matches``, ``min_inliers``) for this call."""
        cfg = self.cfg if min_inliers is None else replace(self.cfg, min_matches=min_inliers, min_inliers=min_inliers)
        cur_uv, goal_uv = self.match(rgb)
        res = solve_goal_pose(cur_uv, goal_uv, depth, self.K, cfg)
        if res.ok and self._goal_depth is not None:
            res.agree_3d = agreement_3d(res, cur_uv, goal_uv, depth, self._goal_depth, self.K, self.cfg.max_3d_residual)
            need = max(cfg.min_inliers, math.ceil(self.cfg.min_agree_fraction * res.inliers))
            if res.agree_3d < need:
                return LastMileResult(False, res.matches, res.inliers,
                                      f"{res.agree_3d} matches agree in 3-D < {need}", agree_3d=res.agree_3d)
        warp = None  # the current view moved into the goal camera by the pose: shared by the two checks below
        if res.ok and self._goal_depth is not None and res.distance < max(self.cfg.consistency_distance,
                                                                            self.cfg.near_distance):
            warp = _warp_into_goal(res, depth, self._goal_depth, self.K, WARP_STRIDE, WARP_DEPTH_TOLERANCE)
        if warp is not None and res.distance < self.cfg.consistency_distance and self.cfg.min_depth_consistency > 0:
            cons = _consistent_fraction(warp)
            if cons < self.cfg.min_depth_consistency:
                return LastMileResult(False, res.matches, res.inliers,
                                      f"depth agrees at {cons:.0%} of the view < {self.cfg.min_depth_consistency:.0%}",
                                      agree_3d=res.agree_3d)
        if res.ok and res.distance < self.cfg.near_distance:
            angle = math.degrees(math.acos(max(-1.0, min(1.0, (float(np.trace(res.R_goal_cur)) - 1.0) / 2.0))))
            gray = _gray(rgb, 1.0).astype(np.float32)
            if self._goal_depth is None:  # no goal depth: the images compared as they are
                diff = float(np.abs(gray - self._goal_gray).mean())
            else:  # the current view warped into the goal camera by the estimated pose, then compared
                diff, _ = _grey_difference(warp, gray, self._goal_gray)
            if angle < self.cfg.near_angle_deg and diff > self.cfg.max_near_difference:
                return LastMileResult(False, res.matches, res.inliers,
                                      f"near-identity pose but images differ ({diff:.0f} grey levels)")
        return res


def solve_goal_pose(cur_uv: Float[np.ndarray, "M 2"], goal_uv: Float[np.ndarray, "M 2"], depth: Float[np.ndarray, "H W"],
                    K: Intrinsics, cfg: LastMileConfig = LastMileConfig()) -> LastMileResult:
    """EPnP + RANSAC on matched keypoints: current keypoints back-projected with ``depth`` (z-depth, metres) are the
    3-D points, the goal keypoints their 2-D projections in the goal image.

    Returns ``goal_cam = -R^T t``, the goal camera centre in the current camera frame, where (R, t) maps current
    camera points into the goal camera frame.
    """
    H, W = depth.shape
    if len(cur_uv) != len(goal_uv):
        raise ValueError(f"{len(cur_uv)} current vs {len(goal_uv)} goal points")
    if len(cur_uv):
        px = np.clip(np.floor(cur_uv).astype(np.int64), 0, [W - 1, H - 1])
        d = depth[px[:, 1], px[:, 0]].astype(np.float64)
        keep = (d > 0) & np.isfinite(d)
        cur_uv, goal_uv, d = cur_uv[keep], goal_uv[keep], d[keep]
    n = len(cur_uv)
    if n < max(cfg.min_matches, 4):
        return LastMileResult(False, n, 0, f"{n} matches < {cfg.min_matches}")
    obj = unproject(K, cur_uv, d)
    cv2.setRNGSeed(cfg.seed)
    ok, rvec, tvec, inl = cv2.solvePnPRansac(obj.astype(np.float64), goal_uv.astype(np.float64), K.matrix(), None,
                                             iterationsCount=cfg.ransac_iterations,
                                             reprojectionError=cfg.reprojection_error, confidence=0.999,
                                             flags=cv2.SOLVEPNP_EPNP)
    n_in = 0 if inl is None else len(inl)
    if not ok or n_in < cfg.min_inliers:
        return LastMileResult(False, n, n_in, f"{n_in} inliers < {cfg.min_inliers}")
    R, _ = cv2.Rodrigues(rvec)
    t = tvec.reshape(3)
    tilt = math.degrees(math.acos(max(-1.0, min(1.0, float(R[1, 1])))))
    if tilt > cfg.max_tilt_deg:
        return LastMileResult(False, n, n_in, f"pose tilted {tilt:.0f} deg (the camera only turns about the vertical)")
    centre = -R.T @ t
    res = LastMileResult(True, n, n_in, "ok", centre, R)
    if res.distance >= cfg.max_distance:
        return LastMileResult(False, n, n_in, f"distance {res.distance:.2f} m >= {cfg.max_distance}", centre, R)
    return res


def agreement_3d(res: LastMileResult, cur_uv: Float[np.ndarray, "M 2"], goal_uv: Float[np.ndarray, "M 2"],
                 depth: Float[np.ndarray, "H W"], goal_depth: Float[np.ndarray, "H W"], K: Intrinsics,
                 max_residual: float) -> int:
    """How many matches agree in 3-D with the PnP pose: current and goal keypoints back-projected with their own
    depth, the current points moved into the goal camera by (R, t = -R c), within ``max_residual`` metres."""
    if res.R_goal_cur is None or res.goal_cam is None or len(cur_uv) == 0:
        return 0
    H, W = depth.shape
    pc = np.clip(np.floor(cur_uv).astype(np.int64), 0, [W - 1, H - 1])
    pg = np.clip(np.floor(goal_uv).astype(np.int64), 0, [W - 1, H - 1])
    dc = depth[pc[:, 1], pc[:, 0]].astype(np.float64)
    dg = goal_depth[pg[:, 1], pg[:, 0]].astype(np.float64)
    keep = (dc > 0) & (dg > 0) & np.isfinite(dc) & np.isfinite(dg)
    if not keep.any():
        return 0
    R = res.R_goal_cur
    moved = unproject(K, cur_uv[keep], dc[keep]) @ R.T - R @ res.goal_cam
    return int((np.linalg.norm(moved - unproject(K, goal_uv[keep], dg[keep]), axis=1) < max_residual).sum())


def _warp_into_goal(res: LastMileResult, depth: Float[np.ndarray, "H W"], goal_depth: Float[np.ndarray, "H W"],
                    K: Intrinsics, stride: int, depth_tolerance: float) -> dict[str, np.ndarray] | None:
    """The current view's pixels (every ``stride``-th, valid depth) moved into the goal camera by (R, t = -R c):
    those landing in front of it and inside its image (``u, v`` current pixel, ``gu, gv`` goal pixel) and whether
    the goal depth there agrees (``visible``: within ``depth_tolerance`` x max(1, depth)); ``n_all`` sampled
    pixels. None without a pose."""
    if res.R_goal_cur is None or res.goal_cam is None:
        return None
    H, W = depth.shape
    v, u = np.mgrid[0:H:stride, 0:W:stride]
    v, u = v.ravel(), u.ravel()
    d = depth[v, u].astype(np.float64)
    ok = (d > 0) & np.isfinite(d)
    uv = np.stack([u[ok] + 0.5, v[ok] + 0.5], -1)
    R = res.R_goal_cur
    p_goal = unproject(K, uv, d[ok]) @ R.T - R @ res.goal_cam
    z = p_goal[:, 2]
    front = z > 0.05
    guv, _ = project(K, p_goal[front])
    gu, gv = np.floor(guv[:, 0]).astype(np.int64), np.floor(guv[:, 1]).astype(np.int64)
    inside = (gu >= 0) & (gu < W) & (gv >= 0) & (gv < H)
    src = np.flatnonzero(front)[inside]
    gu, gv, z_in = gu[inside], gv[inside], z[src]
    gd = goal_depth[gv, gu]
    visible = (gd > 0) & (np.abs(gd - z_in) < depth_tolerance * np.maximum(1.0, z_in))
    return {"u": u[ok][src], "v": v[ok][src], "gu": gu, "gv": gv, "visible": visible, "n_all": np.array(len(d))}


def warped_difference(res: LastMileResult, gray: Float[np.ndarray, "H W"], depth: Float[np.ndarray, "H W"],
                      goal_gray: Float[np.ndarray, "H W"], goal_depth: Float[np.ndarray, "H W"], K: Intrinsics,
                      stride: int = WARP_STRIDE, depth_tolerance: float = WARP_DEPTH_TOLERANCE) -> tuple[float, float]:
    """Photometric check of a PnP pose: the current view's pixels (every ``stride``-th, valid depth) moved into the
    goal camera by (R, t = -R c), compared with the goal image where the goal depth agrees (not occluded).

    Returns (mean absolute grey-level difference over the compared pixels, fraction of the sampled pixels compared);
    (inf, 0) when nothing lands in the goal view.
    """
    return _grey_difference(_warp_into_goal(res, depth, goal_depth, K, stride, depth_tolerance), gray, goal_gray)


def _grey_difference(w: dict[str, np.ndarray] | None, gray: Float[np.ndarray, "H W"],
                     goal_gray: Float[np.ndarray, "H W"]) -> tuple[float, float]:
    """:func:`warped_difference` of a computed warp (``_warp_into_goal``)."""
    if w is None or not w["visible"].any():
        return float("inf"), 0.0
    vis = w["visible"]
    cur = gray[w["v"][vis], w["u"][vis]].astype(np.float64)
    goal = goal_gray[w["gv"][vis], w["gu"][vis]].astype(np.float64)
    return float(np.abs(cur - goal).mean()), float(vis.sum()) / max(1, int(w["n_all"]))


def depth_consistency(res: LastMileResult, depth: Float[np.ndarray, "H W"], goal_depth: Float[np.ndarray, "H W"],
                      K: Intrinsics, stride: int = WARP_STRIDE, depth_tolerance: float = WARP_DEPTH_TOLERANCE) -> float:
    """Geometric check of a PnP pose: of the current view's pixels that the pose moves into the goal image, the
    fraction whose depth agrees with the goal depth there (``_warp_into_goal``); 0 when none lands there."""
    return _consistent_fraction(_warp_into_goal(res, depth, goal_depth, K, stride, depth_tolerance))


def _consistent_fraction(w: dict[str, np.ndarray] | None) -> float:
    """:func:`depth_consistency` of a computed warp (``_warp_into_goal``)."""
    if w is None or not len(w["visible"]):
        return 0.0
    return float(w["visible"].mean())


def goal_yaw_in_map(result: LastMileResult, pose: Pose2D) -> float:
    """The goal camera's yaw in the map frame (radians, positive = left), from the current map-frame pose."""
    if result.R_goal_cur is None:
        raise ValueError("no goal estimate in a failed last-mile result")
    f_cam = result.R_goal_cur.T @ np.array([0.0, 0.0, 1.0])  # the goal camera's optical axis, current camera frame
    f_agent = T_agent_cam()[:3, :3] @ f_cam
    return float(wrap_angle(pose.yaw + math.atan2(-f_agent[0], -f_agent[2])))  # forward = (-sin yaw, -cos yaw)


def goal_in_map(result: LastMileResult, pose: Pose2D) -> Float[np.ndarray, "2"]:
    """The goal camera's floor position (x_m, z_m) in the map frame, from the current map-frame pose."""
    if result.goal_cam is None:
        raise ValueError("no goal estimate in a failed last-mile result")
    p_agent = T_agent_cam() @ np.append(result.goal_cam, 1.0)
    return pose.apply(np.array([p_agent[0], p_agent[2]]))


@dataclass(frozen=True)
class VoteConfig:
    """When single last-mile estimates become the agent's goal (our addition; the paper trusts one PnP solution)."""

    needed: int = 2
    """Estimates (from different steps) that must agree before the agent commits to a goal position; 1 = trust
    every estimate. A single wrong PnP solution was behind most false STOPs (5 of 8 diagnosed test episodes)."""
    radius: float = 0.75
    """Estimates within this of each other agree, metres."""
    memory: int = 60
    """Estimates older than this many steps are forgotten."""
    refine_radius: float = 1.0
    """Once committed, an estimate within this of the goal replaces it (closer views are more precise); farther
    ones are votes for another position."""


class GoalVoter:
    """Accumulates map-frame goal estimates; a position is accepted once ``needed`` recent estimates agree."""

    def __init__(self, cfg: VoteConfig = VoteConfig()) -> None:
        self.cfg = cfg
        self.estimates: list[tuple[int, np.ndarray]] = []

    def add(self, xz: Float[np.ndarray, "2"], step: int) -> Float[np.ndarray, "2"] | None:
        """Record an estimate made at ``step``; the mean of the agreeing recent estimates when there are enough."""
        c = self.cfg
        xz = np.asarray(xz, np.float64)
        self.estimates = [(t, p) for t, p in self.estimates if step - t < c.memory] + [(step, xz)]
        close = [p for _, p in self.estimates if np.linalg.norm(p - xz) <= c.radius]
        if len(close) < c.needed:
            return None
        return np.mean(close, axis=0)

    def forget(self, xz: Float[np.ndarray, "2"], radius: float) -> None:
        """Drop the recorded estimates closer than ``radius`` to ``xz``."""
        self.estimates = [(t, p) for t, p in self.estimates if np.linalg.norm(p - np.asarray(xz)) >= radius]

    def support(self, xz: Float[np.ndarray, "2"]) -> int:
        """Recent estimates within ``radius`` of ``xz``."""
        return sum(np.linalg.norm(p - np.asarray(xz)) <= self.cfg.radius for _, p in self.estimates)
