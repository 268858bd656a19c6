"""Render verification of F_loc's peaks: the renderable map checks its own image-based localization.

F_loc's heatmap is often multi-modal (repeated furniture, symmetric rooms): on the val split its highest peak is
within 1 m of the truth for 95 % of the queries, one of its three highest (1 m apart) for 99.5 %
(``benchmarks/diagnostics/loc_topk.py``). The paper points out that the map is renderable, so a localization can be
checked against the image itself (Sec. 4, "a user has an option to utilize the renderable property"). Here each of
the ``peaks`` highest local maxima of the heatmap (non-maximum suppression over ``nms_cells``) becomes a candidate
pose: its sub-cell position (:func:`subcell_peak`, as :func:`decode`) and the heading of its best rotation channel
plus each of ``yaw_offsets_deg`` (the rotations are 360 / R degrees apart). The decoder renders ``pixels`` sampled
valid-depth pixels of the query from every candidate in one batch, and the candidate with the lowest F_track loss
(L1 rgb + L1 depth / 10, :func:`photometric_loss`) is the answer, unless it is not ``margin`` lower than the first
peak's best. Chosen on the val split (``benchmarks/diagnostics/loc_verify.py val 200 16``, 1,056 queries): 3 peaks
x (-10, 0, +10 deg), renders of 16 x 16 against the query area-averaged to 16 x 16, margin 0.1: recall at 0.25 /
0.5 / 1 m 72.4 / 92.2 / 97.1 % against F_loc's 71.4 / 90.0 / 95.3 %; sampled full-resolution pixels instead made it
worse (69.0 / 89.2 / 94.8 %: a candidate a few cm and degrees off does not match pixel for pixel).

Frames: candidate poses are map-frame (x_m, z_m, yaw) as in :mod:`rnr_viz.geometry.transforms`; heatmap cells are
(row, col) with x = (col - W // 2) * cell_size, z = (row - H // 2) * cell_size, as :func:`decode`.
"""

import math
from dataclasses import dataclass

import numpy as np
import torch
from jaxtyping import Float

from rnr_viz.geometry.camera import Intrinsics
from rnr_viz.geometry.transforms import pose2d_to_cam_torch
from rnr_viz.model.decoder import camera_rays_map
from rnr_viz.model.localizer import PEAK_RADIUS, LocalizationResult, subcell_peak
from rnr_viz.model.rnr_map import MapState, RNRMap
from rnr_viz.model.tracker import photometric_loss


@dataclass(frozen=True)
class VerifyConfig:
    """Render verification settings (measured choices: LOCALIZER_CARD.md)."""

    peaks: int = 3
    """Heatmap peaks tried, highest first."""
    nms_cells: int = 4
    """A peak suppresses the (2 nms_cells + 1)^2 cells around it (4 cells = 1 m)."""
    yaw_offsets_deg: tuple[float, ...] = (-10.0, 0.0, 10.0)
    """Headings tried per peak, relative to its best rotation channel's."""
    pixels: int = 200
    """Query pixels rendered per candidate (valid depth only; with ``resolution`` 0)."""
    resolution: int = 16
    """> 0: render each candidate as a ``resolution`` x ``resolution`` image and compare it with the query
    area-averaged to that size (coarse, so a candidate a few cm or degrees off still matches); 0: ``pixels`` sampled
    full-resolution pixels."""
    margin: float = 0.1
    """Another peak replaces F_loc's own (the first) only when its lowest loss is below ``(1 - margin)`` times the
    first peak's lowest: the heatmap's ranking stands unless the renders clearly disagree."""
    max_depth: float = 10.0
    """Depth normaliser and validity limit, metres."""
    seed: int = 0
    """Seed of the pixel sample (fixed per call: the same query gives the same answer)."""

    def __post_init__(self) -> None:
        if self.peaks < 1 or self.pixels < 1 or not self.yaw_offsets_deg:
            raise ValueError(f"need peaks >= 1, pixels >= 1 and a yaw offset, got {self.peaks}, {self.pixels}, "
                             f"{self.yaw_offsets_deg}")


@dataclass
class VerifiedPose:
    """The chosen candidate and every candidate's score."""

    xz: tuple[float, float]
    """Map-frame (x_m, z_m) of the chosen candidate."""
    yaw: float
    """Its heading, radians."""
    peak: int
    """Rank of the chosen peak (0 = F_loc's own argmax)."""
    candidates: Float[np.ndarray, "P Y 3"]
    """(x_m, z_m, yaw) per peak and heading offset."""
    losses: Float[np.ndarray, "P Y"]
    """Photometric loss of each candidate's render (lower = better)."""


def heatmap_peaks(heat: Float[np.ndarray, "Hm Wm"], k: int, nms_cells: int) -> list[tuple[int, int]]:
    """Up to ``k`` (row, col) cells of ``heat`` in decreasing order, each suppressing its (2 nms + 1)^2 window;
    cells of zero probability (outside the support) are never returned."""
    h = np.array(heat, dtype=np.float64, copy=True)
    out: list[tuple[int, int]] = []
    for _ in range(k):
        r, c = np.unravel_index(int(np.argmax(h)), h.shape)
        if h[r, c] <= 0:
            break
        out.append((int(r), int(c)))
        h[max(r - nms_cells, 0): r + nms_cells + 1, max(c - nms_cells, 0): c + nms_cells + 1] = 0.0
    return out


def candidate_poses(result: LocalizationResult, cfg: VerifyConfig, cell_size: float) -> Float[np.ndarray, "P Y 3"]:
    """(x_m, z_m, yaw) for each of the heatmap's peaks and heading offsets (see the module docstring)."""
    if result.rotation_scores is None:
        raise ValueError("verification needs the rotation scores of a LocalizationResult (localize() fills them)")
    heat = np.asarray(result.heatmap)
    H, W = heat.shape
    R = result.rotation_scores.shape[0]
    offsets = np.radians(np.asarray(cfg.yaw_offsets_deg, dtype=np.float64))
    cands = []
    for r, c in heatmap_peaks(heat, cfg.peaks, cfg.nms_cells):
        rc = subcell_peak(torch.from_numpy(heat).float()[None], torch.tensor([r]), torch.tensor([c]), PEAK_RADIUS)
        x, z = (float(rc[0, 1]) - W // 2) * cell_size, (float(rc[0, 0]) - H // 2) * cell_size
        yaw0 = int(np.argmax(result.rotation_scores[:, r, c])) * 2.0 * math.pi / R
        cands.append([[x, z, math.remainder(yaw0 + o, 2.0 * math.pi)] for o in offsets])
    return np.asarray(cands, dtype=np.float64).reshape(-1, len(offsets), 3)


@torch.no_grad()
def verify_peaks(model: RNRMap, state: MapState, result: LocalizationResult, rgb: Float[torch.Tensor, "3 H W"],
                 depth: Float[torch.Tensor, "H W"], cfg: VerifyConfig = VerifyConfig()) -> VerifiedPose:
    """Choose among F_loc's peaks by rendering the query from each (rgb in [0, 1], z-depth metres)."""
    cands = candidate_poses(result, cfg, model.cfg.map.cell_size)  # (P, Y, 3)
    P, Y = cands.shape[:2]
    if cfg.resolution > 0:  # coarse images: area-averaged query, every valid low-resolution pixel
        rgb = torch.nn.functional.adaptive_avg_pool2d(rgb[None], cfg.resolution)[0]
        ok = ((depth > 0) & (depth < cfg.max_depth)).float()
        d_sum = torch.nn.functional.adaptive_avg_pool2d((depth * ok)[None, None], cfg.resolution)[0, 0]
        w = torch.nn.functional.adaptive_avg_pool2d(ok[None, None], cfg.resolution)[0, 0]
        depth = torch.where(w > 0.5, d_sum / w.clamp_min(1e-6), torch.zeros_like(d_sum))
    H, W = depth.shape
    K = Intrinsics.from_hfov(H, W)
    valid = ((depth > 0) & (depth < cfg.max_depth)).reshape(-1).nonzero().squeeze(1)
    if valid.numel() == 0:
        raise ValueError("the query has no valid depth pixel to verify against")
    if cfg.resolution > 0:
        pix = valid
    else:
        gen = torch.Generator().manual_seed(cfg.seed)
        pix = valid[torch.randperm(valid.numel(), generator=gen)[: cfg.pixels]]  # (N,)
    gt_rgb = rgb.permute(1, 2, 0).reshape(-1, 3)[pix]  # (N, 3)
    gt_depth = depth.reshape(-1)[pix]  # (N,)
    renderer = model.renderer
    pm = renderer.prepare(state.latents, state.counts)
    rays = [camera_rays_map(pose2d_to_cam_torch(torch.tensor(p, dtype=torch.float32)), K, pix)
            for p in cands.reshape(-1, 3)]
    out = renderer.render_prepared(pm, torch.cat([o for o, _ in rays]), torch.cat([d for _, d in rays]))
    n = pix.numel()
    losses = np.array([float(photometric_loss(out.rgb[i * n:(i + 1) * n], out.depth[i * n:(i + 1) * n], gt_rgb,
                                              gt_depth, 1.0, cfg.max_depth))
                       for i in range(P * Y)]).reshape(P, Y)
    p, y = np.unravel_index(int(np.argmin(losses)), losses.shape)
    if losses[p, y] > (1.0 - cfg.margin) * losses[0].min():  # not clearly better than the first peak: keep it
        p, y = 0, int(np.argmin(losses[0]))
    best = cands[p, y]
    return VerifiedPose((float(best[0]), float(best[1])), float(best[2]), int(p), cands, losses)
