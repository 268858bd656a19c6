"""Is F_track's loss minimum at the true pose? On consecutive test-split frames, the map is built from the previous
``PREV`` frames at their ground-truth poses and the next frame's tracking loss (the tracker's own loss,
``photometric_loss``, over ``PIX`` random valid pixels) is evaluated without gradients along 1-D scans through the
true pose: x, z (metres, map frame) and yaw (degrees). Reports the argmin offset of each scan (the loss's bias at
this decoder), and tracker.track() run from the true pose and from the true pose perturbed by (dx, dz, dyaw).

python benchmarks/diagnostics/track_landscape.py [WEIGHTS] [N_FRAMES]"""
import sys

import numpy as np
import torch

from rnr_viz.geometry.camera import Intrinsics
from rnr_viz.geometry.transforms import Pose2D, pose2d_to_cam_torch
from rnr_viz.model.decoder import camera_rays_map
from rnr_viz.model.rnr_map import default_weights_path, load_checkpoint
from rnr_viz.model.tracker import Tracker, TrackerConfig, photometric_loss
from rnr_viz.scene.splits import split_seeds
from rnr_viz.training.data import DEFAULT_ROOT, load_trajectories

torch.set_num_threads(1)
weights = sys.argv[1] if len(sys.argv) > 1 else str(default_weights_path())
n_frames = int(sys.argv[2]) if len(sys.argv) > 2 else 60
PREV, PIX = 8, 1000
model = load_checkpoint(weights).eval()
K = Intrinsics.from_hfov(128, 128)
rng = np.random.default_rng(0)
scenes = [load_trajectories(DEFAULT_ROOT / "test" / f"apt_{s}") for s in split_seeds("test")]
xs = np.linspace(-0.15, 0.15, 13)
yaws = np.linspace(-4, 4, 17)
rows = []
tracker = Tracker(model, TrackerConfig())
for i in range(n_frames):
    sc = scenes[i % len(scenes)]
    t = int(rng.integers(sc.pose.shape[0]))
    s = int(rng.integers(sc.pose.shape[1] - PREV - 1))
    poses_w = [Pose2D(*map(float, p)) for p in sc.pose[t, s:s + PREV + 1]]
    rel = np.stack([p.relative_to(poses_w[0]).as_array() for p in poses_w]).astype(np.float32)
    st = model.new_map()
    with torch.no_grad():
        for j in range(PREV):
            rgb = torch.from_numpy(np.asarray(sc.rgb[t, s + j], np.float32) / 255.0).permute(2, 0, 1).contiguous()
            st = model.integrate(st, rgb, torch.from_numpy(np.asarray(sc.depth[t, s + j], np.float32)),
                                 torch.from_numpy(rel[j]))
    q_rgb = np.asarray(sc.rgb[t, s + PREV])
    q_depth = np.asarray(sc.depth[t, s + PREV], np.float32)
    gt = torch.from_numpy(rel[PREV])
    d_t = torch.from_numpy(q_depth)
    pix = torch.nonzero(tracker.valid_depth(d_t)).squeeze(1)
    pix = pix[torch.randperm(pix.numel(), generator=torch.Generator().manual_seed(i))[:PIX]]
    g_rgb = torch.from_numpy(q_rgb.astype(np.float32) / 255.0).reshape(-1, 3)[pix]
    g_d = d_t.reshape(-1)[pix]
    pm = model.renderer.prepare(st.latents, st.counts)

    def loss_at(p: torch.Tensor) -> float:
        o, d = camera_rays_map(pose2d_to_cam_torch(p), K, pix)
        out = model.renderer.render_prepared(pm, o, d)
        return float(photometric_loss(out.rgb, out.depth, g_rgb, g_d, 1.0, 10.0))

    with torch.no_grad():
        lx = [loss_at(gt + torch.tensor([v, 0, 0], dtype=torch.float32)) for v in xs]
        lz = [loss_at(gt + torch.tensor([0, v, 0], dtype=torch.float32)) for v in xs]
        ly = [loss_at(gt + torch.tensor([0, 0, np.deg2rad(v)], dtype=torch.float32)) for v in yaws]
    pert = np.array([rng.normal(0, 0.05), rng.normal(0, 0.05), np.deg2rad(rng.normal(0, 2.0))], np.float32)
    err = lambda p: (float(np.hypot(*(p[:2] - rel[PREV, :2]))), float(np.rad2deg(abs(p[2] - rel[PREV, 2]))))  # noqa
    p_gt, _, _ = tracker.track(st, q_rgb, q_depth, rel[PREV])
    p_pt, _, _ = tracker.track(st, q_rgb, q_depth, rel[PREV] + pert)
    rows.append(dict(x_min=xs[int(np.argmin(lx))], z_min=xs[int(np.argmin(lz))], yaw_min=yaws[int(np.argmin(ly))],
                     from_gt=err(p_gt), start=err(rel[PREV] + pert), from_pert=err(p_pt),
                     curv_yaw=(ly[7] + ly[9] - 2 * ly[8]), l0=ly[8]))
    print(i, {k: (np.round(v, 3) if not isinstance(v, tuple) else tuple(np.round(v, 3))) for k, v in rows[-1].items()},
          flush=True)
a = lambda k: np.array([r[k] for r in rows])  # noqa
print(f"\n{len(rows)} frames, weights {weights}")
for k in ("x_min", "z_min", "yaw_min"):
    v = a(k)
    print(f"{k}: |argmin offset| median {np.median(np.abs(v)):.3f}, mean {np.mean(np.abs(v)):.3f}, "
          f"at 0: {np.mean(v == 0) * 100:.0f} %")
for k in ("from_gt", "start", "from_pert"):
    v = a(k)
    print(f"track {k}: position err median {np.median(v[:, 0]):.3f} m (mean {v[:, 0].mean():.3f}), "
          f"yaw err median {np.median(v[:, 1]):.2f} deg (mean {v[:, 1].mean():.2f})")
