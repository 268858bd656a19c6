"""Benchmark of the RGB-D ray-cast renderer (the simulator's sensor): frames/s on one core.

``python -m rnr_viz.bench render [--scene PATH|default|procedural|boxroom|clutter] [--size 128] [--frames 200]
[--antialias 2] [--seed 0]``. The process pins itself to one CPU core (where the OS allows) and renders ``frames``
views from random inside-the-scene poses at camera height: plain (``antialias = 1``), anti-aliased (``size *
antialias`` rendered and averaged down) and with bilinear texture lookup. Reports median ms/frame and fps, plus the
ray-cast share, as wall-clock time and as the thread's CPU time (robust to other processes' load on a shared machine);
writes ``benchmarks/results/render.json``.
"""

import argparse
import os
import statistics
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from rnr_viz.benchmarks.common import format_table, save_results
from rnr_viz.conventions import CAMERA_HEIGHT, HFOV_DEG
from rnr_viz.geometry.camera import Intrinsics
from rnr_viz.geometry.transforms import Pose2D
from rnr_viz.scene.renderer import Renderer
from rnr_viz.scene.types import SceneMesh

DEFAULT_GLB = Path(__file__).resolve().parents[2] / "scenes" / "apartment_a.glb"
"""The shipped default scene, used when present."""


def _load(scene: str, seed: int) -> tuple[SceneMesh, str]:
    """The benchmark scene and a description of where it came from.

    ``default``: ``scenes/apartment_a.glb`` if present, else a procedural apartment if the generator works, else the box
    room (the description records which, and why).
    """
    if scene == "default":
        if DEFAULT_GLB.exists():
            return _load(str(DEFAULT_GLB), seed)
        try:
            return _load("procedural", seed)
        except ImportError as exc:
            mesh, source = _load("boxroom", seed)
            return mesh, f"{source} (no scenes/apartment_a.glb; procedural generator unavailable: {exc})"
    if scene == "procedural":
        from rnr_viz.scene.procedural import generate_apartment

        return generate_apartment(seed), f"procedural generate_apartment(seed={seed})"
    if scene == "boxroom":
        from rnr_viz.scene.boxroom import make_box_room

        return make_box_room(), "boxroom make_box_room()"
    if scene == "clutter":
        return clutter_room(seed), f"clutter_room(seed={seed}): box room + 130 spheres"
    from rnr_viz.scene.mesh_io import load_scene

    return load_scene(scene), f"file {scene}"


def clutter_room(seed: int, n_spheres: int = 130, subdivisions: int = 3) -> SceneMesh:
    """A many-triangle stress scene: the box room plus ``n_spheres`` grey icospheres of radius 5 cm (~166k faces)."""
    import trimesh

    from rnr_viz.scene.boxroom import make_box_room

    room = make_box_room()
    sphere = trimesh.creation.icosphere(subdivisions=subdivisions, radius=0.05)
    centres = np.random.default_rng(seed).uniform([0.2, 0.1, 0.2], [3.8, 2.5, 4.8], size=(n_spheres, 3))
    nv, nf = len(sphere.vertices), len(sphere.faces)
    vertices = np.concatenate([room.vertices, (sphere.vertices[None] + centres[:, None]).reshape(-1, 3)])
    offsets = len(room.vertices) + nv * np.arange(n_spheres)
    faces = np.concatenate([room.faces, (sphere.faces[None] + offsets[:, None, None]).reshape(-1, 3)])
    extra = n_spheres * nf
    return SceneMesh(
        vertices=vertices.astype(np.float32), faces=faces.astype(np.int32),
        face_uv=np.concatenate([room.face_uv, np.zeros((extra, 3, 2), np.float32)]),
        face_texture=np.concatenate([room.face_texture, np.full(extra, -1, np.int32)]),
        face_color=np.concatenate([room.face_color, np.full((extra, 3), 0.6, np.float32)]),
        textures=room.textures, floor_y=room.floor_y, name="clutter_room")


def sample_poses(renderer: Renderer, mesh: SceneMesh, n: int, seed: int) -> list[np.ndarray]:
    """``n`` camera matrices at random (x, z, yaw) inside the scene: the ray down must hit the floor, the ray up
    something (inside a building), and four horizontal rays must travel >= 0.2 m (not inside a wall)."""
    rng = np.random.default_rng(seed)
    lo, hi = mesh.bounds()
    cam_y = mesh.floor_y + CAMERA_HEIGHT
    poses: list[np.ndarray] = []
    dirs = np.array([[0, -1, 0], [0, 1, 0], [1, 0, 0], [-1, 0, 0], [0, 0, 1], [0, 0, -1]], np.float32)
    for _ in range(50):
        xz = rng.uniform(lo[[0, 2]] + 0.3, hi[[0, 2]] - 0.3, size=(20 * n, 2))
        origins = np.repeat(np.column_stack([xz[:, 0], np.full(len(xz), cam_y), xz[:, 1]]), 6, axis=0)
        t, _, _, _ = renderer.render_rays(origins, np.tile(dirs, (len(xz), 1)))
        t = t.reshape(-1, 6)
        ok = (np.abs(t[:, 0] - CAMERA_HEIGHT) < 0.05) & np.isfinite(t[:, 1]) & (t[:, 2:] >= 0.2).all(1)
        for x, z in xz[ok]:
            poses.append(Pose2D(float(x), float(z), float(rng.uniform(-np.pi, np.pi))).camera_matrix(mesh.floor_y))
        if len(poses) >= n:
            return poses[:n]
    raise RuntimeError(f"found only {len(poses)} of {n} poses inside scene {mesh.name!r}")


def _idlest_core(sample_s: float = 0.3) -> int | None:
    """The allowed CPU with the most idle time over ``sample_s`` (from /proc/stat), or None if unreadable."""

    def idle() -> dict[int, int]:
        out = {}
        with open("/proc/stat") as f:
            for line in f:
                name, *vals = line.split()
                if name.startswith("cpu") and name != "cpu":
                    out[int(name[3:])] = int(vals[3]) + int(vals[4])  # idle + iowait
        return out

    try:
        a = idle()
        time.sleep(sample_s)
        b = idle()
    except (OSError, ValueError, IndexError):
        return None
    allowed = os.sched_getaffinity(0)
    gains = {c: b[c] - a[c] for c in a if c in b and c in allowed}
    return max(gains, key=gains.get) if gains else None


def _pin_one_core() -> str:
    if not hasattr(os, "sched_setaffinity"):
        return "not pinned (no sched_setaffinity)"
    core = _idlest_core()
    core = min(os.sched_getaffinity(0)) if core is None else core
    os.sched_setaffinity(0, {core})
    return f"pinned to core {core}"


def _time_interleaved(fns: dict[str, Callable[[np.ndarray], Any]], poses: list[np.ndarray], frames: int,
                      warmup: int = 5) -> dict[str, dict[str, float]]:
    """Wall-clock median / min / max ms per call of each function, and the median CPU time of the calling thread
    (``cpu_ms``: what the call costs without the time other processes take the core away; the renderer is
    single-threaded). The functions take turns on each pose, so load from other processes hits all of them alike."""
    wall: dict[str, list[float]] = {name: [] for name in fns}
    cpu: dict[str, list[float]] = {name: [] for name in fns}
    for i in range(warmup + frames):
        T = poses[i % len(poses)]
        for name, fn in fns.items():
            c0, t0 = time.thread_time(), time.perf_counter()
            fn(T)
            if i >= warmup:
                wall[name].append((time.perf_counter() - t0) * 1e3)
                cpu[name].append((time.thread_time() - c0) * 1e3)
    out = {}
    for name, t in wall.items():
        med, cpu_med = statistics.median(t), statistics.median(cpu[name])
        out[name] = {"median_ms": med, "min_ms": min(t), "max_ms": max(t), "repeats": len(t), "fps": 1e3 / med,
                     "cpu_ms": cpu_med, "fps_cpu": 1e3 / cpu_med}
    return out


def _cast_only(renderer: Renderer) -> Callable[[np.ndarray], Any]:
    """The ray cast of a plain render, without colouring."""
    return lambda T: renderer._cast(T[:3, :3].astype(np.float32), T[:3, 3].astype(np.float32), renderer._rays_colour)


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(prog="python -m rnr_viz.bench render", description=__doc__.split("\n")[0])
    ap.add_argument("--scene", default="default", help="a mesh path, 'default', 'procedural', 'boxroom' or 'clutter'")
    ap.add_argument("--size", type=int, default=128, help="output image side, pixels")
    ap.add_argument("--frames", type=int, default=200, help="timed frames per variant")
    ap.add_argument("--antialias", type=int, default=2, help="supersampling factor of the anti-aliased variant")
    ap.add_argument("--seed", type=int, default=0, help="seed of the poses (and of a procedural scene)")
    ap.add_argument("--out-dir", type=Path, default=None, help="results folder (default benchmarks/results)")
    args = ap.parse_args(argv)
    pinning = _pin_one_core()
    t0 = time.perf_counter()
    mesh, source = _load(args.scene, args.seed)
    load_s = time.perf_counter() - t0
    K = Intrinsics.from_hfov(args.size, args.size, HFOV_DEG)
    t0 = time.perf_counter()
    plain = Renderer(mesh, K)
    build_s = time.perf_counter() - t0
    poses = sample_poses(plain, mesh, min(args.frames, 100), args.seed)
    aa = plain.with_intrinsics(K, antialias=args.antialias)
    bilinear = Renderer(mesh, K, texture_filter="bilinear")
    fns = {"plain": plain.render, f"antialias {args.antialias}": aa.render, "bilinear": bilinear.render,
           "ray cast only": _cast_only(plain)}
    results: dict[str, Any] = _time_interleaved(fns, poses, args.frames)
    side = {"plain": args.size, f"antialias {args.antialias}": args.size * args.antialias}
    rows = [{"variant": name, "rendered": f"{side.get(name, args.size)}^2", "median_ms": st["median_ms"],
             "fps": st["fps"], "min_ms": st["min_ms"], "max_ms": st["max_ms"], "cpu_ms": st["cpu_ms"],
             "fps_cpu": st["fps_cpu"]} for name, st in results.items()]
    results.update(triangles=mesh.num_faces, scene=source, scene_load_s=load_s, embree_build_s=build_s, cpu=pinning,
                   load_average=list(os.getloadavg()) if hasattr(os, "getloadavg") else None)
    table = (f"scene: {source}, {mesh.num_faces} triangles; {args.size}x{args.size}, HFOV {HFOV_DEG:g}; "
             f"{pinning}; {args.frames} frames, {len(poses)} poses, variants interleaved; "
             f"load average {results['load_average']}\n" + format_table(rows))
    config = {k: (str(v) if isinstance(v, Path) else v) for k, v in vars(args).items()}
    save_results("render", config, results, table, out_dir=args.out_dir)
    return results
