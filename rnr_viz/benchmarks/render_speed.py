"""Benchmark of the RNR-Map decoder F_dec: full 128x128 and 64x64 renders, 200 rays forward + backward (tracking).

``python -m rnr_viz.bench render_speed [--threads 2] [--repeats 20]``. The map is built from one 10-frame sequence of
a test-split apartment trajectory (``--source boxroom``: a synthetic box room); compared with the authors' code on this CPU (27.6 s, 4.0 s, 94 ms fwd / 286 ms fwd+bwd).
"""

import argparse
import time

import numpy as np
import torch

from rnr_viz.benchmarks.common import format_table, save_results, time_median
from rnr_viz.benchmarks.mapping_speed import load_model
from rnr_viz.geometry.camera import Intrinsics
from rnr_viz.geometry.transforms import pose2d_to_cam_torch
from rnr_viz.training.common import SyntheticBatchSource

AUTHORS_MS = {"full 128x128 render": 27600.0, "full 128x128 render, bf16 MLP": 27600.0, "64x64 render": 4000.0, "200 rays forward": 94.0,
              "200 rays forward + backward (pose)": 286.0,
              "full 128x128 render, every cell observed (bound)": 27600.0}


def _sequence(source: str):
    """One 10-frame sequence: a test-split apartment trajectory (cached) or a synthetic box room."""
    rng = np.random.default_rng(0)
    if source == "scenes":
        from rnr_viz.scene.splits import split_seeds
        from rnr_viz.training.data import DEFAULT_ROOT, TrajectoryBatchSource, TrajectoryConfig, cache_split

        folders = [DEFAULT_ROOT / "test" / f"apt_{s}" for s in split_seeds("test")[:3]]
        if not all((f / "meta.json").exists() for f in folders):
            cache_split("test", TrajectoryConfig(trajectories=10), DEFAULT_ROOT, limit=3)
        return TrajectoryBatchSource(folders, 10, 24).sample(1, rng), "test-split apartment trajectory (10 frames)"
    return SyntheticBatchSource((128, 128), frames=10).sample(1, rng), "synthetic box room (10 frames)"


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(prog="python -m rnr_viz.bench render_speed")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=20)
    ap.add_argument("--compile", action="store_true",
                    help="also time the full and 64x64 renders with the torch.compile'd decoder field (same run)")
    ap.add_argument("--source", choices=["scenes", "boxroom"], default="scenes",
                    help="map built from a test-split apartment trajectory (default) or a synthetic box room")
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    model, weights = load_model()
    K = Intrinsics.from_hfov(128, 128)
    b, source = _sequence(args.source)
    with torch.no_grad():
        lat, cnt = model.build_maps(b.rgb, b.depth, b.pose, K)
    lat, cnt = lat[0], cnt[0]
    pose = b.pose[0, 5]
    T = pose2d_to_cam_torch(pose)
    idx = torch.randint(0, 128 * 128, (200,), generator=torch.Generator().manual_seed(0))
    r = model.renderer

    def full() -> None:
        with torch.no_grad():
            r.render_image(lat, cnt, T, K)

    def full_bf16() -> None:
        with torch.no_grad():
            r.render_image(lat, cnt, T, K, bf16=True)

    def half() -> None:
        with torch.no_grad():
            r.render_image(lat, cnt, T, K.scaled(64, 64))

    def rays_fwd() -> None:
        with torch.no_grad():
            r.render_pixels(lat, cnt, T, K, idx)

    def rays_fb() -> None:
        p = pose.clone().requires_grad_(True)
        out = r.render_pixels(lat, cnt, pose2d_to_cam_torch(p), K, idx)
        torch.autograd.grad(out.rgb.mean() + out.depth.mean(), [p])  # pose gradient only, as F_track does

    g = torch.Generator().manual_seed(0)
    lat_all = torch.nn.functional.normalize(torch.randn(lat.shape, generator=g), dim=0)
    cnt_all = torch.ones_like(cnt)

    def full_all() -> None:
        with torch.no_grad():
            r.render_image(lat_all, cnt_all, T, K)

    with torch.no_grad():
        _, _, op = r.render_image(lat, cnt, T, K)
    rows = []
    for name, fn in (("full 128x128 render", full), ("full 128x128 render, bf16 MLP", full_bf16), ("64x64 render", half), ("200 rays forward", rays_fwd),
                     ("200 rays forward + backward (pose)", rays_fb),
                     ("full 128x128 render, every cell observed (bound)", full_all)):
        t = time_median(fn, repeats=args.repeats if fn is not full_all else max(5, args.repeats // 4), warmup=2)
        rows.append({"stage": name, "median_ms": t["median_ms"], "min_ms": t["min_ms"], "hz": 1e3 / t["median_ms"],
                     "authors_ms": AUTHORS_MS[name], "speedup_vs_authors": AUTHORS_MS[name] / t["median_ms"]})
    compile_s = None
    if args.compile:  # the same renders with the torch.compile'd field, measured after the eager ones
        t0 = time.perf_counter()
        ok = r.compile_field()
        compile_s = time.perf_counter() - t0
        if not ok:
            raise SystemExit("--compile: torch.compile of the decoder field failed (see the warning above)")
        eager = {row["stage"]: row["median_ms"] for row in rows}
        for name, fn in (("full 128x128 render", full), ("64x64 render", half)):
            t = time_median(fn, repeats=args.repeats, warmup=2)
            rows.append({"stage": f"{name}, torch.compile field", "median_ms": t["median_ms"], "min_ms": t["min_ms"],
                         "hz": 1e3 / t["median_ms"], "authors_ms": AUTHORS_MS[name],
                         "speedup_vs_authors": AUTHORS_MS[name] / t["median_ms"],
                         "speedup_vs_eager": eager[name] / t["median_ms"]})
    table = format_table(rows, ["stage", "median_ms", "min_ms", "hz", "authors_ms", "speedup_vs_authors"])
    if compile_s is not None:
        table += f"\ntorch.compile of the field (one-time, incl. warm-up): {compile_s:.1f} s"
    table += f"\nmap: {source}, {int((cnt > 0).sum())} observed cells; weights: {weights}; {args.threads} threads"
    cfg = {"threads": args.threads, "repeats": args.repeats, "map_source": source, "weights": weights, "model": model.cfg.to_dict(),
           "observed_cells": int((cnt > 0).sum()), "mean_opacity_full_render": float(op.mean()),
           "compile": args.compile, "compile_seconds": compile_s}
    save_results("render_speed", cfg, rows, table)
    return {"rows": rows}
