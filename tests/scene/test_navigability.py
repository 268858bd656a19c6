"""Navigability grid, clearance, connected components and geodesic distances on small synthetic scenes."""

import math

import numpy as np
import pytest

from rnr_viz.scene.boxroom import make_box_room
from rnr_viz.scene.navigability import (
    GeodesicCache,
    build_nav_grid,
    euclidean,
    geodesic_distance,
    geodesic_distance_field,
    sample_navigable_point,
    snap_to_navigable,
)
from rnr_viz.scene.types import SceneMesh

BOX = (0.8, 0.8, 1.6, 1.4)  # make_box_room's default obstacle footprint (x0, z0, x1, z1)


def _with_triangles(base: SceneMesh, tris: np.ndarray) -> SceneMesh:
    """``base`` plus extra triangles (F, 3, 3) (untextured grey)."""
    tris = np.asarray(tris, np.float32).reshape(-1, 3, 3)
    v = np.concatenate([base.vertices, tris.reshape(-1, 3)])
    f = np.concatenate([base.faces, len(base.vertices) + np.arange(tris.size // 3, dtype=np.int32).reshape(-1, 3)])
    k = len(tris)
    return SceneMesh(
        vertices=v, faces=f,
        face_uv=np.concatenate([base.face_uv, np.zeros((k, 3, 2), np.float32)]),
        face_texture=np.concatenate([base.face_texture, -np.ones(k, np.int32)]),
        face_color=np.concatenate([base.face_color, np.full((k, 3), 0.5, np.float32)]),
        textures=base.textures, floor_y=base.floor_y, name="test_scene",
    )


def _quad(p0, p1, p2, p3) -> np.ndarray:
    return np.array([[p0, p1, p2], [p0, p2, p3]], np.float32)


def _rect_distance(p: np.ndarray, rect: tuple[float, float, float, float]) -> np.ndarray:
    """Distance of points (N, 2) to an axis-aligned rectangle (0 inside)."""
    x0, z0, x1, z1 = rect
    dx = np.maximum(np.maximum(x0 - p[:, 0], p[:, 0] - x1), 0.0)
    dz = np.maximum(np.maximum(z0 - p[:, 1], p[:, 1] - z1), 0.0)
    return np.hypot(dx, dz)


@pytest.fixture(scope="module")
def grid():
    return build_nav_grid(make_box_room())


def test_indexing_round_trip(grid):
    rc = np.array([[3, 7], [50, 40], [0, 0]])
    assert np.array_equal(grid.world_to_cell(grid.cell_to_world(rc)), rc)
    xz = np.array([1.23, 4.56])
    r, c = grid.world_to_cell(xz)
    assert r == math.floor((4.56 - grid.origin_xz[1]) / grid.res)
    assert c == math.floor((1.23 - grid.origin_xz[0]) / grid.res)
    assert grid.is_navigable(np.array([3.0, 3.0])) is True
    assert grid.is_navigable(np.array([-5.0, 3.0])) is False  # outside the grid
    many = grid.is_navigable(np.array([[3.0, 3.0], [1.2, 1.1], [100.0, 0.0]]))
    assert many.tolist() == [True, False, False]
    assert grid.is_navigable_xz(3.0, 3.0) and not grid.is_navigable_xz(1.2, 1.1)
    assert np.array_equal(grid.navigable_many(np.array([[3.0, 3.0], [1.2, 1.1], [100.0, 0.0]])), many)
    with pytest.raises(ValueError, match="shape"):
        grid.is_navigable(np.array([1.0, 2.0, 3.0]))


def test_obstacle_cells_where_the_box_is(grid):
    x0, z0, x1, z1 = BOX
    rr, cc = np.mgrid[: grid.shape[0], : grid.shape[1]]
    centres = grid.cell_to_world(np.stack([rr, cc], -1))
    inside = (centres[..., 0] > x0) & (centres[..., 0] < x1) & (centres[..., 1] > z0) & (centres[..., 1] < z1)
    assert inside.sum() > 150
    assert grid.obstacle[inside].all()
    assert not grid.navigable[inside].any()
    open_area = (centres[..., 0] > 2.2) & (centres[..., 0] < 3.6) & (centres[..., 1] > 2.0) & (centres[..., 1] < 4.6)
    assert not grid.obstacle[open_area].any() and grid.navigable[open_area].all()


def test_navigable_keeps_agent_radius_from_walls_and_box(grid):
    centres = grid.cell_to_world(np.argwhere(grid.navigable))
    to_walls = np.min(np.stack([centres[:, 0], 4.0 - centres[:, 0], centres[:, 1], 5.0 - centres[:, 1]]), 0)
    assert to_walls.min() > 0.1
    # clearance is measured between cell centres, so at the box's convex corners a navigable cell centre may come
    # within half a cell less than the radius of the true corner; along its faces the full radius holds
    d_box = _rect_distance(centres, BOX)
    assert d_box.min() > 0.1 - grid.res / 2
    x0, z0, x1, z1 = BOX
    beside = ((centres[:, 0] > x0) & (centres[:, 0] < x1)) | ((centres[:, 1] > z0) & (centres[:, 1] < z1))
    assert d_box[beside].min() > 0.1
    # and it is not overly conservative: cells 0.2 m from the walls are navigable
    assert grid.is_navigable(np.array([0.2, 2.5])) and grid.is_navigable(np.array([3.8, 2.5]))
    assert grid.is_navigable(np.array([2.0, 0.2])) and grid.is_navigable(np.array([2.0, 4.8]))
    # navigable area: the room shrunk by ~0.15 m per side, minus the grown box
    assert 14.0 < grid.navigable_area < 17.5
    assert set(np.unique(grid.component[grid.navigable])) == {1}


def test_clearance_is_exact_distance(grid):
    p = np.array([3.025, 3.525])  # a cell centre; nearest wall: x = 4 at ~1 m (box corner 2.6 m away)
    cl = grid.clearance_at(p)
    assert 0.95 <= cl <= 1.05
    assert grid.clearance.dtype == np.float32
    assert grid.clearance[~grid.floor].max() == 0.0
    assert grid.clearance[grid.obstacle].max() == 0.0


def test_vertical_wall_and_detour():
    wall = _quad((2.0, 0.0, 0.0), (2.0, 0.0, 3.0), (2.0, 2.6, 3.0), (2.0, 2.6, 0.0))  # zero-thickness wall
    g = build_nav_grid(_with_triangles(make_box_room(obstacle=None), wall))
    for z in np.arange(0.1, 2.95, 0.05):
        r, c = g.world_to_cell(np.array([2.0, z]))
        assert g.obstacle[r, c - 1 : c + 2].any(), z
    assert not g.is_navigable(np.array([2.0, 1.5]))
    a, b = np.array([1.0, 1.0]), np.array([3.0, 1.0])
    d = geodesic_distance(g, a, b)
    around = 2 * math.hypot(1.0, 3.1 - 1.0)  # via the wall's free end at z ~ 3.1
    assert around - 0.05 < d < around + 0.25


def test_band_clipping_of_a_slanted_triangle():
    # a ramp rising from y = 0 at z = 1 to y = 3 at z = 4: only z in [1.1, 2.5] lies in the band [0.1, 1.5]
    ramp = _quad((1.0, 0.0, 1.0), (3.0, 0.0, 1.0), (3.0, 3.0, 4.0), (1.0, 3.0, 4.0))
    g = build_nav_grid(_with_triangles(make_box_room(obstacle=None), ramp))
    assert g.obstacle[g.world_to_cell(np.array([2.0, 1.8]))[0], g.world_to_cell(np.array([2.0, 1.8]))[1]]
    for z in (0.9, 1.02, 2.6, 3.0, 3.8):
        r, c = g.world_to_cell(np.array([2.0, z]))
        assert not g.obstacle[r, c], z
    for z in (1.15, 1.5, 2.0, 2.45):
        r, c = g.world_to_cell(np.array([2.0, z]))
        assert g.obstacle[r, c], z


def test_overlapping_faces_do_not_cancel():
    # a table top: two horizontal faces at the same footprint (a single even-odd fillPoly would erase it)
    top = _quad((2.0, 0.7, 2.0), (3.0, 0.7, 2.0), (3.0, 0.7, 3.0), (2.0, 0.7, 3.0))
    bottom = _quad((2.0, 0.68, 2.0), (2.0, 0.68, 3.0), (3.0, 0.68, 3.0), (3.0, 0.68, 2.0))
    g = build_nav_grid(_with_triangles(make_box_room(obstacle=None), np.concatenate([top, bottom])))
    for p in ([2.5, 2.5], [2.1, 2.1], [2.9, 2.9], [2.2, 2.8]):
        r, c = g.world_to_cell(np.array(p))
        assert g.obstacle[r, c], p


def test_components_keep_largest_and_disconnected_geodesic():
    wall = _quad((1.5, 0.0, 0.0), (1.5, 0.0, 5.0), (1.5, 2.6, 5.0), (1.5, 2.6, 0.0))  # splits the room
    mesh = _with_triangles(make_box_room(obstacle=None), wall)
    g_all = build_nav_grid(mesh, keep_largest=False)
    assert set(np.unique(g_all.component[g_all.navigable])) == {1, 2}
    a, b = np.array([0.7, 2.5]), np.array([3.0, 2.5])
    assert g_all.is_navigable(a) and g_all.is_navigable(b)
    assert geodesic_distance(g_all, a, b) == math.inf
    assert abs(geodesic_distance(g_all, b, np.array([3.0, 4.0])) - 1.5) < 0.02
    g = build_nav_grid(mesh)
    assert g.is_navigable(b) and not g.is_navigable(a)  # the larger side (x in [1.5, 4]) is kept


def test_geodesic_matches_euclidean_in_open_space(grid):
    rng = np.random.default_rng(0)
    cache = GeodesicCache(grid, maxsize=4)
    errors = []
    for _ in range(30):
        a = rng.uniform([2.0, 1.9], [3.7, 4.7])
        b = rng.uniform([2.0, 1.9], [3.7, 4.7])
        e = euclidean(a, b)
        if e < 0.5:
            continue
        d = geodesic_distance(grid, a, b, cache)
        errors.append(abs(d - e) / e)
    assert len(errors) > 20
    assert max(errors) < 0.02
    assert np.mean(errors) < 0.005


def test_geodesic_is_longer_around_the_obstacle(grid):
    a, b = np.array([1.2, 0.4]), np.array([1.2, 1.85])  # either side of the box
    d = geodesic_distance(grid, a, b)
    e = euclidean(a, b)
    assert d > 1.2 * e
    # an explicit navigable detour around the box's -x side bounds it from above
    detour = np.array([a, [0.6, 0.6], [0.6, 1.6], b])
    for p, q in zip(detour[:-1], detour[1:]):
        assert grid.is_navigable(p + np.linspace(0, 1, 50)[:, None] * (q - p)).all()
    assert d < sum(euclidean(p, q) for p, q in zip(detour[:-1], detour[1:]))


def test_field_cache_and_snapping(grid):
    cache = GeodesicCache(grid, maxsize=2)
    goal = np.array([3.0, 4.0])
    f = geodesic_distance_field(grid, goal, cache)
    assert f.dtype == np.float32 and f.shape == grid.shape and not f.flags.writeable
    assert np.isinf(f[~grid.navigable]).all() and np.isfinite(f[grid.navigable]).all()
    r, c = grid.world_to_cell(goal)
    assert f[r, c] < 0.04
    assert geodesic_distance_field(grid, goal, cache) is f and cache.hits == 1
    geodesic_distance_field(grid, np.array([1.0, 3.0]), cache)
    geodesic_distance_field(grid, np.array([2.0, 3.0]), cache)
    assert geodesic_distance_field(grid, goal, cache) is not f  # evicted (LRU of 2)
    with pytest.raises(ValueError, match="another NavGrid"):
        geodesic_distance_field(build_nav_grid(make_box_room()), goal, cache)
    # a goal inside the box is snapped to the nearest navigable cell centre
    inside = np.array([1.2, 1.1])
    snapped = snap_to_navigable(grid, inside)
    assert grid.is_navigable(snapped) and euclidean(snapped, inside) < 0.6
    fs = geodesic_distance_field(grid, inside)
    rs, cs = grid.world_to_cell(snapped)
    assert fs[rs, cs] < 1e-3 and np.isfinite(fs[grid.navigable]).all()


def test_sample_navigable_point(grid):
    rng = np.random.default_rng(1)
    pts = np.array([sample_navigable_point(grid, rng) for _ in range(300)])
    assert grid.is_navigable(pts).all()
    far = np.array([sample_navigable_point(grid, rng, min_clearance=1.0) for _ in range(100)])
    assert (grid.clearance_at(far) >= 1.0).all()
    with pytest.raises(ValueError, match="clearance"):
        sample_navigable_point(grid, rng, min_clearance=10.0)


def test_bad_input():
    room = make_box_room()
    with pytest.raises(ValueError, match="res"):
        build_nav_grid(room, res=0.0)
    with pytest.raises(ValueError, match="band"):
        build_nav_grid(room, band=(1.5, 0.1))
    ceiling_only = SceneMesh(
        vertices=np.array([[0, 2, 0], [1, 2, 0], [1, 2, 1]], np.float32), faces=np.array([[0, 1, 2]], np.int32),
        face_uv=np.zeros((1, 3, 2), np.float32), face_texture=-np.ones(1, np.int32),
        face_color=np.ones((1, 3), np.float32), textures=np.zeros((0, 1, 1, 3), np.uint8),
    )
    with pytest.raises(ValueError, match="no horizontal triangles"):
        build_nav_grid(ceiling_only)
