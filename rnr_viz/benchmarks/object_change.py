"""Benchmark of F_loc under object changes (paper supp. D.3, Table novel_loc_exp: OC1-OC4).

The maps and held-out queries of the ``localization`` benchmark; each query is re-rendered after random objects
(textured boxes and cylinders standing on the floor 0.5-3 m in front of the query camera) were added to the scene.
The change is rendered as a separate small mesh and composited by depth with the cached query frame: our renderer
shades every face view-independently and casts no shadows, so this z-buffer composite equals rendering a scene copy
with the extra geometry, at a fraction of the cost (no BVH rebuild of the apartment). The difficulty is the
fraction of pixels whose visible surface changed; levels as the paper's (commented) bins: OC1 (5, 10] %,
OC2 (10, 20] %, OC3 (20, 30] %, OC4 (30, 40] %. Each query is tried for each level (object count and size grow with
the level, up to ``--attempts`` draws); recall per level at 0.25 / 0.5 / 1 m and the unchanged recall of the same
queries. With ``--verify`` (default) every changed and unchanged query is also localized by F_loc + render
verification + pose search (:func:`verify_peaks` with its defaults); the map renders the scene without the objects,
so its renders are compared with a query they no longer match everywhere. ``python -m rnr_viz.bench object_change [--queries 300
--per-level 300 --no-verify]``.
"""

import argparse
import math
from dataclasses import asdict

import numpy as np
import torch
import trimesh

from rnr_viz.benchmarks._locbench import TrajectoryCase, load_models, recall_rows
from rnr_viz.benchmarks.common import format_table, save_results
from rnr_viz.benchmarks.localization import make_cases, run_floc, run_verified
from rnr_viz.geometry.camera import Intrinsics
from rnr_viz.geometry.transforms import Pose2D
from rnr_viz.model.verify import VerifyConfig
from rnr_viz.scene.renderer import Renderer
from rnr_viz.scene.types import SceneMesh

LEVELS: list[tuple[str, float, float]] = [("OC1", 0.05, 0.10), ("OC2", 0.10, 0.20), ("OC3", 0.20, 0.30),
                                          ("OC4", 0.30, 0.40)]
"""(name, low, high] fraction of changed pixels."""


def random_objects(rng: np.random.Generator, pose: Pose2D, level: int, floor_y: float = 0.0) -> SceneMesh:
    """1-4 textured boxes / cylinders on the floor in front of ``pose`` (world frame); larger for higher levels."""
    verts, faces, uvs, tex, cols = [], [], [], [], []
    n_obj = int(rng.integers(1, 2 + level))
    textures = []
    for k in range(n_obj):
        s = rng.uniform(0.25, 0.45) * (1.0 + 0.35 * level)
        h = rng.uniform(0.3, 1.3)
        m = trimesh.creation.box((s, h, s * rng.uniform(0.6, 1.4))) if rng.random() < 0.6 else \
            trimesh.creation.cylinder(radius=s / 2, height=h, sections=16, transform=trimesh.transformations.
                                      rotation_matrix(math.pi / 2, [1, 0, 0]))
        d, lat = rng.uniform(0.5, 3.0), rng.uniform(-0.6, 0.6) * rng.uniform(0.5, 3.0)
        xz = pose.apply(np.array([-lat, -d]))
        v = np.asarray(m.vertices) @ trimesh.transformations.rotation_matrix(rng.uniform(0, math.pi), [0, 1, 0])[
            :3, :3].T + np.array([xz[0], floor_y + h / 2, xz[1]])
        f = np.asarray(m.faces) + sum(len(x) for x in verts)
        verts.append(v)
        faces.append(f)
        uvs.append(np.stack([(v[:, 0] + v[:, 2]) * 2.0, v[:, 1] * 2.0], 1)[np.asarray(m.faces)])
        tex.append(np.full(len(f), k))
        cols.append(np.tile(rng.uniform(0.5, 1.0, 3), (len(f), 1)))
        base = rng.uniform(0, 255, (1, 1, 3))
        noise = rng.uniform(-60, 60, (8, 8, 1)).repeat(8, 0).repeat(8, 1) + rng.uniform(-30, 30, (64, 64, 3))
        textures.append(np.clip(base + noise, 0, 255).astype(np.uint8))
    return SceneMesh(np.concatenate(verts).astype(np.float32), np.concatenate(faces).astype(np.int32),
                     np.concatenate(uvs).astype(np.float32), np.concatenate(tex).astype(np.int32),
                     np.concatenate(cols).astype(np.float32), np.stack(textures), floor_y, "objects")


def composite(rgb: np.ndarray, depth: np.ndarray, objects: SceneMesh, pose: Pose2D
              ) -> tuple[np.ndarray, np.ndarray, float]:
    """The frame with the objects added (z-buffer), and the fraction of changed pixels."""
    K = Intrinsics.from_hfov(*depth.shape)
    out = Renderer(objects, K).render(pose.camera_matrix(objects.floor_y))
    scene_d = np.where(depth > 0, depth, np.inf)
    front = (out.depth > 0) & (out.depth < scene_d)
    return np.where(front[..., None], out.rgb, rgb), np.where(front, out.depth, depth), float(front.mean())


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(prog="python -m rnr_viz.bench object_change")
    ap.add_argument("--queries", type=int, default=300, help="held-out queries (each tried at every level)")
    ap.add_argument("--per-level", type=int, default=300, help="stop a level after this many samples")
    ap.add_argument("--attempts", type=int, default=8, help="object draws per (query, level)")
    ap.add_argument("--variant", default="loc", choices=["loc", "nav"])
    ap.add_argument("--localizer", default="")
    ap.add_argument("--autoencoder", default="")
    ap.add_argument("--threads", type=int, default=1, help="torch threads (1 measured fastest on the shared 2 cores)")
    ap.add_argument("--verify", action=argparse.BooleanOptionalAction, default=True,
                    help="also localize every query with render verification + pose search (~0.8 s each)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--data-root", default="cache/trajectories")
    ap.add_argument("--results-dir", default=None)
    a = ap.parse_args(argv)
    torch.set_num_threads(a.threads)
    model, loc, weights = load_models(a.autoencoder, a.localizer, a.variant, a.seed)
    rng = np.random.default_rng([a.seed, 7])
    cases = make_cases(model, a.queries, a.data_root, a.seed)
    vcfg = VerifyConfig(seed=a.seed) if a.verify else None
    levels = ["none", *(name for name, _, _ in LEVELS)]
    err = {lv: [] for lv in levels}
    err_v = {lv: [] for lv in levels}
    ms_v = {lv: [] for lv in levels}
    frac = {lv: [] for lv in levels}

    def measure(level: str, case: TrajectoryCase, qi: int, rgb: np.ndarray, depth: np.ndarray, f: float) -> None:
        err[level].append(run_floc(loc, model, case, rgb, depth, qi)["err"])
        frac[level].append(f)
        if vcfg is not None:
            v = run_verified(loc, model, case, qi, vcfg, rgb, depth)
            err_v[level].append(v["err"])
            ms_v[level].append(v["ms"])

    for case in cases:
        for qi in case.q_idx:
            measure("none", case, int(qi), case.rgb[qi], case.depth[qi], 0.0)
            world = Pose2D(*map(float, case.world_poses[qi]))
            for li, (name, lo, hi) in enumerate(LEVELS):
                if len(err[name]) >= a.per_level:
                    continue
                for _ in range(a.attempts):
                    rgb, depth, f = composite(case.rgb[qi], case.depth[qi], random_objects(rng, world, li), world)
                    if lo < f <= hi:
                        measure(name, case, int(qi), rgb, depth, f)
                        break
    methods = [(f"F_loc ({a.variant})", err, {lv: [] for lv in levels})]
    if vcfg is not None:
        methods.append((f"F_loc ({a.variant}) + verification + pose search", err_v, ms_v))
    rows = []
    for lv in levels:
        for method, errs, times in methods:
            e, ms = np.array(errs[lv]), times[lv]
            row = recall_rows(method, e, None, float(np.median(ms)) if ms else float("nan"))
            row.update(level=lv, avg_changed=float(np.mean(frac[lv])) if len(e) else float("nan"),
                       mean_err_m=float(e.mean()) if len(e) else float("nan"))
            rows.append(row)
    cols = ["level", "method", "queries", "avg_changed", "mean_err_m", "r@0.25m", "r@0.5m", "r@1m", "ms_per_query"]
    table = format_table(rows, cols)
    config = {**vars(a), **weights, "verify_config": asdict(vcfg) if vcfg is not None else None}
    save_results(f"object_change_{a.variant}", config, rows, table, a.results_dir)
    return {"rows": rows}
