"""Occupancy map from depth (RNR-Map Sec. 5.1 "Mapping module": the occupancy map used by point navigation and by the
exploration score): free / occupied / unseen cells at 5 cm in the episode's map frame.

The map frame is the RNR-Map's (anchored at the episode's first pose, :mod:`rnr_viz.conventions`): cell
``row = round(z_m / s) + R // 2``, ``col = round(x_m / s) + C // 2`` (``rnr_viz.geometry.grid.map_xz_to_cell`` with
``cell_size = s``), so the anchor sits at the centre cell.

Update rule for one depth frame at an (estimated) map-frame pose:

* every pixel (subsampled by ``pixel_stride``) is back-projected (z-depth, OpenCV camera) into the map frame;
  points with a height above the floor inside the agent band ``[0.1, 1.5]`` m are **obstacle** hits, points below
  ``floor_height`` are **floor** hits;
* ray sweep: with z-depth every pixel of image column u lies on one horizontal ray from the camera (direction
  ``((u - cx) / fx, 1)`` in the camera's x-z plane), so per column the free range is ``min(nearest obstacle, farthest
  floor point)`` and the star-shaped polygon camera -> column end points is filled **free** (``cv2.fillPoly``), which
  also covers the 1.25 m in front of the agent the camera cannot see the floor of;
* hits are counted; a cell is occupied when its obstacle hits exceed ``occupied_ratio`` times its free hits (or it
  was marked blocked after a collision), free when it has free hits and is not occupied, unseen otherwise.
"""

from dataclasses import dataclass

import cv2
import numpy as np
from jaxtyping import Bool, Float, Int, UInt8
from scipy import ndimage

from rnr_viz.conventions import AGENT_BAND, AGENT_RADIUS, CAMERA_HEIGHT, NAV_RES
from rnr_viz.geometry.camera import Intrinsics, camera_rays
from rnr_viz.geometry.grid import cell_to_map_xz, map_xz_to_cell
from rnr_viz.geometry.transforms import Pose2D

UNSEEN, FREE, OCCUPIED = 0, 1, 2
"""Cell codes of :meth:`OccupancyMap.state` (the paper's supplementary: unseen 0, free 1, occupied 2)."""
_SHIFT = 3
"""Fixed-point bits for polygon filling (1/8 cell)."""


@dataclass(frozen=True)
class OccupancyConfig:
    """Occupancy mapping parameters."""

    cell_size: float = NAV_RES
    """Cell side, metres."""
    cells: int = 640
    """Map side, cells (640 x 5 cm = 32 m, the RNR-Map's extent)."""
    band: tuple[float, float] = AGENT_BAND
    """Heights above the floor whose points are obstacles, metres."""
    floor_height: float = 0.05
    """Points lower than this above the floor are floor hits, metres."""
    max_range: float = 5.0
    """Points farther than this (horizontal distance from the camera) are ignored, metres."""
    pixel_stride: int = 1
    """Use every n-th pixel row and column for hits (the sweep always uses every column); at 1 a 128 px, 90 deg
    view samples a wall 3.2 m away every 5 cm."""
    occupied_ratio: float = 0.25
    """Occupied iff obstacle hits > this x free hits (and > 0)."""
    camera_height: float = CAMERA_HEIGHT
    """Camera height above the floor, metres."""
    agent_radius: float = AGENT_RADIUS
    """The disc under the agent is marked free at every update, metres."""


@dataclass
class FrameHits:
    """What one depth frame says, as flat cell indices of the grid."""

    obstacle: Int[np.ndarray, "N"]
    floor: Int[np.ndarray, "M"]
    free_mask: Bool[np.ndarray, "R C"]
    """Swept free polygon (camera to the first obstacle / last floor point per column)."""


def column_rays(K: Intrinsics) -> Float[np.ndarray, "W"]:
    """Horizontal slope x_cam / z_cam of each image column's pixels."""
    return (np.arange(K.width) + 0.5 - K.cx) / K.fx


def depth_to_map_points(depth: Float[np.ndarray, "H W"], K: Intrinsics, pose: Pose2D, camera_height: float,
                        stride: int = 1) -> tuple[Float[np.ndarray, "h w 2"], Float[np.ndarray, "h w"],
                                                  Float[np.ndarray, "h w"]]:
    """Map-frame (x_m, z_m), height above the floor and horizontal range of (subsampled) pixels.

    Args:
        depth: z-depth, metres (0 = invalid).
        K: intrinsics of ``depth``.
        pose: the agent's pose in the map frame (``T_map_agent``).
        camera_height: camera height above the floor, metres.
        stride: pixel subsampling.
    """
    rays = camera_rays(K)[::stride, ::stride]
    d = depth[::stride, ::stride].astype(np.float64)
    p_cam = rays * d[..., None]
    # agent frame: x_a = x_c, y_a = h - y_c, z_a = -z_c (R_AGENT_CAM = diag(1, -1, -1))
    xz_agent = np.stack([p_cam[..., 0], -p_cam[..., 2]], -1)
    height = camera_height - p_cam[..., 1]
    rng = np.hypot(p_cam[..., 0], p_cam[..., 2])
    return pose.apply(xz_agent), height, rng


class OccupancyMap:
    """Hit-count occupancy grid in the map frame (see module docstring).

    Args:
        cfg: parameters.
    """

    def __init__(self, cfg: OccupancyConfig = OccupancyConfig()) -> None:
        if cfg.cells < 8 or cfg.cell_size <= 0:
            raise ValueError(f"need cells >= 8 and cell_size > 0, got {cfg.cells}, {cfg.cell_size}")
        self.cfg = cfg
        n = cfg.cells
        self.free_hits = np.zeros((n, n), np.float32)
        self.obstacle_hits = np.zeros((n, n), np.float32)
        self.blocked = np.zeros((n, n), bool)
        """Cells marked occupied by collisions (permanent)."""
        self.seen_box = None  # (r0, r1, c0, c1) of every touched cell, or None

    # ------------------------------------------------------------------------------------------------ frames
    def xz_to_cell(self, xz: Float[np.ndarray, "*N 2"]) -> Int[np.ndarray, "*N 2"]:
        """Map-frame (x_m, z_m) to (row, col) of this grid (may fall outside)."""
        return map_xz_to_cell(xz, self.cfg.cells, self.cfg.cell_size)

    def cell_to_xz(self, rc: Float[np.ndarray, "*N 2"]) -> Float[np.ndarray, "*N 2"]:
        """(row, col) to the map-frame (x_m, z_m) of the cell centre."""
        return cell_to_map_xz(rc, self.cfg.cells, self.cfg.cell_size)

    def _flat(self, rc: np.ndarray) -> np.ndarray:
        n = self.cfg.cells
        ok = (rc[..., 0] >= 0) & (rc[..., 0] < n) & (rc[..., 1] >= 0) & (rc[..., 1] < n)
        rc = rc[ok]
        return rc[:, 0] * n + rc[:, 1]

    # ------------------------------------------------------------------------------------------------ update
    def frame_hits(self, depth: Float[np.ndarray, "H W"], K: Intrinsics, pose: Pose2D) -> FrameHits:
        """Obstacle / floor hits and the swept free polygon of one depth frame at map-frame ``pose``."""
        c = self.cfg
        if depth.shape != K.hw:
            raise ValueError(f"depth is {depth.shape} but intrinsics are for {K.hw}")
        xz, h, rng = depth_to_map_points(depth, K, pose, c.camera_height, c.pixel_stride)
        d = depth[:: c.pixel_stride, :: c.pixel_stride]
        valid = (d > 0) & (rng < c.max_range)
        obst = valid & (h >= c.band[0]) & (h <= c.band[1])
        floor = valid & (h < c.floor_height)
        # sweep with every column
        _, hf, rf = depth_to_map_points(depth, K, pose, c.camera_height, 1)
        vf = (depth > 0) & (rf < c.max_range)
        r_obst = np.where(vf & (hf >= c.band[0]) & (hf <= c.band[1]), rf, np.inf).min(0)
        r_floor = np.where(vf & (hf < c.floor_height), rf, -np.inf).max(0)
        r_free = np.minimum(r_obst, np.where(np.isfinite(r_floor), r_floor, np.inf))
        r_free = np.where(np.isfinite(r_free), np.maximum(r_free - c.cell_size, 0.0), 0.0)
        return FrameHits(self._flat(self.xz_to_cell(xz[obst])), self._flat(self.xz_to_cell(xz[floor])),
                         self._sweep_polygon(K, pose, r_free))

    def _sweep_polygon(self, K: Intrinsics, pose: Pose2D, r_free: Float[np.ndarray, "W"]) -> np.ndarray:
        slope = column_rays(K)
        norm = np.hypot(slope, 1.0)
        pts_agent = np.stack([slope / norm * r_free, -1.0 / norm * r_free], -1)  # (W, 2) agent-frame x, z
        pts = pose.apply(np.concatenate([np.zeros((1, 2)), pts_agent], 0))
        n, s = self.cfg.cells, self.cfg.cell_size
        colrow = np.stack([pts[:, 0] / s + n // 2, pts[:, 1] / s + n // 2], -1)  # cell centres at integers
        poly = np.round(colrow * (1 << _SHIFT)).astype(np.int32)
        mask = np.zeros((n, n), np.uint8)
        cv2.fillPoly(mask, [poly], 1, lineType=cv2.LINE_8, shift=_SHIFT)
        r = max(1, int(round(self.cfg.agent_radius / s)))
        ac = self.xz_to_cell(pose.xz)
        cv2.circle(mask, (int(ac[1]), int(ac[0])), r, 1, -1)
        return mask.astype(bool)

    def update(self, depth: Float[np.ndarray, "H W"], K: Intrinsics, pose: Pose2D) -> FrameHits:
        """Integrate one depth frame taken at map-frame ``pose`` (``T_map_agent``); returns its hits."""
        hits = self.frame_hits(depth, K, pose)
        self.free_hits[hits.free_mask] += 1.0
        fh = self.free_hits.reshape(-1)
        np.add.at(fh, hits.floor, 1.0)
        np.add.at(self.obstacle_hits.reshape(-1), hits.obstacle, 1.0)
        self._grow_box(hits)
        return hits

    def _grow_box(self, hits: FrameHits) -> None:
        n = self.cfg.cells
        rows = np.any(hits.free_mask, 1).nonzero()[0]
        cols = np.any(hits.free_mask, 0).nonzero()[0]
        idx = np.concatenate([hits.obstacle, hits.floor])
        rr = np.concatenate([rows, idx // n]) if len(rows) else idx // n
        cc = np.concatenate([cols, idx % n]) if len(cols) else idx % n
        if len(rr) == 0:
            return
        box = (int(rr.min()), int(rr.max()) + 1, int(cc.min()), int(cc.max()) + 1)
        if self.seen_box is not None:
            b = self.seen_box
            box = (min(b[0], box[0]), max(b[1], box[1]), min(b[2], box[2]), max(b[3], box[3]))
        self.seen_box = box

    def mark_blocked(self, xz: Float[np.ndarray, "2"], radius: float = 0.05) -> None:
        """Mark the cells within ``radius`` metres of map point ``xz`` occupied for good (a collision)."""
        rc = self.xz_to_cell(np.asarray(xz, np.float64))
        r = max(0, int(round(radius / self.cfg.cell_size)))
        n = self.cfg.cells
        r0, r1 = max(0, rc[0] - r), min(n, rc[0] + r + 1)
        c0, c1 = max(0, rc[1] - r), min(n, rc[1] + r + 1)
        if r0 >= r1 or c0 >= c1:
            return
        yy, xx = np.mgrid[r0:r1, c0:c1]
        disc = (yy - rc[0]) ** 2 + (xx - rc[1]) ** 2 <= r * r
        self.blocked[r0:r1, c0:c1] |= disc

    # ------------------------------------------------------------------------------------------------ reads
    def occupied(self) -> Bool[np.ndarray, "R C"]:
        """Occupied cells (hit ratio rule or blocked)."""
        c = self.cfg
        occ = (self.obstacle_hits > 0) & (self.obstacle_hits > c.occupied_ratio * self.free_hits)
        return occ | self.blocked

    def state(self) -> UInt8[np.ndarray, "R C"]:
        """UNSEEN (0) / FREE (1) / OCCUPIED (2) per cell."""
        occ = self.occupied()
        out = np.zeros(occ.shape, np.uint8)
        out[(self.free_hits > 0) & ~occ] = FREE
        out[occ] = OCCUPIED
        return out

    def window(self, margin: float = 1.5) -> tuple[int, int, int, int]:
        """Rows [r0, r1) and cols [c0, c1) of the touched cells grown by ``margin`` metres (clamped to the grid);
        planning and the graph work on this window."""
        n = self.cfg.cells
        m = int(round(margin / self.cfg.cell_size))
        if self.seen_box is None:
            return n // 2 - m, n // 2 + m, n // 2 - m, n // 2 + m
        r0, r1, c0, c1 = self.seen_box
        return max(0, r0 - m), min(n, r1 + m), max(0, c0 - m), min(n, c1 + m)


def inflate(occupied: Bool[np.ndarray, "R C"], radius: float, cell_size: float) -> Bool[np.ndarray, "R C"]:
    """Cells within ``radius`` metres (Euclidean, cell centres) of an occupied cell, occupied ones included."""
    if not occupied.any():
        return np.zeros_like(occupied)
    dist = ndimage.distance_transform_edt(~occupied) * cell_size
    return dist <= radius + 1e-9
