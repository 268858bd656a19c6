"""Reconstruction benchmark of the RNR-Map autoencoder (paper Sec. 3, supp. A; issue 3).

On >= 100 test-split sequences (cached trajectories, 10 embedded frames drawn from a 24-step window), the map built
from the embedded frames is rendered at (a) the embedded poses and (b) novel poses: the window's frames that were not
embedded. Metrics: RGB PSNR (dB, per image, averaged) and depth mean absolute error over valid ground-truth pixels (m).
Baselines in the same run: the mean image (mean RGB and mean depth of the embedded frames) and, for novel views, the
nearest embedded frame reprojected with its depth into the novel pose (z-buffered forward warp, holes inpainted with
OpenCV's Telea method; each point splatted on 2x2 pixels, so the baseline is not penalised for holes it could trivially fill).

``python -m rnr_viz.bench reconstruction [--sequences 100] [--weights PATH] [--novel-per-seq 4]``
"""

import argparse
import time
from pathlib import Path

import cv2
import numpy as np
import torch

from rnr_viz.benchmarks.common import format_table, save_results
from rnr_viz.geometry.camera import Intrinsics, depth_to_points, project
from rnr_viz.geometry.transforms import Pose2D, invert_se3

FIG_DIR = Path(__file__).resolve().parents[2] / "benchmarks" / "figures"


def psnr(pred: np.ndarray, gt: np.ndarray) -> float:
    """PSNR (dB) of float images in [0, 1]."""
    mse = float(np.mean((pred.astype(np.float64) - gt.astype(np.float64)) ** 2))
    return 10.0 * np.log10(1.0 / max(mse, 1e-10))


def depth_mae(pred: np.ndarray, gt: np.ndarray) -> float:
    """Mean |pred - gt| over pixels with valid ground truth (gt > 0), metres."""
    valid = gt > 0
    return float(np.abs(pred - gt)[valid].mean()) if valid.any() else 0.0


def reproject(rgb: np.ndarray, depth: np.ndarray, T_map_src: np.ndarray, T_map_dst: np.ndarray,
              K: Intrinsics) -> tuple[np.ndarray, np.ndarray]:
    """Forward-warp a source RGB-D frame into a destination camera (z-buffer), holes inpainted (Telea).

    Args:
        rgb: (H, W, 3) float in [0, 1]; depth: (H, W) z-depth metres (0 invalid).
        T_map_src, T_map_dst: 4x4 OpenCV camera poses in the map frame.
    Returns:
        (rgb (H, W, 3), depth (H, W)) seen from the destination.
    """
    H, W = depth.shape
    pts = depth_to_points(K, depth).reshape(-1, 3)
    valid = depth.reshape(-1) > 0
    T = invert_se3(T_map_dst) @ T_map_src
    p = pts[valid] @ T[:3, :3].T + T[:3, 3]
    cols = rgb.reshape(-1, 3)[valid]
    front = p[:, 2] > 0.05
    p, cols = p[front], cols[front]
    uv, z = project(K, p)
    out_rgb = np.zeros((H, W, 3), np.float32)
    out_d = np.zeros((H, W), np.float32)
    hit = np.zeros((H, W), bool)

    def splat(u: np.ndarray, v: np.ndarray, z: np.ndarray, c: np.ndarray, keep: np.ndarray | None = None) -> None:
        ok = (u >= 0) & (u < W) & (v >= 0) & (v < H) if keep is None else keep
        u, v, z, c = u[ok], v[ok], z[ok], c[ok]
        order = np.argsort(-z)  # far first, so nearer points overwrite
        out_rgb[v[order], u[order]] = c[order]
        out_d[v[order], u[order]] = z[order]
        hit[v[order], u[order]] = True

    # 1) each point on the 2x2 pixels around it (nearest wins): forward motion's magnification leaves no holes that
    #    far surfaces could show through; 2) where a point falls exactly in a pixel at (about) that front depth, its
    #    own colour and depth replace the splat, so the warp stays exact away from depth edges
    u0, v0 = np.floor(uv[:, 0] - 0.5).astype(int), np.floor(uv[:, 1] - 0.5).astype(int)
    splat(np.concatenate([u0, u0 + 1, u0, u0 + 1]), np.concatenate([v0, v0, v0 + 1, v0 + 1]), np.tile(z, 4),
          np.tile(cols, (4, 1)))
    ue, ve = np.floor(uv[:, 0]).astype(int), np.floor(uv[:, 1]).astype(int)
    inside = (ue >= 0) & (ue < W) & (ve >= 0) & (ve < H)
    front = np.zeros_like(inside)
    front[inside] = z[inside] <= out_d[ve[inside], ue[inside]] * 1.1 + 1e-6
    splat(ue, ve, z, cols, front)
    holes = (~hit).astype(np.uint8)
    rgb8 = cv2.inpaint((out_rgb * 255).astype(np.uint8), holes, 3, cv2.INPAINT_TELEA)
    d_in = cv2.inpaint(out_d, holes, 3, cv2.INPAINT_TELEA) if holes.any() else out_d
    return rgb8.astype(np.float32) / 255.0, d_in


def nearest_frame(poses: np.ndarray, target: np.ndarray, metres_per_rad: float = 0.5) -> int:
    """Index of the embedded pose closest to ``target`` ((x, z) distance + ``metres_per_rad`` * |dyaw|)."""
    d = np.linalg.norm(poses[:, :2] - target[:2], axis=1)
    dyaw = np.abs((poses[:, 2] - target[2] + np.pi) % (2 * np.pi) - np.pi)
    return int(np.argmin(d + metres_per_rad * dyaw))


def _grid_row(images: list[np.ndarray]) -> np.ndarray:
    return np.concatenate([(np.clip(im, 0, 1) * 255).astype(np.uint8) for im in images], 1)


def run(sequences: int, weights: Path | None, novel_per_seq: int, seed: int, figure: bool) -> dict:
    from rnr_viz.model.rnr_map import MapState, default_weights_path, load_checkpoint
    from rnr_viz.scene.splits import split_seeds
    from rnr_viz.training.data import DEFAULT_ROOT, TrajectoryBatchSource, TrajectoryConfig, cache_split

    torch.set_num_threads(2)
    weights = Path(weights) if weights else default_weights_path()
    model = load_checkpoint(weights).eval()
    folders = [DEFAULT_ROOT / "test" / f"apt_{s}" for s in split_seeds("test")]
    if not all((f / "meta.json").exists() for f in folders):
        cache_split("test", TrajectoryConfig(trajectories=10), DEFAULT_ROOT)
    src = TrajectoryBatchSource(folders, frames=10, window=24)
    K = Intrinsics.from_hfov(128, 128)
    rng = np.random.default_rng(seed)
    rows: dict[str, list[float]] = {k: [] for k in (
        "emb_psnr", "emb_mae", "emb_mean_psnr", "emb_mean_mae", "nov_psnr", "nov_mae", "nov_mean_psnr",
        "nov_mean_mae", "nov_reproj_psnr", "nov_reproj_mae")}
    fig_rows: list[np.ndarray] = []
    render_ms: list[float] = []
    t0 = time.perf_counter()
    for i in range(sequences):
        d = src.draw(rng)
        rgb = torch.from_numpy(d.rgb).permute(0, 3, 1, 2).float() / 255.0
        depth = torch.from_numpy(d.depth)
        with torch.no_grad():
            lat, cnt = model.build_maps(rgb[None], depth[None], torch.from_numpy(d.pose)[None], K)
            state = MapState(lat[0], cnt[0])
            mean_rgb = d.rgb.astype(np.float32).mean(0) / 255.0
            mean_d = d.depth.mean(0)
            emb_ids = rng.choice(len(d.pose), 3, replace=False)
            for j in emb_ids:
                t = time.perf_counter()
                r, dep, _ = model.render(state, torch.from_numpy(d.pose[j]), K)
                render_ms.append((time.perf_counter() - t) * 1e3)
                gt, gtd = d.rgb[j].astype(np.float32) / 255.0, d.depth[j]
                rows["emb_psnr"].append(psnr(r.numpy(), gt))
                rows["emb_mae"].append(depth_mae(dep.numpy(), gtd))
                rows["emb_mean_psnr"].append(psnr(mean_rgb, gt))
                rows["emb_mean_mae"].append(depth_mae(mean_d, gtd))
            nov_ids = rng.permutation(len(d.novel_pose))[:novel_per_seq]
            for j in nov_ids:
                pose = d.novel_pose[j]
                r, dep, _ = model.render(state, torch.from_numpy(pose), K)
                gt, gtd = d.novel_rgb[j].astype(np.float32) / 255.0, d.novel_depth[j]
                k = nearest_frame(d.pose, pose)
                rp, rd = reproject(d.rgb[k].astype(np.float32) / 255.0, d.depth[k],
                                   Pose2D(*map(float, d.pose[k])).camera_matrix(), Pose2D(*map(float, pose)).camera_matrix(), K)
                rows["nov_psnr"].append(psnr(r.numpy(), gt))
                rows["nov_mae"].append(depth_mae(dep.numpy(), gtd))
                rows["nov_mean_psnr"].append(psnr(mean_rgb, gt))
                rows["nov_mean_mae"].append(depth_mae(mean_d, gtd))
                rows["nov_reproj_psnr"].append(psnr(rp, gt))
                rows["nov_reproj_mae"].append(depth_mae(rd, gtd))
                if figure and len(fig_rows) < 6 and j == nov_ids[0]:
                    e = int(emb_ids[0])
                    re, _, _ = model.render(state, torch.from_numpy(d.pose[e]), K)
                    fig_rows.append(_grid_row([d.rgb[e] / 255.0, re.numpy(), gt, r.numpy(), rp]))
        if (i + 1) % 20 == 0:
            print(f"  {i + 1}/{sequences} sequences, {time.perf_counter() - t0:.0f} s")
    if figure and fig_rows:
        FIG_DIR.mkdir(parents=True, exist_ok=True)
        grid = np.concatenate(fig_rows, 0)
        head = np.full((18, grid.shape[1], 3), 255, np.uint8)
        for c, name in enumerate(["embedded GT", "RNR-Map", "novel GT", "RNR-Map", "reprojection"]):
            cv2.putText(head, name, (c * 128 + 4, 13), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1, cv2.LINE_AA)
        cv2.imwrite(str(FIG_DIR / "reconstruction.png"), cv2.cvtColor(np.concatenate([head, grid]), cv2.COLOR_RGB2BGR))
    m = {k: float(np.mean(v)) for k, v in rows.items()}
    m.update(n_sequences=sequences, n_embedded_views=len(rows["emb_psnr"]), n_novel_views=len(rows["nov_psnr"]),
             render_ms_median=float(np.median(render_ms)), seconds=time.perf_counter() - t0, weights=str(weights))
    return m


def main(argv: list[str]) -> dict:
    ap = argparse.ArgumentParser(prog="python -m rnr_viz.bench reconstruction", description=__doc__.split("\n")[0])
    ap.add_argument("--sequences", type=int, default=100)
    ap.add_argument("--novel-per-seq", type=int, default=4)
    ap.add_argument("--weights", type=Path, default=None)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--no-figure", action="store_true")
    ap.add_argument("--out-dir", type=Path, default=None)
    a = ap.parse_args(argv)
    m = run(a.sequences, a.weights, a.novel_per_seq, a.seed, not a.no_figure)
    table_rows = [
        {"views": "embedded", "method": "RNR-Map (ours)", "PSNR dB": m["emb_psnr"], "depth MAE m": m["emb_mae"]},
        {"views": "embedded", "method": "mean image", "PSNR dB": m["emb_mean_psnr"], "depth MAE m": m["emb_mean_mae"]},
        {"views": "novel", "method": "RNR-Map (ours)", "PSNR dB": m["nov_psnr"], "depth MAE m": m["nov_mae"]},
        {"views": "novel", "method": "mean image", "PSNR dB": m["nov_mean_psnr"], "depth MAE m": m["nov_mean_mae"]},
        {"views": "novel", "method": "nearest frame reprojected", "PSNR dB": m["nov_reproj_psnr"],
         "depth MAE m": m["nov_reproj_mae"]},
    ]
    table = format_table(table_rows) + (
        f"\n{m['n_sequences']} test sequences of 10 frames, {m['n_embedded_views']} embedded and {m['n_novel_views']}"
        f" novel views; full 128x128 render median {m['render_ms_median']:.0f} ms; weights {m['weights']}")
    save_results("reconstruction", vars(a) | {"weights": m["weights"]}, {"metrics": m, "rows": table_rows}, table,
                 a.out_dir)
    return m
