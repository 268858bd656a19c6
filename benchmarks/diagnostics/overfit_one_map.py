"""Can F_dec represent one map's views at all? The shipped decoder (frozen shipped encoder) is fitted to ONE test
sequence's 10 embedded frames for STEPS Adam steps (lr 1e-3, 4,096 random rays a step, the training loss); PSNR of
the embedded views (full renders) before and after. A high PSNR after fitting says the 19 dB plateau is the decoder
generalising from latents to colours across scenes, not what one map's latents can encode.

python benchmarks/diagnostics/overfit_one_map.py [STEPS] [SEQ_SEED]"""
import sys

import numpy as np
import torch

from rnr_viz.benchmarks.reconstruction import psnr
from rnr_viz.geometry.camera import Intrinsics
from rnr_viz.model.rnr_map import MapState, default_weights_path, load_checkpoint
from rnr_viz.scene.splits import split_seeds
from rnr_viz.training.data import DEFAULT_ROOT, Batch, TrajectoryBatchSource
from rnr_viz.training.losses import reconstruction_loss
from rnr_viz.training.train_autoencoder import sample_rays

torch.set_num_threads(1)
steps = int(sys.argv[1]) if len(sys.argv) > 1 else 300
seed = int(sys.argv[2]) if len(sys.argv) > 2 else 0
model = load_checkpoint(default_weights_path())
src = TrajectoryBatchSource([DEFAULT_ROOT / "test" / f"apt_{s}" for s in split_seeds("test")], frames=10, window=24)
d = src.draw(np.random.default_rng(seed))
K = Intrinsics.from_hfov(128, 128)
rgb = torch.from_numpy(d.rgb).permute(0, 3, 1, 2).float() / 255.0
batch = Batch(rgb[None].contiguous(), torch.from_numpy(d.depth)[None], torch.from_numpy(d.pose)[None])
with torch.no_grad():
    lat, cnt = model.build_maps(batch.rgb, batch.depth, batch.pose, K)


def view_psnr() -> float:
    with torch.no_grad():
        return float(np.mean([psnr(model.render(MapState(lat[0], cnt[0]), batch.pose[0, j], K)[0].numpy(),
                                   d.rgb[j].astype(np.float32) / 255.0) for j in range(0, 10, 3)]))


print(f"before: embedded-view PSNR {view_psnr():.2f} dB", flush=True)
opt = torch.optim.Adam(model.renderer.parameters(), lr=1e-3)
g = torch.Generator().manual_seed(0)
for step in range(1, steps + 1):
    o, dirs, gt_rgb, gt_depth = sample_rays(batch, 0, 4096, K, g)
    out = model.renderer.render_rays(lat[0], cnt[0], o, dirs, generator=g)
    loss, parts = reconstruction_loss(out.rgb, out.depth, gt_rgb, gt_depth, 1.0, 0.2)
    opt.zero_grad()
    loss.backward()
    opt.step()
    if step % 100 == 0 or step == steps:
        print(f"step {step}: loss {parts['loss']:.4f}, embedded-view PSNR {view_psnr():.2f} dB", flush=True)
