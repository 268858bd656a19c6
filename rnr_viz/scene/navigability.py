"""Navigability grid and geodesic distances: the agent's free space for the simulator and episode generation.

Implements the navigation side of the paper's Habitat setup (RNR-Map Sec. 4 / supplementary: image-goal episodes on
a navigable area with geodesic distances, agent a cylinder of radius 0.1 m): a 5 cm top-down grid of the floor,
the obstacles in the agent's height band, an exact Euclidean clearance map, the navigable set (clearance > agent
radius, largest connected component) and geodesic distance fields by the fast marching method (scikit-fmm).

Grid indexing follows :mod:`rnr_viz.conventions` ("Navigation grid"): ``row = floor((z - origin_z) / res)``,
``col = floor((x - origin_x) / res)``, cell centres at ``origin + (index + 0.5) * res``.
"""

import math
from collections import OrderedDict
from dataclasses import dataclass

import cv2
import numpy as np
import skfmm
from jaxtyping import Bool, Float, Int
from scipy import ndimage

from rnr_viz.conventions import AGENT_BAND, AGENT_RADIUS, NAV_RES
from rnr_viz.scene.types import SceneMesh

_SHIFT = 4
"""Fixed-point bits for OpenCV rasterisation (1/16 of a cell)."""
_MARGIN_CELLS = 2
"""Empty cells around the mesh bounds, so the grid border is never floor."""
_SEED_RADIUS_CELLS = 2.5
"""Radius of the exact-distance disc that seeds the fast marching around a goal, cells."""


@dataclass(eq=False)
class NavGrid:
    """Top-down navigability of a scene on a regular grid (rows along +Z, columns along +X).

    Hashable by identity (``eq=False``), so caches can be tied to one grid.
    """

    origin_xz: Float[np.ndarray, "2"]
    """World (x, z) of the corner of cell (0, 0), metres."""
    res: float
    """Cell size, metres."""
    floor_y: float
    """Floor height the grid was built for, metres."""
    shape: tuple[int, int]
    """Grid size (R, C), cells."""
    floor: Bool[np.ndarray, "R C"]
    """Cells covered by a horizontal triangle near ``floor_y``."""
    obstacle: Bool[np.ndarray, "R C"]
    """Cells touched by geometry inside the agent's height band."""
    clearance: Float[np.ndarray, "R C"]
    """Exact Euclidean distance (cell centre to cell centre) to the nearest obstacle or non-floor cell, metres."""
    navigable: Bool[np.ndarray, "R C"]
    """Floor cells with clearance > agent radius (restricted to the largest 4-connected component if asked)."""
    component: Int[np.ndarray, "R C"]
    """4-connected component label of each navigable cell (1..n), 0 elsewhere."""
    agent_radius: float = AGENT_RADIUS
    """Agent radius used for ``navigable``, metres."""

    def world_to_cell(self, xz: Float[np.ndarray, "*N 2"]) -> Int[np.ndarray, "*N 2"]:
        """World (x, z) to integer (row, col); indices may fall outside the grid (see :meth:`in_bounds`)."""
        xz = np.asarray(xz, dtype=np.float64)
        rc = np.floor((xz[..., ::-1] - self.origin_xz[::-1]) / self.res)
        return rc.astype(np.int64)

    def cell_to_world(self, rc: Int[np.ndarray, "*N 2"]) -> Float[np.ndarray, "*N 2"]:
        """Integer (row, col) to the world (x, z) of the cell centre."""
        rc = np.asarray(rc, dtype=np.float64)
        return self.origin_xz + (rc[..., ::-1] + 0.5) * self.res

    def in_bounds(self, rc: Int[np.ndarray, "*N 2"]) -> Bool[np.ndarray, "*N"]:
        """Whether (row, col) indices lie inside the grid."""
        rc = np.asarray(rc)
        return (rc[..., 0] >= 0) & (rc[..., 0] < self.shape[0]) & (rc[..., 1] >= 0) & (rc[..., 1] < self.shape[1])

    def _lookup(self, table: np.ndarray, xz: np.ndarray, outside: float | bool) -> np.ndarray:
        if xz.shape[-1:] != (2,):
            raise ValueError(f"expected world points of shape (..., 2), got {xz.shape}")
        rc = self.world_to_cell(xz).reshape(-1, 2)
        ok = self.in_bounds(rc)
        out = np.full(len(rc), outside, dtype=table.dtype)
        out[ok] = table[rc[ok, 0], rc[ok, 1]]
        return out.reshape(xz.shape[:-1])

    def is_navigable(self, xz: Float[np.ndarray, "*N 2"]) -> bool | Bool[np.ndarray, "*N"]:
        """Whether world points lie in navigable cells (False outside the grid); a bool for a single point."""
        out = self._lookup(self.navigable, np.asarray(xz, dtype=np.float64), False)
        return bool(out) if out.ndim == 0 else out

    def is_navigable_xz(self, x: float, z: float) -> bool:
        """Scalar fast path of :meth:`is_navigable` (the simulator's sub-step check)."""
        r = math.floor((z - self.origin_xz[1]) / self.res)
        c = math.floor((x - self.origin_xz[0]) / self.res)
        return 0 <= r < self.shape[0] and 0 <= c < self.shape[1] and bool(self.navigable[r, c])

    def navigable_many(self, xz: Float[np.ndarray, "N 2"]) -> Bool[np.ndarray, "N"]:
        """Vectorised fast path of :meth:`is_navigable` for an (N, 2) array of world points."""
        r = np.floor((xz[:, 1] - self.origin_xz[1]) / self.res).astype(np.int64)
        c = np.floor((xz[:, 0] - self.origin_xz[0]) / self.res).astype(np.int64)
        ok = (r >= 0) & (r < self.shape[0]) & (c >= 0) & (c < self.shape[1])
        out = np.zeros(len(xz), bool)
        out[ok] = self.navigable[r[ok], c[ok]]
        return out

    def clearance_at(self, xz: Float[np.ndarray, "*N 2"]) -> float | Float[np.ndarray, "*N"]:
        """Clearance (metres) of the cells under world points (0 outside the grid)."""
        out = self._lookup(self.clearance, np.asarray(xz, dtype=np.float64), 0.0)
        return float(out) if out.ndim == 0 else out

    def clearance_gradient(self, x: float, z: float) -> tuple[float, float]:
        """Unit (x, z) direction of increasing clearance at a point (central differences); (0, 0) if flat."""
        r = min(max(math.floor((z - self.origin_xz[1]) / self.res), 1), self.shape[0] - 2)
        c = min(max(math.floor((x - self.origin_xz[0]) / self.res), 1), self.shape[1] - 2)
        cl = self.clearance
        gx = float(cl[r, c + 1]) - float(cl[r, c - 1])
        gz = float(cl[r + 1, c]) - float(cl[r - 1, c])
        n = math.hypot(gx, gz)
        return (gx / n, gz / n) if n > 0 else (0.0, 0.0)

    @property
    def navigable_area(self) -> float:
        """Navigable area, square metres."""
        return float(self.navigable.sum()) * self.res**2


# ---------------------------------------------------------------------------------------------------------- building


def _to_fixed(xz: np.ndarray, origin_xz: np.ndarray, res: float) -> np.ndarray:
    """World (x, z) to OpenCV fixed-point pixel coordinates (u = col, v = row; pixel centres at integers)."""
    uv = (xz - origin_xz) / res - 0.5
    return np.round(uv * (1 << _SHIFT)).astype(np.int32)


def _clip_to_band(tri: Float[np.ndarray, "N 3 3"], lo: float, hi: float) -> tuple[np.ndarray, np.ndarray]:
    """Clip triangles to the slab lo <= y <= hi, vectorised.

    Returns the clipped convex polygons' (x, z) as 9 candidate points per triangle (each edge contributes its start
    vertex if inside, then its crossings of the two planes in order) and a validity mask; invalid slots are later
    filled with a valid point of the same polygon (repeated points do not change a convex fill).
    """
    a = tri
    b = np.roll(tri, -1, axis=1)
    ya, yb = a[..., 1], b[..., 1]
    dy = yb - ya
    safe = np.where(dy == 0, 1.0, dy)
    t_lo = np.where((ya - lo) * (yb - lo) < 0, (lo - ya) / safe, np.inf)
    t_hi = np.where((ya - hi) * (yb - hi) < 0, (hi - ya) / safe, np.inf)
    t1, t2 = np.minimum(t_lo, t_hi), np.maximum(t_lo, t_hi)
    slots_t = np.stack([np.zeros_like(t1), t1, t2], axis=-1)  # (N, 3 edges, 3 slots)
    valid = np.stack([(ya >= lo) & (ya <= hi), np.isfinite(t1), np.isfinite(t2)], axis=-1)
    t = np.where(valid, slots_t, 0.0)
    pa, pb = a[..., [0, 2]], b[..., [0, 2]]
    pts = pa[:, :, None, :] + t[..., None] * (pb - pa)[:, :, None, :]
    return pts.reshape(-1, 9, 2), valid.reshape(-1, 9)


def _fill_invalid(pts: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Replace invalid slots by the previous valid point (or the first valid one for leading slots)."""
    idx = np.where(valid, np.arange(valid.shape[1]), -1)
    idx = np.maximum.accumulate(idx, axis=1)
    first = valid.argmax(1)
    idx = np.where(idx < 0, first[:, None], idx)
    return np.take_along_axis(pts, idx[..., None], axis=1)


def _raster_polygons(polys: Int[np.ndarray, "N K 2"], shape: tuple[int, int]) -> Bool[np.ndarray, "R C"]:
    """Union of convex fixed-point polygons (degenerate ones draw as lines or points).

    One ``cv2.fillConvexPoly`` call per polygon: a single multi-polygon ``cv2.fillPoly`` uses the even-odd rule and
    would erase regions where two polygons overlap (e.g. a table's top and bottom faces).
    """
    img = np.zeros(shape, np.uint8)
    for p in polys:
        cv2.fillConvexPoly(img, p, 1, cv2.LINE_8, _SHIFT)
    return img.astype(bool)


def _raster_obstacles(tri: np.ndarray, lo: float, hi: float, origin: np.ndarray, res: float,
                      shape: tuple[int, int]) -> Bool[np.ndarray, "R C"]:
    """Top-down footprint of every triangle part inside the height band [lo, hi]."""
    y = tri[..., 1]
    ymin, ymax = y.min(1), y.max(1)
    inside = (ymin >= lo) & (ymax <= hi)
    crossing = (ymax >= lo) & (ymin <= hi) & ~inside
    pts, valid = _clip_to_band(tri[crossing], lo, hi)
    keep = valid.any(1)
    clipped = _fill_invalid(pts[keep], valid[keep])
    img = _raster_polygons(_to_fixed(tri[inside][..., [0, 2]], origin, res), shape)
    return img | _raster_polygons(_to_fixed(clipped, origin, res), shape)


def _raster_floor(tri: np.ndarray, floor_y: float, tol: float, origin: np.ndarray, res: float,
                  shape: tuple[int, int]) -> Bool[np.ndarray, "R C"]:
    """Cells covered by horizontal triangles whose vertices are all within ``tol`` of ``floor_y``.

    Horizontal means |n_y| > 0.9 |n|; the winding is ignored because scanned meshes' winding is unreliable (a
    downward-facing triangle at floor height is as good a floor as an upward-facing one).
    """
    tri = tri[np.all(np.abs(tri[..., 1] - floor_y) <= tol, axis=1)]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    norm = np.linalg.norm(n, axis=1)
    flat = (np.abs(n[:, 1]) > 0.9 * norm) & (norm > 0)
    return _raster_polygons(_to_fixed(tri[flat][..., [0, 2]], origin, res), shape)


def _components(mask: np.ndarray, keep_largest: bool) -> tuple[np.ndarray, np.ndarray]:
    """4-connected labels of ``mask``; optionally keep only the largest component (relabelled 1)."""
    labels, n = ndimage.label(mask, structure=ndimage.generate_binary_structure(2, 1))
    if keep_largest and n > 1:
        sizes = np.bincount(labels.ravel())[1:]
        largest = int(sizes.argmax()) + 1
        mask = labels == largest
        labels = mask.astype(np.int32)
    return mask, labels.astype(np.int32)


def build_nav_grid(
    mesh: SceneMesh,
    res: float = NAV_RES,
    agent_radius: float = AGENT_RADIUS,
    band: tuple[float, float] = AGENT_BAND,
    keep_largest: bool = True,
    floor_tol: float = 0.1,
) -> NavGrid:
    """Rasterise a mesh into a navigability grid.

    Args:
        mesh: scene in the world frame (+Y up); its ``floor_y`` is the floor height.
        res: cell size, metres.
        agent_radius: navigable cells need clearance strictly greater than this, metres.
        band: (low, high) heights above the floor whose geometry blocks the agent, metres.
        keep_largest: restrict the navigable set to its largest 4-connected component.
        floor_tol: floor triangles lie within this height of ``floor_y``, metres.

    Raises:
        ValueError: on bad parameters, or when the mesh has no floor triangles near ``floor_y``.
    """
    if res <= 0 or agent_radius < 0 or floor_tol < 0:
        raise ValueError(f"need res > 0, agent_radius >= 0, floor_tol >= 0; got {res}, {agent_radius}, {floor_tol}")
    if not band[0] < band[1]:
        raise ValueError(f"band must be (low, high) with low < high, got {band}")
    if mesh.num_faces == 0:
        raise ValueError("mesh has no faces")
    tri = np.asarray(mesh.vertices, dtype=np.float64)[np.asarray(mesh.faces)]
    lo_xz = tri[..., [0, 2]].reshape(-1, 2).min(0)
    hi_xz = tri[..., [0, 2]].reshape(-1, 2).max(0)
    origin = (np.floor(lo_xz / res) - _MARGIN_CELLS) * res
    cols, rows = (np.ceil((hi_xz - origin) / res) + _MARGIN_CELLS).astype(int)
    shape = (int(rows), int(cols))
    fy = float(mesh.floor_y)
    floor = _raster_floor(tri, fy, floor_tol, origin, res, shape)
    if not floor.any():
        raise ValueError(f"mesh {mesh.name!r} has no horizontal triangles within {floor_tol} m of floor_y = {fy}")
    obstacle = _raster_obstacles(tri, fy + band[0], fy + band[1], origin, res, shape)
    edt_cells = ndimage.distance_transform_edt(floor & ~obstacle)
    # compare in cell units in float64: float32(0.1) > 0.1 would admit cells exactly at the radius
    navigable, component = _components(edt_cells > agent_radius / res + 1e-9, keep_largest)
    return NavGrid(
        origin_xz=origin, res=float(res), floor_y=fy, shape=shape, floor=floor, obstacle=obstacle,
        clearance=(edt_cells * res).astype(np.float32), navigable=navigable, component=component,
        agent_radius=float(agent_radius),
    )


# ---------------------------------------------------------------------------------------------------------- geodesics


def euclidean(a_xz: Float[np.ndarray, "2"], b_xz: Float[np.ndarray, "2"]) -> float:
    """Straight-line distance on the floor plane, metres."""
    d = np.asarray(a_xz, dtype=np.float64) - np.asarray(b_xz, dtype=np.float64)
    return float(math.hypot(d[0], d[1]))


def snap_to_navigable(grid: NavGrid, xz: Float[np.ndarray, "2"]) -> np.ndarray:
    """The point itself if navigable, else the centre of the navigable cell nearest to it (world x, z).

    Raises:
        ValueError: if the grid has no navigable cell.
    """
    xz = np.asarray(xz, dtype=np.float64)
    if grid.is_navigable(xz):
        return xz
    cells = np.argwhere(grid.navigable)
    if len(cells) == 0:
        raise ValueError("the navigation grid has no navigable cell")
    centres = grid.cell_to_world(cells)
    return centres[np.argmin(((centres - xz) ** 2).sum(1))]


def _fmm_field(grid: NavGrid, goal_xz: np.ndarray) -> np.ndarray:
    """Geodesic distance (metres) from a navigable goal point to every cell; +inf where unreachable."""
    goal_rc = grid.world_to_cell(goal_xz)
    reach = grid.component == grid.component[goal_rc[0], goal_rc[1]]
    rr, cc = np.mgrid[: grid.shape[0], : grid.shape[1]]
    centres_x = grid.origin_xz[0] + (cc + 0.5) * grid.res
    centres_z = grid.origin_xz[1] + (rr + 0.5) * grid.res
    r0 = _SEED_RADIUS_CELLS * grid.res
    # exact distances seed a small disc around the goal: far more accurate near it than a single zero cell
    exact = np.hypot(centres_x - goal_xz[0], centres_z - goal_xz[1])
    phi = exact - r0
    d = skfmm.distance(np.ma.MaskedArray(phi, ~reach), dx=grid.res)
    field = (np.ma.filled(d, np.inf) + r0).astype(np.float32)
    disc = (phi < 0) & reach
    field[disc] = exact[disc]  # inside the seed disc the straight line is the path
    field[~reach] = np.inf
    np.maximum(field, 0.0, out=field)
    field.setflags(write=False)
    return field


class GeodesicCache:
    """A small LRU of geodesic distance fields of one grid, keyed by goal position (quantised to 1 mm).

    Episode generation and shortest-path following ask for the same goal many times; one field costs tens of ms.
    """

    def __init__(self, grid: NavGrid, maxsize: int = 32) -> None:
        if maxsize < 1:
            raise ValueError(f"maxsize must be >= 1, got {maxsize}")
        self.grid = grid
        self.maxsize = maxsize
        self._fields: OrderedDict[tuple[int, int], np.ndarray] = OrderedDict()
        self.hits = 0
        self.misses = 0

    def field(self, goal_xz: Float[np.ndarray, "2"]) -> Float[np.ndarray, "R C"]:
        """Read-only distance field to ``goal_xz`` (snapped to the nearest navigable cell centre if not navigable)."""
        goal = snap_to_navigable(self.grid, goal_xz)
        key = (int(round(goal[0] * 1000.0)), int(round(goal[1] * 1000.0)))
        if key in self._fields:
            self.hits += 1
            self._fields.move_to_end(key)
            return self._fields[key]
        self.misses += 1
        f = _fmm_field(self.grid, goal)
        self._fields[key] = f
        if len(self._fields) > self.maxsize:
            self._fields.popitem(last=False)
        return f


def _check_cache(grid: NavGrid, cache: GeodesicCache | None) -> GeodesicCache:
    if cache is None:
        return GeodesicCache(grid, maxsize=1)
    if cache.grid is not grid:
        raise ValueError("this GeodesicCache belongs to another NavGrid")
    return cache


def geodesic_distance_field(grid: NavGrid, goal_xz: Float[np.ndarray, "2"],
                            cache: GeodesicCache | None = None) -> Float[np.ndarray, "R C"]:
    """Geodesic distance (metres, float32) from every cell centre to ``goal_xz``; +inf where unreachable.

    Fast marching (``skfmm.distance`` on a masked array, dx = res) over the goal's connected component, seeded with
    the circle of radius 2.5 cells around the exact goal point (inside it: Euclidean distances), which is more
    accurate near the goal than a single zero cell (the error against Euclidean distance in an empty room is
    measured by ``python -m rnr_viz.bench navgrid``). A goal outside the navigable set is first snapped to the
    centre of the nearest navigable cell. Pass a :class:`GeodesicCache` to reuse fields.
    """
    return _check_cache(grid, cache).field(goal_xz)


def _sample_field(grid: NavGrid, field: np.ndarray, p: np.ndarray) -> float:
    """Field value at a point: bilinear between the 4 surrounding cell centres if all finite, else the best of
    ``field[c] + |p - centre(c)|`` over the 3 x 3 cells around it."""
    f = (p - grid.origin_xz) / grid.res - 0.5  # continuous (col, row) with centres at integers
    c0, r0 = int(math.floor(f[0])), int(math.floor(f[1]))
    if 0 <= r0 < grid.shape[0] - 1 and 0 <= c0 < grid.shape[1] - 1:
        block = field[r0 : r0 + 2, c0 : c0 + 2].astype(np.float64)
        if np.all(np.isfinite(block)):
            tx, tz = f[0] - c0, f[1] - r0
            top = block[0, 0] * (1 - tx) + block[0, 1] * tx
            bottom = block[1, 0] * (1 - tx) + block[1, 1] * tx
            return float(top * (1 - tz) + bottom * tz)
    rc = grid.world_to_cell(p)
    best = math.inf
    for dr in (-1, 0, 1):
        for dc in (-1, 0, 1):
            r, c = rc[0] + dr, rc[1] + dc
            if 0 <= r < grid.shape[0] and 0 <= c < grid.shape[1] and np.isfinite(field[r, c]):
                best = min(best, float(field[r, c]) + euclidean(p, grid.cell_to_world((r, c))))
    return best


def geodesic_distance(grid: NavGrid, a_xz: Float[np.ndarray, "2"], b_xz: Float[np.ndarray, "2"],
                      cache: GeodesicCache | None = None) -> float:
    """Shortest navigable path length from ``a_xz`` to ``b_xz``, metres; ``inf`` if they are disconnected.

    Points outside the navigable set are snapped to the nearest navigable cell centre first.
    """
    field = geodesic_distance_field(grid, b_xz, cache)
    return _sample_field(grid, field, snap_to_navigable(grid, a_xz))


def sample_navigable_point(grid: NavGrid, rng: np.random.Generator, min_clearance: float = 0.0) -> np.ndarray:
    """A uniformly random navigable world point (x, z) whose cell has clearance >= ``min_clearance`` metres.

    Raises:
        ValueError: if no navigable cell has that clearance.
    """
    cells = np.argwhere(grid.navigable & (grid.clearance >= min_clearance))
    if len(cells) == 0:
        raise ValueError(f"no navigable cell with clearance >= {min_clearance} m")
    rc = cells[rng.integers(len(cells))]
    offset = rng.uniform(-0.49, 0.49, size=2) * grid.res
    return grid.cell_to_world(rc) + offset
