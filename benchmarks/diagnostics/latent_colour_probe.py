"""Do the RNR-Map latents hold the colours the decoder renders desaturated? Per observed cell of 40 val-split maps
(10 frames each): the cell's latent against (a) the mean colour of all pixels registered into it, (b) on cells that
hold both, the mean colour of its wall pixels (> 0.3 m above the floor) and of its floor pixels (< 0.05 m) (the same
F_reg on the 2x2-pooled RGB). Linear and MLP probes fit on 30 maps, R^2 on the other 10.

python benchmarks/diagnostics/latent_colour_probe.py WEIGHTS"""
import sys

import numpy as np
import torch
import torch.nn.functional as F

from rnr_viz.geometry.camera import Intrinsics
from rnr_viz.model.encoder import pixel_height
from rnr_viz.model.rnr_map import load_checkpoint
from rnr_viz.scene.splits import split_seeds
from rnr_viz.training.data import DEFAULT_ROOT, TrajectoryBatchSource

torch.set_num_threads(1)
model = load_checkpoint(sys.argv[1]).eval()
src = TrajectoryBatchSource([DEFAULT_ROOT / "val" / f"apt_{s}" for s in split_seeds("val")], frames=10, window=24)
K = Intrinsics.from_hfov(128, 128)
rng = np.random.default_rng(0)
rows = {"all": ([], [], []), "wall": ([], [], []), "floor": ([], [], [])}
for i in range(40):
    d = src.draw(rng)
    rgb = torch.from_numpy(d.rgb).permute(0, 3, 1, 2).float() / 255.0
    dep = torch.from_numpy(d.depth)
    pose = torch.from_numpy(d.pose)
    h = pixel_height(dep, 90.0, 1.25)
    ids = torch.zeros(10, dtype=torch.long)
    with torch.no_grad():
        lat, cnt = model.build_maps(rgb[None], dep[None], pose[None], K)
        col = F.avg_pool2d(rgb, 2)
        ca, na = model.register(col, dep, pose, K, ids, 1)
        cw, nw = model.register(col, torch.where(h > 0.3, dep, torch.zeros_like(dep)), pose, K, ids, 1)
        cf, nf = model.register(col, torch.where(h < 0.05, dep, torch.zeros_like(dep)), pose, K, ids, 1)
    both = (nw[0] > 0) & (nf[0] > 0)
    for name, target, mask in (("all", ca, cnt[0] > 0), ("wall", cw, both), ("floor", cf, both)):
        X, Y, G = rows[name]
        X.append(lat[0][:, mask].T.numpy()), Y.append(target[0][:, mask].T.numpy()), G.append(np.full(int(mask.sum()), i))


def r2(p: np.ndarray, y: np.ndarray) -> np.ndarray:
    return 1 - ((p - y) ** 2).sum(0) / ((y - y.mean(0)) ** 2).sum(0)


for name, (X, Y, G) in rows.items():
    X, Y, G = map(np.concatenate, (X, Y, G))
    tr, te = G < 30, G >= 30
    A = np.concatenate([X, np.ones((len(X), 1))], 1)
    coef, *_ = np.linalg.lstsq(A[tr], Y[tr], rcond=None)
    lin = r2(A[te] @ coef, Y[te])
    torch.manual_seed(0)
    net = torch.nn.Sequential(torch.nn.Linear(32, 128), torch.nn.ReLU(), torch.nn.Linear(128, 128), torch.nn.ReLU(),
                              torch.nn.Linear(128, 3))
    opt = torch.optim.Adam(net.parameters(), 1e-3)
    Xt, Yt = torch.from_numpy(X[tr]).float(), torch.from_numpy(Y[tr]).float()
    for _ in range(3000):
        idx = torch.randint(0, len(Xt), (512,))
        loss = ((net(Xt[idx]) - Yt[idx]) ** 2).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
    with torch.no_grad():
        p = net(torch.from_numpy(X[te]).float()).numpy()
    print(f"{sys.argv[1]} {name:5s} colour, {len(X)} cells: linear R^2 {lin.round(3)}, MLP R^2 {r2(p, Y[te]).round(3)}, "
          f"MLP rmse {np.sqrt(((p - Y[te]) ** 2).mean()):.4f}")
