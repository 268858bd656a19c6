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

Pose search (``refine_stages``, on by default since 2026-12-25): a candidate is a heatmap position and a rotation
channel's heading, so it lies up to a cell and 10 degrees off; a coarse-to-fine 3 x 3 x 3 grid search of (x, z, yaw)
(steps 0.2 / 0.1 / 0.05 / 0.025 m and 6 / 4 / 2 / 1 deg) on the same coarse render loss moves it to the render's
minimum, and with ``refine_all`` every peak runs the first ``choice_stages`` (2) stages before the choice, so the
peaks are compared near their best poses; the chosen one then runs the rest. Chosen on 211 val queries
(``benchmarks/diagnostics/loc_refine.py``, all 4 stages before the choice): recall at 0.25 / 0.5 / 1 m 87.7 / 96.7 /
98.1 % at 12 x 12 against 74.9 / 91.0 / 95.3 % for the verification alone and 75.4 / 91.9 / 96.7 % for F_loc, about
2 s per query on one core (the chosen peak only: 86.7 / 95.7 / 96.2 %, 0.7 s). Two stages before the choice instead
of four recalled as much on 1,056 val queries with 225 renders per query instead of 333
(``benchmarks/diagnostics/loc_choice.py``); numbers on the test split in LOCALIZER_CARD.md.

Frames: candidate poses are map-frame (x_m, z_m, yaw) as in :mod:`rnr_viz.geometry.transforms`; heatmap cells are
(row, col) with x = (col - W // 2) * cell_size, z = (row - H // 2) * cell_size, as :func:`decode`.
"""

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch
from jaxtyping import Float

from rnr_viz.geometry.camera import Intrinsics
from rnr_viz.geometry.transforms import pose2d_to_cam_torch
from rnr_viz.model.decoder import LatentRenderer, PreparedMap, camera_rays_map
from rnr_viz.model.localizer import PEAK_RADIUS, LocalizationResult, subcell_peak
from rnr_viz.model.rnr_map import MapState, RNRMap
from rnr_viz.model.tracker import photometric_loss

RENDER_CHUNK = 2048
"""Rays rendered per call: 27 poses x 256 pixels in chunks of 2,048 took 242 ms against 300 ms in one call
(1 thread)."""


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
    resolution: int = 12
    """> 0: render each candidate as a ``resolution`` x ``resolution`` image and compare it with the query
    area-averaged to that size (coarse, so a candidate a few cm or degrees off still matches); 0: ``pixels`` sampled
    full-resolution pixels. 16 until the pose search; with it, 12 is within 0-4 of 211 val queries of 16 at 0.58x
    the time."""
    margin: float = 0.1
    """Another peak replaces F_loc's own (the first) only when its lowest loss is below ``(1 - margin)`` times the
    first peak's lowest: the heatmap's ranking stands unless the renders clearly disagree."""
    max_depth: float = 10.0
    """Depth normaliser and validity limit, metres."""
    seed: int = 0
    """Seed of the pixel sample (fixed per call: the same query gives the same answer)."""
    refine_stages: tuple[tuple[float, float], ...] = ((0.2, 6.0), (0.1, 4.0), (0.05, 2.0), (0.025, 1.0))
    """Coarse-to-fine pose search after (or, with ``refine_all``, before) the choice: per stage ``(step_m,
    yaw_step_deg)`` the 3 x 3 x 3 poses (x, z, yaw) +-step around the current best are rendered like the candidates
    and the lowest-loss one kept (the current pose is among them, so the loss never rises). Empty: off."""
    refine_all: bool = True
    """Refine every peak's best heading, then choose among the refined poses (with ``margin``): a candidate a cell
    and some degrees off its true pose renders worse than a wrong place seen exactly, so refined losses tell the
    peaks apart better. Costs ``choice_stages`` stages per peak on top of refining the chosen one only."""
    choice_stages: int = 2
    """With ``refine_all``: the first stages of ``refine_stages`` that every peak runs before the choice; the chosen
    peak then runs the rest. 2 recalled as much as all 4 on 1,056 val queries (87.9 / 96.7 / 97.6 % against 87.4 /
    96.4 / 97.6 % at 0.25 / 0.5 / 1 m) with 225 renders per query instead of 333
    (``benchmarks/diagnostics/loc_choice.py``)."""

    def __post_init__(self) -> None:
        if self.peaks < 1 or self.pixels < 1 or not self.yaw_offsets_deg:
            raise ValueError(f"need peaks >= 1, pixels >= 1 and a yaw offset, got {self.peaks}, {self.pixels}, "
                             f"{self.yaw_offsets_deg}")
        if any(len(st) != 2 or st[0] <= 0 or st[1] < 0 for st in self.refine_stages):
            raise ValueError(f"refine_stages must be (step_m > 0, yaw_step_deg >= 0) pairs, got {self.refine_stages}")
        if self.choice_stages < 0:
            raise ValueError(f"choice_stages must be >= 0, got {self.choice_stages}")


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
    unrefined: tuple[float, float, float] | None = None
    """(x_m, z_m, yaw) of the chosen candidate before the pose search (None: no search, ``refine_stages`` empty)."""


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


def coarse_target(rgb: Float[torch.Tensor, "3 H W"], depth: Float[torch.Tensor, "H W"], cfg: VerifyConfig
                  ) -> tuple[Intrinsics, torch.Tensor, Float[torch.Tensor, "N 3"], Float[torch.Tensor, "N"]]:
    """(intrinsics of the compared image, its flat pixel indices, their rgb and depth): the query area-averaged to
    ``resolution`` (a low-resolution pixel is valid where over half of its pixels have valid depth), or ``pixels``
    sampled valid full-resolution pixels with ``resolution`` 0."""
    if cfg.resolution > 0:
        rgb = torch.nn.functional.adaptive_avg_pool2d(rgb[None], cfg.resolution)[0]
        ok = ((depth > 0) & (depth < cfg.max_depth)).float()
        d_sum = torch.nn.functional.adaptive_avg_pool2d((depth * ok)[None, None], cfg.resolution)[0, 0]
        w = torch.nn.functional.adaptive_avg_pool2d(ok[None, None], cfg.resolution)[0, 0]
        depth = torch.where(w > 0.5, d_sum / w.clamp_min(1e-6), torch.zeros_like(d_sum))
    H, W = depth.shape
    valid = ((depth > 0) & (depth < cfg.max_depth)).reshape(-1).nonzero().squeeze(1)
    if valid.numel() == 0:
        raise ValueError("the query has no valid depth pixel to verify against")
    if cfg.resolution > 0:
        pix = valid
    else:
        gen = torch.Generator().manual_seed(cfg.seed)
        pix = valid[torch.randperm(valid.numel(), generator=gen)[: cfg.pixels]]  # (N,)
    return Intrinsics.from_hfov(H, W), pix, rgb.permute(1, 2, 0).reshape(-1, 3)[pix], depth.reshape(-1)[pix]


@torch.no_grad()
def render_poses(renderer: LatentRenderer, pm: PreparedMap, poses: Float[np.ndarray, "M 3"], K: Intrinsics,
                 pix: torch.Tensor) -> tuple[Float[torch.Tensor, "M N 3"], Float[torch.Tensor, "M N"],
                                             Float[torch.Tensor, "M N"]]:
    """(rgb, z-depth, opacity) of pixels ``pix`` (N flat indices) rendered from each map-frame pose: every pose's rays
    together, :data:`RENDER_CHUNK` at a time."""
    rays = [camera_rays_map(pose2d_to_cam_torch(torch.tensor(p, dtype=torch.float32)), K, pix) for p in poses]
    o, d = torch.cat([o for o, _ in rays]), torch.cat([d for _, d in rays])
    outs = [renderer.render_prepared(pm, o[i:i + RENDER_CHUNK], d[i:i + RENDER_CHUNK])
            for i in range(0, o.shape[0], RENDER_CHUNK)]
    M, n = len(poses), pix.numel()
    return (torch.cat([r.rgb for r in outs]).reshape(M, n, 3), torch.cat([r.depth for r in outs]).reshape(M, n),
            torch.cat([r.opacity for r in outs]).reshape(M, n))


def render_losses(renderer: LatentRenderer, pm: PreparedMap, poses: Float[np.ndarray, "M 3"], K: Intrinsics,
                  pix: torch.Tensor, gt_rgb: Float[torch.Tensor, "N 3"], gt_depth: Float[torch.Tensor, "N"],
                  max_depth: float) -> Float[np.ndarray, "M"]:
    """:func:`photometric_loss` (L1 rgb + L1 depth / max_depth) of each pose's render of ``pix``
    (:func:`render_poses`)."""
    rgb, dep, _ = render_poses(renderer, pm, poses, K, pix)
    return np.array([float(photometric_loss(rgb[i], dep[i], gt_rgb, gt_depth, 1.0, max_depth))
                     for i in range(len(poses))])


def refine_pose(loss_fn: Callable[[Float[np.ndarray, "M 3"]], Float[np.ndarray, "M"]], pose: Float[np.ndarray, "3"],
                stages: tuple[tuple[float, float], ...]) -> tuple[Float[np.ndarray, "3"], float]:
    """Coarse-to-fine grid search of (x_m, z_m, yaw) from ``pose`` (see ``VerifyConfig.refine_stages``) on
    ``loss_fn`` (losses of M poses at once); returns the lowest-loss pose and its loss (``inf`` without stages). Each
    stage's grid is centred on the current pose, so the loss never rises."""
    best = np.asarray(pose, dtype=np.float64).copy()
    loss = float("inf")
    for step, dyaw_deg in stages:
        dy = math.radians(dyaw_deg)
        offs = np.array([[dx, dz, a] for dx in (-step, 0.0, step) for dz in (-step, 0.0, step)
                         for a in (-dy, 0.0, dy)])  # (27, 3)
        cands = best[None] + offs
        ls = np.asarray(loss_fn(cands), dtype=np.float64)
        i = int(np.argmin(ls))
        best, loss = cands[i].copy(), float(ls[i])
    best[2] = math.remainder(best[2], 2.0 * math.pi)
    return best, loss


@torch.no_grad()
def verify_peaks(model: RNRMap, state: MapState, result: LocalizationResult, rgb: Float[torch.Tensor, "3 H W"],
                 depth: Float[torch.Tensor, "H W"], cfg: VerifyConfig = VerifyConfig()) -> VerifiedPose:
    """Choose among F_loc's peaks by rendering the query from each (rgb in [0, 1], z-depth metres); with
    ``refine_stages``, search the chosen pose (or every peak's, ``refine_all``) locally the same way."""
    cands = candidate_poses(result, cfg, model.cfg.map.cell_size)  # (P, Y, 3)
    P, Y = cands.shape[:2]
    K, pix, gt_rgb, gt_depth = coarse_target(rgb, depth, cfg)
    renderer = model.renderer
    pm = renderer.prepare(state.latents, state.counts)

    def loss_fn(poses: np.ndarray) -> np.ndarray:  # (M, 3) -> (M,)
        return render_losses(renderer, pm, poses, K, pix, gt_rgb, gt_depth, cfg.max_depth)

    losses = loss_fn(cands.reshape(-1, 3)).reshape(P, Y)
    best_y = losses.argmin(1)  # (P,) each peak's best heading
    starts = cands[np.arange(P), best_y]  # (P, 3)
    before = cfg.refine_stages[: cfg.choice_stages] if cfg.refine_all else ()
    if before:
        searched = [refine_pose(loss_fn, starts[k], before) for k in range(P)]
        poses, peak_loss = np.stack([pose for pose, _ in searched]), np.array([loss for _, loss in searched])
    else:
        poses, peak_loss = starts, losses.min(1)
    p = int(np.argmin(peak_loss))
    if peak_loss[p] > (1.0 - cfg.margin) * peak_loss[0]:  # not clearly better than the first peak: keep it
        p = 0
    start = starts[p]
    if not cfg.refine_stages:
        return VerifiedPose((float(start[0]), float(start[1])), float(start[2]), p, cands, losses)
    after = cfg.refine_stages[len(before):]
    best = refine_pose(loss_fn, poses[p], after)[0] if after else poses[p]
    return VerifiedPose((float(best[0]), float(best[1])), float(best[2]), p, cands, losses,
                        (float(start[0]), float(start[1]), float(start[2])))
