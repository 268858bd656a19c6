"""Can F_dec represent one map's views at all? A decoder is fitted to ONE test sequence's 10 embedded frames for
STEPS Adam steps (the training loss on random rays of those frames); PSNR / depth MAE of embedded and novel views
(the window's frames that were not embedded: full 128 x 128 renders) before and after, with the reprojection of the
nearest embedded frame into the novel poses (the reconstruction benchmark's baseline) on the same views.

Modes (what is optimised):
  dec    the shipped decoder only, on the frozen encoder's latents (lr 1e-3)
  latonly  the map's latent table only, the shipped decoder frozen (inverse rendering of the map: the map stays a
         128 x 128 x 32 grid that the shipped decoder renders)
  lat    the shipped decoder and the map's latent table itself (an auto-decoder fit of this one map): whether the
         encoder's latents or the decoder's form is what caps the renders

python benchmarks/diagnostics/overfit_one_map.py [--steps N] [--seed S] [--mode dec|latonly|lat] [--rays R]
    [--lr LR] [--lat-lr LR] [--eval-every N] [--threads T]"""
import argparse
import time

import numpy as np
import torch

from rnr_viz.benchmarks.reconstruction import depth_mae, nearest_frame, psnr, reproject
from rnr_viz.geometry.camera import Intrinsics
from rnr_viz.geometry.transforms import Pose2D, pose2d_to_cam_torch
from rnr_viz.model.rnr_map import default_weights_path, load_checkpoint
from rnr_viz.scene.splits import split_seeds
from rnr_viz.training.data import DEFAULT_ROOT, Batch, TrajectoryBatchSource
from rnr_viz.training.losses import reconstruction_loss
from rnr_viz.training.train_autoencoder import sample_rays

ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
ap.add_argument("--steps", type=int, default=300)
ap.add_argument("--seed", type=int, default=0, help="which test sequence (the draw's seed)")
ap.add_argument("--mode", choices=("dec", "latonly", "lat"), default="dec")
ap.add_argument("--rays", type=int, default=4096, help="rays per step")
ap.add_argument("--lr", type=float, default=1e-3, help="decoder learning rate")
ap.add_argument("--lat-lr", type=float, default=1e-2, help="latent table learning rate (latonly, lat)")
ap.add_argument("--eval-every", type=int, default=100)
ap.add_argument("--threads", type=int, default=1)
ap.add_argument("--novel", type=int, default=6, help="novel views evaluated")
a = ap.parse_args()
if a.steps < 0 or a.rays < 1 or a.eval_every < 1 or a.novel < 1:
    ap.error("--steps >= 0, --rays, --eval-every and --novel >= 1")

torch.set_num_threads(a.threads)
torch.manual_seed(a.seed)
model = load_checkpoint(default_weights_path())
src = TrajectoryBatchSource([DEFAULT_ROOT / "test" / f"apt_{s}" for s in split_seeds("test")], frames=10, window=24)
d = src.draw(np.random.default_rng(a.seed))
K = Intrinsics.from_hfov(128, 128)
rgb = torch.from_numpy(d.rgb).permute(0, 3, 1, 2).float() / 255.0
batch = Batch(rgb[None].contiguous(), torch.from_numpy(d.depth)[None], torch.from_numpy(d.pose)[None])
with torch.no_grad():
    lat, cnt = model.build_maps(batch.rgb, batch.depth, batch.pose, K)
latents, counts = lat[0].clone(), cnt[0]
renderer = model.renderer
params = [{"params": renderer.parameters(), "lr": a.lr}] if a.mode != "latonly" else []
renderer.requires_grad_(a.mode != "latonly")
if a.mode in ("latonly", "lat"):
    latents.requires_grad_(True)
    params.append({"params": [latents], "lr": a.lat_lr})
opt = torch.optim.Adam(params)
emb_ids = list(range(0, 10, 3))
nov_ids = list(np.random.default_rng(a.seed).permutation(len(d.novel_pose))[:a.novel])


def render(pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    with torch.no_grad():
        r, dep, _ = renderer.render_image(latents.detach(), counts, pose2d_to_cam_torch(torch.from_numpy(pose)), K)
    return r.numpy(), dep.numpy()


def evaluate() -> dict[str, float]:
    emb = [render(d.pose[j]) for j in emb_ids]
    nov = [render(d.novel_pose[j]) for j in nov_ids]
    return {
        "emb_psnr": float(np.mean([psnr(r, d.rgb[j] / 255.0) for (r, _), j in zip(emb, emb_ids)])),
        "emb_mae": float(np.mean([depth_mae(x, d.depth[j]) for (_, x), j in zip(emb, emb_ids)])),
        "nov_psnr": float(np.mean([psnr(r, d.novel_rgb[j] / 255.0) for (r, _), j in zip(nov, nov_ids)])),
        "nov_mae": float(np.mean([depth_mae(x, d.novel_depth[j]) for (_, x), j in zip(nov, nov_ids)])),
    }


rp_psnr, rp_mae = [], []
for j in nov_ids:
    k = nearest_frame(d.pose, d.novel_pose[j])
    rp, rd = reproject(d.rgb[k].astype(np.float32) / 255.0, d.depth[k], Pose2D(*map(float, d.pose[k])).camera_matrix(),
                       Pose2D(*map(float, d.novel_pose[j])).camera_matrix(), K)
    rp_psnr.append(psnr(rp, d.novel_rgb[j] / 255.0))
    rp_mae.append(depth_mae(rd, d.novel_depth[j]))
print(f"mode {a.mode}, sequence seed {a.seed}, {int((counts > 0).sum())} observed cells; novel views' reprojection "
      f"baseline: PSNR {np.mean(rp_psnr):.2f} dB, depth MAE {np.mean(rp_mae):.3f} m", flush=True)
m = evaluate()
print(f"step 0: embedded {m['emb_psnr']:.2f} dB / {m['emb_mae']:.3f} m, novel {m['nov_psnr']:.2f} dB / "
      f"{m['nov_mae']:.3f} m", flush=True)
g = torch.Generator().manual_seed(a.seed)
t0 = time.perf_counter()
for step in range(1, a.steps + 1):
    o, dirs, gt_rgb, gt_depth = sample_rays(batch, 0, a.rays, K, g)
    out = renderer.render_rays(latents, counts, o, dirs, generator=g)
    loss, parts = reconstruction_loss(out.rgb, out.depth, gt_rgb, gt_depth, 1.0, 0.2)
    opt.zero_grad()
    loss.backward()
    opt.step()
    if step % a.eval_every == 0 or step == a.steps:
        m = evaluate()
        print(f"step {step} ({time.perf_counter() - t0:.0f} s): loss {parts['loss']:.4f}, embedded "
              f"{m['emb_psnr']:.2f} dB / {m['emb_mae']:.3f} m, novel {m['nov_psnr']:.2f} dB / {m['nov_mae']:.3f} m",
              flush=True)
