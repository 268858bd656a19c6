"""Images of the viewer's panels and floor layers: upscaling, heatmaps with their argmax, the top-down plan view.

Display only (numpy + OpenCV drawing). The plan view draws on the simulator's navigability grid (conventions:
``row = floor((z - origin_z) / res)``, ``col = floor((x - origin_x) / res)``; +Z down the image), so it needs no
agent: trajectories, the goal, and, when the agent exposes them, its occupancy map (resampled onto that grid by
:func:`occupancy_on_grid`), graph, node scores, chosen node and path.
"""

import cv2
import numpy as np
from jaxtyping import Bool, Float, UInt8

from rnr_viz.geometry.grid import map_xz_to_cell
from rnr_viz.geometry.transforms import Pose2D
from rnr_viz.viewer.colormaps import apply_colormap, colormap_lut
from rnr_viz.viewer.records import PlanView

PANEL_SIZE = 256
"""Panel images are at least this many pixels wide."""


def upscale(image: np.ndarray, size: int = PANEL_SIZE) -> np.ndarray:
    """Nearest-neighbour upscale by the smallest integer factor reaching ``size`` pixels wide (crisp cells)."""
    k = max(1, -(-size // image.shape[1]))
    return np.repeat(np.repeat(image, k, axis=0), k, axis=1) if k > 1 else image


def observed_window(observed: Bool[np.ndarray, "Hm Wm"], min_cells: int = 32, margin: int = 3
                    ) -> tuple[int, int, int]:
    """(row0, col0, side) of a square window around the observed cells (at least ``min_cells``, inside the map)."""
    H, W = observed.shape
    rows, cols = np.nonzero(observed)
    if len(rows) == 0:
        return 0, 0, min(H, W)
    side = min(min(H, W), max(min_cells, rows.max() - rows.min() + 1 + 2 * margin, cols.max() - cols.min() + 1 + 2 * margin))
    r0 = int(np.clip((rows.min() + rows.max() + 1 - side) // 2, 0, H - side))
    c0 = int(np.clip((cols.min() + cols.max() + 1 - side) // 2, 0, W - side))
    return r0, c0, int(side)


def crop_window(image: np.ndarray, window: tuple[int, int, int]) -> np.ndarray:
    r0, c0, side = window
    return image[r0:r0 + side, c0:c0 + side]


def map_panel(pca: UInt8[np.ndarray, "Hm Wm 3"], size: int = PANEL_SIZE) -> UInt8[np.ndarray, "h w 3"]:
    """The PCA image zoomed on the observed cells (unobserved cells dark grey)."""
    observed = pca.any(-1)
    img = pca.copy()
    img[~observed] = (40, 40, 48)
    return cv2.resize(crop_window(img, observed_window(observed)), (size, size), interpolation=cv2.INTER_NEAREST)


def heatmap_rgb(heat: Float[np.ndarray, "Hm Wm"], observed: Bool[np.ndarray, "Hm Wm"],
                size: int = PANEL_SIZE) -> UInt8[np.ndarray, "h w 3"]:
    """Heatmap (probabilities) coloured with inferno over the observed cells (grey elsewhere), argmax circled; zoomed
    on the observed cells like :func:`map_panel`."""
    h = np.nan_to_num(np.asarray(heat, np.float32))
    top = float(h.max())
    rgb = apply_colormap(h, 0.0, top if top > 0 else 1.0, "inferno")
    rgb[~observed] = (40, 40, 48)
    win = observed_window(observed)
    img = cv2.resize(crop_window(rgb, win), (size, size), interpolation=cv2.INTER_NEAREST)
    k = size / win[2]
    r, c = np.unravel_index(int(np.argmax(h)), h.shape)
    centre = (int((c - win[1] + 0.5) * k), int((r - win[0] + 0.5) * k))
    cv2.circle(img, centre, max(6, int(1.5 * k)), (80, 255, 120), 2, cv2.LINE_AA)
    return img


def pca_rgba(pca: UInt8[np.ndarray, "Hm Wm 3"], observed: Bool[np.ndarray, "Hm Wm"], alpha: int = 230
             ) -> UInt8[np.ndarray, "Hm Wm 4"]:
    """PCA image with unobserved cells transparent (floor layer)."""
    return np.concatenate([pca, np.where(observed, alpha, 0).astype(np.uint8)[..., None]], -1)


def heatmap_rgba(heat: Float[np.ndarray, "Hm Wm"]) -> UInt8[np.ndarray, "Hm Wm 4"]:
    """Heatmap as a floor layer: inferno colours, opacity growing with the probability."""
    h = np.nan_to_num(np.asarray(heat, np.float32))
    t = h / h.max() if h.max() > 0 else h
    rgb = colormap_lut("inferno")[np.round(t * 255).astype(np.uint8)]
    return np.concatenate([rgb, (np.sqrt(t) * 230).astype(np.uint8)[..., None]], -1)


def score_colors(scores: Float[np.ndarray, "N"] | None, n: int) -> UInt8[np.ndarray, "N 3"]:
    """Node colours from scores (viridis, min-max normalised; grey without scores)."""
    if scores is None or len(scores) != n:
        return np.full((n, 3), 200, np.uint8)
    s = np.asarray(scores, np.float64)
    span = s.max() - s.min()
    t = (s - s.min()) / span if span > 0 else np.full_like(s, 0.5)
    return colormap_lut("viridis")[np.round(t * 255).astype(np.uint8)]


OCC_UNSEEN, OCC_FREE, OCC_OCCUPIED = 0, 1, 2
"""Occupancy codes (those of ``rnr_viz.navigation.occupancy``)."""


def occupancy_on_grid(occ: UInt8[np.ndarray, "N N"], cell: float, T_world_map: Pose2D, shape: tuple[int, int],
                      origin_xz: np.ndarray, res: float) -> UInt8[np.ndarray, "R C"]:
    """The agent's map-frame occupancy (square, anchor at the centre cell) sampled at the centres of a world grid
    (``shape`` cells of ``res`` metres from ``origin_xz``; nearest cell, UNSEEN outside the agent's map)."""
    R, C = shape
    rows, cols = np.mgrid[0:R, 0:C]
    world = np.stack([origin_xz[0] + (cols + 0.5) * res, origin_xz[1] + (rows + 0.5) * res], -1)
    rc = map_xz_to_cell(T_world_map.inverse().apply(world.reshape(-1, 2)), occ.shape[0], cell)
    n = occ.shape[0]
    inside = (rc >= 0).all(1) & (rc < n).all(1)
    out = np.zeros(R * C, np.uint8)
    out[inside] = occ[rc[inside, 0], rc[inside, 1]]
    return out.reshape(R, C)


class PlanCanvas:
    """Top-down drawing on a navigability grid (see module docstring), cropped to the navigable area."""

    def __init__(self, navigable: Bool[np.ndarray, "R C"], origin_xz: np.ndarray, res: float, size: int = 320) -> None:
        rows, cols = np.nonzero(navigable)
        if len(rows) == 0:
            rows, cols = np.array([0, navigable.shape[0] - 1]), np.array([0, navigable.shape[1] - 1])
        pad = 8
        self.r0, self.c0 = max(0, rows.min() - pad), max(0, cols.min() - pad)
        r1, c1 = min(navigable.shape[0], rows.max() + pad + 1), min(navigable.shape[1], cols.max() + pad + 1)
        crop = navigable[self.r0:r1, self.c0:c1]
        self.scale = size / max(crop.shape)
        self.origin_xz, self.res = np.asarray(origin_xz, np.float64), float(res)
        self._r1, self._c1 = r1, c1
        self._navigable = crop
        self._size = (round(crop.shape[1] * self.scale), round(crop.shape[0] * self.scale))
        self.base = self._resize(np.where(crop[..., None], np.array([225, 225, 230], np.uint8),
                                          np.array([60, 60, 70], np.uint8)))

    def _resize(self, img: np.ndarray) -> np.ndarray:
        return cv2.resize(img, self._size, interpolation=cv2.INTER_NEAREST)

    def occupancy_base(self, occ: UInt8[np.ndarray, "R C"]) -> UInt8[np.ndarray, "h w 3"]:
        """The canvas background from the agent's occupancy on the navigability grid: free cells light, occupied
        cells brick red, unseen cells dimmed (the true navigable area in mid grey, for reference)."""
        o = occ[self.r0:self._r1, self.c0:self._c1]
        img = np.where(self._navigable[..., None], np.array([105, 105, 115], np.uint8),
                       np.array([50, 50, 58], np.uint8))
        img[o == OCC_FREE] = (230, 230, 236)
        img[o == OCC_OCCUPIED] = (170, 60, 50)
        return self._resize(img)

    def px(self, xz: np.ndarray) -> np.ndarray:
        """World (x, z) -> integer pixel (u, v) on the canvas."""
        a = np.asarray(xz, np.float64).reshape(-1, 2)
        col = (a[:, 0] - self.origin_xz[0]) / self.res - self.c0
        row = (a[:, 1] - self.origin_xz[1]) / self.res - self.r0
        return np.round(np.stack([col, row], -1) * self.scale).astype(np.int32)

    def draw(self, paths: list[tuple[list[Pose2D], tuple[int, int, int]]], pose: Pose2D, goal: Pose2D | None,
             plan: PlanView | None, occupancy: UInt8[np.ndarray, "R C"] | None = None) -> UInt8[np.ndarray, "h w 3"]:
        """Canvas with the agent's occupancy map (if given, on the navigability grid), the plan (graph, scores,
        chosen node, path), trajectories, the goal and the agent."""
        img = self.base.copy() if occupancy is None else self.occupancy_base(occupancy)
        if plan is not None and plan.nodes_xz is not None and len(plan.nodes_xz):
            p = self.px(plan.nodes_xz)
            if plan.edges is not None:
                for a, b in plan.edges:
                    cv2.line(img, tuple(p[a]), tuple(p[b]), (150, 150, 160), 1, cv2.LINE_AA)
            for (u, v), col in zip(p, score_colors(plan.scores, len(p))):
                cv2.circle(img, (int(u), int(v)), 4, tuple(int(c) for c in col), -1, cv2.LINE_AA)
            if plan.chosen is not None and 0 <= plan.chosen < len(p):
                cv2.circle(img, tuple(p[plan.chosen]), 8, (250, 200, 30), 2, cv2.LINE_AA)
        if plan is not None and plan.path_xz is not None and len(plan.path_xz) >= 2:
            cv2.polylines(img, [self.px(plan.path_xz)], False, (250, 200, 30), 2, cv2.LINE_AA)
        for poses, color in paths:
            if len(poses) >= 2:
                cv2.polylines(img, [self.px(np.array([q.xz for q in poses]))], False, color, 2, cv2.LINE_AA)
        if goal is not None:
            self._arrow(img, goal, (250, 200, 30))
        self._arrow(img, pose, (230, 40, 60))
        return img

    def _arrow(self, img: np.ndarray, pose: Pose2D, color: tuple[int, int, int]) -> None:
        a = self.px(pose.xz)[0]
        b = self.px(pose.xz + 0.5 * pose.forward_xz())[0]
        cv2.circle(img, tuple(a), 5, color, -1, cv2.LINE_AA)
        cv2.arrowedLine(img, tuple(a), tuple(b), color, 2, cv2.LINE_AA, tipLength=0.35)
