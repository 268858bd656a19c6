"""Benchmark of the RNR-Map mapping step F_map (encoder theta_enc + registration F_reg + fusion), one 128x128 frame.

``python -m rnr_viz.bench mapping_speed [--threads 2] [--repeats 30]``; compared with the authors' code on this CPU
(74 ms, notes/reference-implementation.md) and the paper's GPU figure (10.9 ms, 92 Hz).
"""

import argparse
from pathlib import Path

import numpy as np
import torch

from rnr_viz.benchmarks.common import format_table, save_results, time_median
from rnr_viz.geometry.camera import Intrinsics
from rnr_viz.geometry.transforms import pose2d_to_cam_torch
from rnr_viz.model.registration import depth_to_feature_res, fuse, fuse_frame
from rnr_viz.model.rnr_map import RNRMap, default_weights_path, load_checkpoint
from rnr_viz.training.common import SyntheticBatchSource

AUTHORS_MS = 74.0
PAPER_GPU_MS = 10.9


def load_model() -> tuple[RNRMap, str]:
    """Shipped weights when present, else a seeded random init (speed does not depend on the weights)."""
    p = default_weights_path()
    if p.is_file():
        return load_checkpoint(p), str(p)
    torch.manual_seed(0)
    return RNRMap().eval(), "random init (no shipped weights)"


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(prog="python -m rnr_viz.bench mapping_speed")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=30)
    ap.add_argument("--results-dir", default=None, help="where the JSON goes (default benchmarks/results)")
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    model, weights = load_model()
    b = SyntheticBatchSource((128, 128), frames=2).sample(1, np.random.default_rng(0))
    rgb, depth, pose = b.rgb[0, 1:2], b.depth[0, 1:2], b.pose[0, 1:2]
    K = Intrinsics.from_hfov(128, 128)
    state = model.new_map()
    with torch.no_grad():
        feat = model.encode(rgb, depth)

        def enc() -> None:
            model.encode(rgb, depth)

        def reg() -> None:  # dense: a local map over all cells, fused over the whole map
            lm, lc = model.register(feat, depth, pose, K)
            fuse(state.latents, state.counts, lm[0], lc[0])

        h, w = feat.shape[-2:]
        d_feat, K_feat, T = depth_to_feature_res(depth, h, w)[0], K.scaled(h, w), pose2d_to_cam_torch(pose)[0]

        def reg_sparse() -> None:  # what RNRMap.integrate runs: only the frame's cells
            fuse_frame(state.latents, state.counts, feat[0], d_feat, K_feat, T)

        def step() -> None:
            model.integrate(state, rgb[0], depth[0], pose[0], K)

        def enc_bf16() -> None:
            model.encode(rgb, depth, bf16=True)

        def step_bf16() -> None:
            model.integrate(state, rgb[0], depth[0], pose[0], K, bf16=True)

        rows = []
        for name, fn in (("encoder", enc), ("registration + fusion, dense (whole map)", reg),
                         ("registration + fusion, frame cells only (used)", reg_sparse),
                         ("mapping step (encode + register)", step), ("encoder, bf16 autocast (opt-in)", enc_bf16),
                         ("mapping step, bf16 encoder (opt-in)", step_bf16)):
            t = time_median(fn, repeats=args.repeats, warmup=5)
            rows.append({"stage": name, "median_ms": t["median_ms"], "min_ms": t["min_ms"],
                         "hz": 1e3 / t["median_ms"]})
    for full in (r for r in rows if r["stage"].startswith("mapping step")):
        full["vs_authors_cpu"] = AUTHORS_MS / full["median_ms"]
        full["vs_paper_gpu"] = PAPER_GPU_MS / full["median_ms"]
    with torch.no_grad():  # what the opt-in bf16 encoder changes: per-pixel cosine to the float32 features
        f32, f16 = model.encode(rgb, depth), model.encode(rgb, depth, bf16=True)
    cos = (f32 * f16).sum(1)  # both unit norm
    bf16_diff = {"min_cosine": float(cos.min()), "mean_cosine": float(cos.mean()),
                 "max_abs_diff": float((f32 - f16).abs().max())}
    table = format_table(rows, ["stage", "median_ms", "min_ms", "hz", "vs_authors_cpu", "vs_paper_gpu"])
    table += (f"\nbf16 encoder vs float32 (this frame): per-pixel cosine mean {bf16_diff['mean_cosine']:.5f}, "
              f"min {bf16_diff['min_cosine']:.5f}; max |diff| {bf16_diff['max_abs_diff']:.4f}")
    save_results("mapping_speed", {"threads": args.threads, "repeats": args.repeats, "weights": weights,
                                   "model": model.cfg.to_dict(), "authors_ms": AUTHORS_MS,
                                   "bf16_vs_float32": bf16_diff}, rows, table,
                 Path(args.results_dir) if args.results_dir else None)
    return {"rows": rows, "bf16_vs_float32": bf16_diff}
