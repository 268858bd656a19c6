"""Benchmark of the navigation layer: ``python -m rnr_viz.bench navgrid [--quick]``.

Times :func:`rnr_viz.scene.navigability.build_nav_grid`, one geodesic distance field (fast marching, no cache) and a
simulator step without rendering (sliding motion, with and without ANS noise) on the box room and on a synthetic
20 m x 20 m house (walls with door gaps and tables with thin legs), median of repeated runs; and the relative error
of geodesic against Euclidean distance in an empty 20 m x 20 m room.
"""

import argparse
import time

import numpy as np

from rnr_viz.benchmarks.common import format_table, save_results, time_median
from rnr_viz.scene.boxroom import make_box_room
from rnr_viz.scene.navigability import (
    GeodesicCache,
    _fmm_field,
    build_nav_grid,
    euclidean,
    geodesic_distance,
    sample_navigable_point,
)
from rnr_viz.scene.simulator import SimConfig, Simulator
from rnr_viz.scene.types import Action, SceneMesh


def _box_tris(lo: tuple[float, float, float], hi: tuple[float, float, float]) -> np.ndarray:
    """12 triangles (12, 3, 3) of an axis-aligned box."""
    x0, y0, z0 = lo
    x1, y1, z1 = hi
    c = np.array([[x0, y0, z0], [x1, y0, z0], [x1, y0, z1], [x0, y0, z1],
                  [x0, y1, z0], [x1, y1, z0], [x1, y1, z1], [x0, y1, z1]], np.float32)
    quads = [(0, 1, 2, 3), (4, 7, 6, 5), (0, 4, 5, 1), (1, 5, 6, 2), (2, 6, 7, 3), (3, 7, 4, 0)]
    return np.array([[c[a], c[b], c[d]] for a, b, cc, d in quads for (b, d) in ((b, cc), (cc, d))], np.float32)


def synthetic_house(size: float = 20.0, room: float = 4.0, n_tables: int = 150, seed: int = 0) -> SceneMesh:
    """A grid of rooms with 0.1 m walls and 0.9 m door gaps, plus tables (top + 4 thin legs) at random."""
    rng = np.random.default_rng(seed)
    tris = [_box_tris((0, -0.01, 0), (size, 0.0, size)), _box_tris((0, 2.7, 0), (size, 2.71, size))]
    t = 0.1
    for k in range(int(size / room) + 1):
        p = k * room
        for a in np.arange(0.0, size, room):
            gap = a + rng.uniform(0.8, room - 1.7) if 0 < k < size / room else None
            segs = [(a, a + room)] if gap is None else [(a, gap), (gap + 0.9, a + room)]
            for s0, s1 in segs:
                tris.append(_box_tris((p - t / 2, 0, s0), (p + t / 2, 2.7, s1)))  # wall along z
                tris.append(_box_tris((s0, 0, p - t / 2), (s1, 2.7, p + t / 2)))  # wall along x
    for _ in range(n_tables):
        x, z = rng.uniform(0.5, size - 1.5, 2)
        w, d, h = rng.uniform(0.4, 1.2), rng.uniform(0.4, 1.0), rng.uniform(0.4, 0.9)
        tris.append(_box_tris((x, h - 0.03, z), (x + w, h, z + d)))
        for lx, lz in ((x, z), (x + w - 0.04, z), (x, z + d - 0.04), (x + w - 0.04, z + d - 0.04)):
            tris.append(_box_tris((lx, 0, lz), (lx + 0.04, h - 0.03, lz + 0.04)))
    tri = np.concatenate(tris)
    f = len(tri)
    return SceneMesh(
        vertices=tri.reshape(-1, 3), faces=np.arange(3 * f, dtype=np.int32).reshape(-1, 3),
        face_uv=np.zeros((f, 3, 2), np.float32), face_texture=-np.ones(f, np.int32),
        face_color=np.full((f, 3), 0.6, np.float32), textures=np.zeros((0, 1, 1, 3), np.uint8), name="synthetic_house",
    )


def _step_us(mesh: SceneMesh, noise: bool, n: int) -> float:
    sim = Simulator(mesh, SimConfig(actuation_noise=noise, odometry_noise=noise), render=False)
    sim.reset()
    rng = np.random.default_rng(0)
    actions = [Action(int(a)) for a in rng.choice([1, 1, 1, 2, 3], size=n)]
    t0 = time.perf_counter()
    for a in actions:
        sim.step(a)
    return (time.perf_counter() - t0) / n * 1e6


def geodesic_error(n_goals: int = 10, n_starts: int = 50, seed: int = 0) -> dict[str, float]:
    """Relative error of geodesic distance against Euclidean distance in an empty 20 m x 20 m room (pairs > 1 m)."""
    grid = build_nav_grid(make_box_room(size_xz=(20.0, 20.0), obstacle=None))
    rng = np.random.default_rng(seed)
    cache = GeodesicCache(grid, maxsize=1)
    errs = []
    for _ in range(n_goals):
        b = rng.uniform(1.0, 19.0, 2)
        for _ in range(n_starts):
            a = rng.uniform(1.0, 19.0, 2)
            e = euclidean(a, b)
            if e > 1.0:
                errs.append((geodesic_distance(grid, a, b, cache) - e) / e)
    errs = np.array(errs)
    return {"pairs": len(errs), "mean_rel_err_pct": 100 * float(np.mean(errs)),
            "mean_abs_rel_err_pct": 100 * float(np.abs(errs).mean()), "max_abs_rel_err_pct": 100 * float(np.abs(errs).max())}


def main(argv: list[str]) -> dict:
    ap = argparse.ArgumentParser(prog="python -m rnr_viz.bench navgrid")
    ap.add_argument("--quick", action="store_true", help="fewer repeats and steps")
    args = ap.parse_args(argv)
    repeats, steps = (5, 2000) if args.quick else (20, 10000)
    dense = synthetic_house(n_tables=400)
    dense.name = "synthetic_house_dense"
    scenes = [make_box_room(), synthetic_house(), dense]
    rows = []
    for mesh in scenes:
        build = time_median(lambda m=mesh: build_nav_grid(m), repeats=repeats, warmup=1)
        grid = build_nav_grid(mesh)
        goal = sample_navigable_point(grid, np.random.default_rng(1))
        fmm = time_median(lambda g=grid, q=goal: _fmm_field(g, q), repeats=repeats, warmup=1)
        rows.append({
            "scene": mesh.name, "triangles": mesh.num_faces, "grid": f"{grid.shape[0]}x{grid.shape[1]}",
            "navigable_m2": grid.navigable_area, "build_ms": build["median_ms"], "geodesic_field_ms": fmm["median_ms"],
            "step_us": _step_us(mesh, False, steps), "step_noisy_us": _step_us(mesh, True, steps),
        })
    err = geodesic_error()
    table = format_table(rows) + "\n\ngeodesic vs Euclidean, empty 20 m x 20 m room:\n" + format_table([err])
    results = {"rows": rows, "geodesic_error": err}
    save_results("navgrid", {"repeats": repeats, "steps": steps, "render": False}, results, table)
    return results
