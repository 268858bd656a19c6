"""World <-> map-cell conversions for the RNR-Map grid (see conventions: row = +Z, col = +X, anchor at centre cell)."""

import numpy as np
from jaxtyping import Float, Int

from rnr_viz.conventions import MAP_CELL_SIZE, MAP_CELLS
from rnr_viz.geometry.transforms import Pose2D


def map_xz_to_cell(
    p_xz: Float[np.ndarray, "*N 2"], cells: int = MAP_CELLS, cell_size: float = MAP_CELL_SIZE
) -> Int[np.ndarray, "*N 2"]:
    """Map-frame (x_m, z_m) to integer (row, col) by rounding (the paper's F_reg digitisation).

    >>> map_xz_to_cell(np.array([0.0, 0.0])).tolist()
    [64, 64]
    """
    p = np.asarray(p_xz, dtype=np.float64)
    col = np.floor(p[..., 0] / cell_size + 0.5).astype(np.int64) + cells // 2
    row = np.floor(p[..., 1] / cell_size + 0.5).astype(np.int64) + cells // 2
    return np.stack([row, col], -1)


def cell_to_map_xz(
    rc: Float[np.ndarray, "*N 2"], cells: int = MAP_CELLS, cell_size: float = MAP_CELL_SIZE
) -> Float[np.ndarray, "*N 2"]:
    """(row, col) (integer or fractional) to the map-frame (x_m, z_m) of that cell's centre."""
    rc = np.asarray(rc, dtype=np.float64)
    x = (rc[..., 1] - cells // 2) * cell_size
    z = (rc[..., 0] - cells // 2) * cell_size
    return np.stack([x, z], -1)


def world_xz_to_cell(p_xz: Float[np.ndarray, "*N 2"], T_world_map: Pose2D, **kw: float) -> Int[np.ndarray, "*N 2"]:
    """World (x, z) to map cell (row, col), for a map anchored at ``T_world_map``."""
    return map_xz_to_cell(T_world_map.inverse().apply(p_xz), **kw)


def cell_to_world_xz(rc: Float[np.ndarray, "*N 2"], T_world_map: Pose2D, **kw: float) -> Float[np.ndarray, "*N 2"]:
    """Map cell (row, col) to the world (x, z) of its centre."""
    return T_world_map.apply(cell_to_map_xz(rc, **kw))
