"""Direct planar alignment vs SIFT + PnP on the last-mile benchmark's pairs, and on negatives (current camera >= 2.5 m
from the goal) - python benchmarks/diagnostics/direct_align_check.py [pairs_per_scene] [key=value ...]"""
import sys
import time
from dataclasses import replace

import cv2
import numpy as np

from rnr_viz.benchmarks.last_mile import LastMileBenchConfig, _pairs
from rnr_viz.geometry.camera import Intrinsics
from rnr_viz.geometry.transforms import Pose2D
from rnr_viz.navigation.direct_align import DirectAlignConfig, DirectAligner
from rnr_viz.navigation.last_mile import GoalMatcher, goal_in_map

n = int(sys.argv[1]) if len(sys.argv) > 1 else 40
cfg = DirectAlignConfig()
for kv in sys.argv[2:]:
    k, v = kv.split("=")
    cfg = replace(cfg, **{k: type(getattr(cfg, k))(float(v)) if not isinstance(getattr(cfg, k), tuple) else eval(v)})
pairs = _pairs(LastMileBenchConfig(pairs_per_scene=n))
K = Intrinsics.from_hfov(128, 128)
gray = lambda rgb: cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2GRAY).astype(np.float32)  # noqa: E731
rng = np.random.default_rng(1)
# negatives: each goal against the current view of a pair whose camera is >= 2.5 m away (same scene block)
neg = []
for i, (g_rgb, g_d, _, _, _, g) in enumerate(pairs):
    blk = (i // n) * n
    far = [j for j in range(blk, blk + n) if np.linalg.norm(pairs[j][4].xz - g.xz) >= 2.5]
    j = int(rng.choice(far))
    neg.append((g_rgb, g_d, pairs[j][2], pairs[j][3], pairs[j][4], g))
rows = []
for name, data in (("pairs", pairs), ("negatives", neg)):
    sift_err, dpa_err, dpa_costs, ms = [], [], [], []
    for g_rgb, g_d, c_rgb, c_d, c, g in data:
        r = GoalMatcher(g_rgb, K, goal_depth=g_d).estimate(c_rgb, c_d)
        sift_err.append(np.linalg.norm(goal_in_map(r, c) - g.xz) if r.ok else np.nan)
        al = DirectAligner(gray(g_rgb), g_d, K, cfg)
        t0 = time.perf_counter()
        a = al.estimate(gray(c_rgb), c_d)
        ms.append((time.perf_counter() - t0) * 1e3)
        e = float(np.linalg.norm(goal_in_map(a, c) - g.xz)) if a.goal_cam is not None else np.nan
        dpa_costs.append((a.cost, a.visible, a.margin, e, a.ok, a.coarse_cost, a.ncc))
        dpa_err.append(e if a.ok else np.nan)
    se, de = np.array(sift_err), np.array(dpa_err)
    both = ~np.isnan(se) | ~np.isnan(de)
    comb = np.where(np.isnan(se), de, se)
    print(f"{name}: n {len(data)} | SIFT ok {np.sum(~np.isnan(se))} good {np.sum(se < .5)} | direct ok "
          f"{np.sum(~np.isnan(de))} good {np.sum(de < .5)} | SIFT else direct: ok {np.sum(~np.isnan(comb))} good "
          f"{np.sum(comb < .5)} | direct ms median {np.median(ms):.0f}", flush=True)
    dc = np.array(dpa_costs)
    np.save(f"/tmp/dpa/{name}.npy", dc)
