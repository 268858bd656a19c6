"""Paired comparison of two tracking runs over the same trajectories, from their ``--parts-dir`` parts
(``runs/tracking_parts/<key>/traj_*.npz``: gt / raw / est poses per step, the scene, ms per step).

Prints the mean per-trajectory ATE of odometry and both runs, how many trajectories B tracks better than A, the
paired mean difference with a bootstrap 95 % interval (seeded), per-trajectory ratio statistics and a per-scene
table. Only trajectories present in both runs count.

python benchmarks/diagnostics/track_paired.py PARTS_DIR KEY_A KEY_B"""
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np

from rnr_viz.benchmarks._locbench import ate
from rnr_viz.benchmarks.tracking import load_part

parts, key_a, key_b = Path(sys.argv[1]), sys.argv[2], sys.argv[3]
rows, per_scene = [], defaultdict(list)
for f in sorted((parts / key_b).glob("traj_*.npz")):
    i = int(f.stem[5:])
    a, b = load_part(parts, key_a, i), load_part(parts, key_b, i)
    if a is None or b is None:
        continue
    row = (ate(a["raw"], a["gt"])["ate_m"], ate(a["est"], a["gt"])["ate_m"], ate(b["est"], b["gt"])["ate_m"])
    rows.append(row)
    per_scene[int(b["scene"])].append(row)
r = np.array(rows)  # (n, 3): raw, A, B
n = len(r)
print(f"{n} paired trajectories; mean ATE raw {r[:, 0].mean():.3f}  A {r[:, 1].mean():.3f}  B {r[:, 2].mean():.3f} m;"
      f" B lower on {(r[:, 2] < r[:, 1]).sum()}")
for name, col in (("A", 1), ("B", 2)):
    ratio = r[:, col] / r[:, 0]
    print(f"per-trajectory ratio {name}: median {np.median(ratio):.2f}, range {ratio.min():.2f}-{ratio.max():.2f},"
          f" worse than odometry {(ratio > 1).sum()}")
diff = r[:, 2] - r[:, 1]
rng = np.random.default_rng(0)
boot = [diff[rng.integers(0, n, n)].mean() for _ in range(5000)]
lo, hi = np.percentile(boot, [2.5, 97.5])
print(f"paired mean difference B - A {diff.mean():+.3f} m, bootstrap 95 % interval [{lo:+.3f}, {hi:+.3f}]")
for scene, v in sorted(per_scene.items()):
    v = np.array(v)
    print(f"scene {scene} n={len(v)} raw {v[:, 0].mean():.3f}  A {v[:, 1].mean():.3f} ({v[:, 1].mean() / v[:, 0].mean():.2f})"
          f"  B {v[:, 2].mean():.3f} ({v[:, 2].mean() / v[:, 0].mean():.2f})")
