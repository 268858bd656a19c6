"""Render-and-compare check of a goal estimate (our addition, before the agent STOPs): the episode's RNR-Map is
rendered by F_dec at the estimated goal camera pose and its depth compared with the goal's own depth.

Why: the last mile's matches (keypoints + PnP, or the direct planar alignment) compare the goal view with the
*current* view only, so a place whose visible part looks like the goal (the same materials, a similar wall) passes
them; the map holds everything the agent has seen around it (the look-around included), so the whole goal view can
be checked against it. On the STOPs of 42 val-split episodes (``benchmarks/diagnostics/stop_features.py``) the 24
correct ones rendered the goal view with a depth error of 0.04-0.46 m; 3 of the 9 wrong ones (1.9-6.6 m from the
goal) above 0.5 m, up to 0.92 m (NAVIGATION.md). On the test split it also rejected true goals (0.55-0.68 m: the
estimate's heading or the map's rendering off), as many as false STOPs it removed, so the agent has it off by
default (``NavAgentConfig.render_check``).
"""

from dataclasses import dataclass

import cv2
import numpy as np
import torch
from jaxtyping import Float, UInt8

from rnr_viz.conventions import HFOV_DEG
from rnr_viz.geometry.camera import Intrinsics
from rnr_viz.geometry.transforms import Pose2D
from rnr_viz.model.rnr_map import MapState


@dataclass(frozen=True)
class RenderCheckConfig:
    """Render size and acceptance threshold."""

    size: int = 64
    """Square render side, pixels (64 x 64: ~50-80 ms on one core)."""
    max_depth_l1: float = 0.5
    """Largest accepted mean absolute depth error (metres) over the goal pixels with valid depth that the map
    renders (non-empty); just above the largest error of a correct val STOP (0.46 m)."""
    min_rendered: float = 0.5
    """Fewer rendered pixels than this fraction of the goal's valid ones: no verdict (the check passes)."""


@dataclass(frozen=True)
class RenderCheckResult:
    """Outcome of one check."""

    ok: bool
    depth_l1: float
    """Mean absolute depth error, metres (nan without a verdict)."""
    psnr: float
    """RGB PSNR of the render against the goal image, dB (reported, not thresholded)."""
    rendered: float
    """Fraction of the goal's valid-depth pixels the map renders."""

    @property
    def reason(self) -> str:
        if np.isnan(self.depth_l1):
            return f"no verdict: {self.rendered:.0%} rendered"
        return f"depth L1 {self.depth_l1:.2f} m, PSNR {self.psnr:.1f} dB"


class GoalRenderCheck:
    """The goal view prepared once per episode (resized to ``cfg.size``); :meth:`check` renders and compares."""

    def __init__(self, goal_rgb: UInt8[np.ndarray, "H W 3"], goal_depth: Float[np.ndarray, "H W"],
                 hfov_deg: float = HFOV_DEG, cfg: RenderCheckConfig = RenderCheckConfig()) -> None:
        if goal_rgb.shape[:2] != goal_depth.shape:
            raise ValueError(f"goal rgb {goal_rgb.shape} and depth {goal_depth.shape} differ in size")
        self.cfg = cfg
        s = cfg.size
        self.K = Intrinsics.from_hfov(s, s, hfov_deg)
        self.rgb_hw3 = cv2.resize(np.ascontiguousarray(goal_rgb), (s, s), interpolation=cv2.INTER_AREA
                                  ).astype(np.float32) / 255.0
        self.depth_hw = cv2.resize(np.asarray(goal_depth, np.float32), (s, s), interpolation=cv2.INTER_NEAREST)

    def check(self, model, state: MapState, goal_pose: Pose2D) -> RenderCheckResult:
        """Render ``state`` at ``goal_pose`` (map frame) and compare with the goal view."""
        with torch.no_grad():
            rgb, depth, _ = model.render(state, torch.tensor(goal_pose.as_array(), dtype=torch.float32), self.K)
        rgb_hw3, depth_hw = rgb.numpy(), depth.numpy()
        psnr = float(-10.0 * np.log10(max(float(((rgb_hw3 - self.rgb_hw3) ** 2).mean()), 1e-10)))
        valid = self.depth_hw > 0
        both = valid & (depth_hw > 0)
        rendered = float(both.sum() / max(int(valid.sum()), 1))
        if rendered < self.cfg.min_rendered:
            return RenderCheckResult(True, float("nan"), psnr, rendered)
        l1 = float(np.abs(depth_hw[both] - self.depth_hw[both]).mean())
        return RenderCheckResult(l1 <= self.cfg.max_depth_l1, l1, psnr, rendered)
