"""Full-render time of two autoencoder checkpoints side by side in one process (interleaved, 8 renders each, 2
threads, a 10-frame test-split map), and the decoder's prepare step (the latent context's convolutions).

python benchmarks/diagnostics/render_ab.py OLD.pt NEW.pt"""
import sys
import time, numpy as np, torch
from rnr_viz.geometry.camera import Intrinsics
from rnr_viz.geometry.transforms import pose2d_to_cam_torch
from rnr_viz.model.rnr_map import MapState, load_checkpoint
from rnr_viz.scene.splits import split_seeds
from rnr_viz.training.data import DEFAULT_ROOT, TrajectoryBatchSource
torch.set_num_threads(2)
src = TrajectoryBatchSource([DEFAULT_ROOT / "test" / f"apt_{s}" for s in split_seeds("test")[:3]], frames=10, window=24)
d = src.draw(np.random.default_rng(0))
K = Intrinsics.from_hfov(128, 128)
models = {"old": load_checkpoint(sys.argv[1]), "new": load_checkpoint(sys.argv[2])}
rgb = torch.from_numpy(d.rgb).permute(0, 3, 1, 2).float()[None] / 255
res = {k: [] for k in models}; prep = {k: [] for k in models}
with torch.no_grad():
    maps = {k: m.build_maps(rgb, torch.from_numpy(d.depth)[None], torch.from_numpy(d.pose)[None], K) for k, m in models.items()}
    for rep in range(8):
        for k, m in models.items():
            lat, cnt = maps[k]
            t0 = time.perf_counter(); m.renderer.prepare(lat[0], cnt[0]); prep[k].append(time.perf_counter() - t0)
            t0 = time.perf_counter(); m.render(MapState(lat[0], cnt[0]), torch.from_numpy(d.pose[3]), K); res[k].append(time.perf_counter() - t0)
for k in models: print(k, "full render median ms", round(np.median(res[k]) * 1e3, 1), "prepare ms", round(np.median(prep[k]) * 1e3, 2))
