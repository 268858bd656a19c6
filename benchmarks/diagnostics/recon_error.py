"""Where the reconstruction error is: PSNR as rendered, after a per-image affine colour fit, of blurred ground truth,
low-pass render vs low-pass ground truth, opacity on valid pixels (12 test sequences x 2 embedded views, shipped
weights). python benchmarks/diagnostics/recon_error.py"""
import numpy as np, torch, cv2
from rnr_viz.benchmarks.reconstruction import psnr
from rnr_viz.geometry.camera import Intrinsics
from rnr_viz.model.rnr_map import MapState, default_weights_path, load_checkpoint
from rnr_viz.scene.splits import split_seeds
from rnr_viz.training.data import DEFAULT_ROOT, TrajectoryBatchSource
torch.set_num_threads(1)
model = load_checkpoint(default_weights_path()).eval()
folders = [DEFAULT_ROOT / "test" / f"apt_{s}" for s in split_seeds("test")]
src = TrajectoryBatchSource(folders, frames=10, window=24)
K = Intrinsics.from_hfov(128, 128)
rng = np.random.default_rng(0)
res = {k: [] for k in ("model", "affine", "blur2", "blur4", "model_vs_blur4", "opac_valid", "grey_frac", "model_lowpass")}
for i in range(12):
    d = src.draw(rng)
    rgb = torch.from_numpy(d.rgb).permute(0, 3, 1, 2).float() / 255.0
    with torch.no_grad():
        lat, cnt = model.build_maps(rgb[None], torch.from_numpy(d.depth)[None], torch.from_numpy(d.pose)[None], K)
        st = MapState(lat[0], cnt[0])
        for j in (0, 5):
            r, dep, op = model.render(st, torch.from_numpy(d.pose[j]), K)
            r = r.numpy(); gt = d.rgb[j].astype(np.float32) / 255.0
            res["model"].append(psnr(r, gt))
            X = np.concatenate([r.reshape(-1, 3), np.ones((128 * 128, 1))], 1)
            coef, *_ = np.linalg.lstsq(X, gt.reshape(-1, 3), rcond=None)
            res["affine"].append(psnr(np.clip(X @ coef, 0, 1).reshape(gt.shape), gt))
            b2 = cv2.GaussianBlur(gt, (0, 0), 2); b4 = cv2.GaussianBlur(gt, (0, 0), 4)
            res["blur2"].append(psnr(b2, gt)); res["blur4"].append(psnr(b4, gt))
            res["model_vs_blur4"].append(psnr(r, b4))
            res["model_lowpass"].append(psnr(cv2.GaussianBlur(r, (0, 0), 4), b4))
            v = d.depth[j] > 0
            res["opac_valid"].append(float(op.numpy()[v].mean()))
            res["grey_frac"].append(float((op.numpy()[v] < 0.5).mean()))
for k, v in res.items():
    print(f"{k:16s} {np.mean(v):.3f}")
