"""How much PSNR can a map of 0.25 m cells hold? An oracle renders each pixel of an embedded view with the mean
ground-truth colour of the pixels (of all 10 embedded frames) registered into the same cell and the same height band
(bands: floor < 0.05 m, 0.05-0.6, 0.6-1.2, 1.2-1.8, > 1.8 m; with 1 band: the whole 2.5-D column). Compared with
the decoder's render of the same views (full 128 x 128, like the reconstruction benchmark). Test-split sequences.

python benchmarks/diagnostics/cell_colour_ceiling.py [WEIGHTS] [N_SEQUENCES]"""
import sys

import numpy as np
import torch
import torch.nn.functional as F

from rnr_viz.benchmarks.reconstruction import psnr
from rnr_viz.geometry.camera import Intrinsics
from rnr_viz.geometry.transforms import pose2d_to_cam_torch
from rnr_viz.model.encoder import pixel_height
from rnr_viz.model.registration import project_to_cells
from rnr_viz.model.rnr_map import MapState, default_weights_path, load_checkpoint
from rnr_viz.scene.splits import split_seeds
from rnr_viz.training.data import DEFAULT_ROOT, TrajectoryBatchSource

torch.set_num_threads(1)
weights = sys.argv[1] if len(sys.argv) > 1 else str(default_weights_path())
n_seq = int(sys.argv[2]) if len(sys.argv) > 2 else 12
model = load_checkpoint(weights).eval()
src = TrajectoryBatchSource([DEFAULT_ROOT / "test" / f"apt_{s}" for s in split_seeds("test")], frames=10, window=24)
K = Intrinsics.from_hfov(128, 128)
CELLS, S = 128, 0.25
band_sets = {"1 band": [0.0], "2 bands": [0.0, 0.05], "5 bands": [0.0, 0.05, 0.6, 1.2, 1.8]}
rng = np.random.default_rng(0)
res = {k: [] for k in [*band_sets, "decoder"]}
for i in range(n_seq):
    d = src.draw(rng)
    rgb = torch.from_numpy(d.rgb).permute(0, 3, 1, 2).float() / 255.0  # (N,3,H,W)
    dep = torch.from_numpy(d.depth)
    pose = torch.from_numpy(d.pose)
    flat, valid = project_to_cells(dep, K, pose2d_to_cam_torch(pose), CELLS, S, 10.0,
                                   torch.zeros(len(pose), dtype=torch.long))  # (N*H*W,), one map
    h = pixel_height(dep, 90.0, 1.25).reshape(-1)
    cols = rgb.permute(0, 2, 3, 1).reshape(-1, 3)
    for name, edges in band_sets.items():
        band = torch.bucketize(h, torch.tensor(edges[1:])) if len(edges) > 1 else torch.zeros_like(flat)
        key = flat * len(edges) + band
        nkey = CELLS * CELLS * len(edges)
        sums = torch.zeros(nkey, 3).index_add_(0, key[valid], cols[valid])
        cnt = torch.zeros(nkey).index_add_(0, key[valid], torch.ones(int(valid.sum())))
        mean = sums / cnt.clamp(min=1).unsqueeze(1)
        pred = torch.where(valid.unsqueeze(1), mean[key], torch.full_like(cols, 0.5)).reshape(10, 128, 128, 3)
        for j in (0, 5):
            res[name].append(psnr(pred[j].numpy(), d.rgb[j].astype(np.float32) / 255.0))
    with torch.no_grad():
        lat, cnt_ = model.build_maps(rgb[None], dep[None], pose[None], K)
        for j in (0, 5):
            r, _, _ = model.render(MapState(lat[0], cnt_[0]), pose[j], K)
            res["decoder"].append(psnr(r.numpy(), d.rgb[j].astype(np.float32) / 255.0))
print(f"{n_seq} test sequences x 2 embedded views, weights {weights}")
for k, v in res.items():
    print(f"{k:10s} PSNR {np.mean(v):.2f} dB (median {np.median(v):.2f})")
