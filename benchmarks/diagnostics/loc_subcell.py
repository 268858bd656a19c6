"""Sub-cell peak refinement of the F_loc heatmap (shipped loc weights, the localization benchmark's queries).

python benchmarks/diagnostics/loc_subcell.py [val|test]   # prints recall at 0.25 / 0.5 / 1 m for each peak rule
"""
import sys

import numpy as np
import torch

from rnr_viz.benchmarks._locbench import load_models
from rnr_viz.benchmarks.localization import make_cases, run_floc

torch.set_num_threads(1)


def weighted_peak(heat: np.ndarray, rc: tuple[int, int], r: int) -> np.ndarray:
    H, W = heat.shape
    r0, c0 = rc
    rows = np.arange(max(r0 - r, 0), min(r0 + r + 1, H))
    cols = np.arange(max(c0 - r, 0), min(c0 + r + 1, W))
    w = heat[np.ix_(rows, cols)]
    w = w / w.sum()
    return np.array([(w.sum(1) * rows).sum(), (w.sum(0) * cols).sum()])


def parabolic_peak(heat: np.ndarray, rc: tuple[int, int]) -> np.ndarray:
    logh = np.log(np.maximum(heat, 1e-12))
    out = np.array(rc, dtype=float)
    for axis in (0, 1):
        r, c = rc
        lo = (r - 1, c) if axis == 0 else (r, c - 1)
        hi = (r + 1, c) if axis == 0 else (r, c + 1)
        if min(lo) < 0 or hi[0] >= heat.shape[0] or hi[1] >= heat.shape[1]:
            continue
        a, b, d = logh[lo], logh[r, c], logh[hi]
        den = a - 2 * b + d
        if den < 0:
            out[axis] += float(np.clip(0.5 * (a - d) / den, -0.5, 0.5))
    return out


model, loc, _ = load_models("", "", "loc")
split = sys.argv[1] if len(sys.argv) > 1 else "test"
cases = make_cases(model, 1000, "cache/trajectories", 0, split)
errs: dict[str, list[float]] = {k: [] for k in ("argmax", "w3", "w5", "w7", "w9", "parab")}
for case in cases:
    for qi in case.q_idx:
        out = run_floc(loc, model, case, case.rgb[qi], case.depth[qi], int(qi))
        true = np.asarray(out["true_rc"], dtype=float)
        rc = tuple(int(v) for v in out["pred_rc"])
        cands = {"argmax": np.array(rc, dtype=float), "w3": weighted_peak(out["heat"], rc, 1),
                 "w5": weighted_peak(out["heat"], rc, 2), "w7": weighted_peak(out["heat"], rc, 3),
                 "w9": weighted_peak(out["heat"], rc, 4), "parab": parabolic_peak(out["heat"], rc)}
        for k, p in cands.items():
            errs[k].append(float(np.hypot(*(p - true))) * 0.25)
for k, e in errs.items():
    e = np.array(e)
    print(f"{split} {k:7s} r@0.25 {np.mean(e < .25):.3f} r@0.5 {np.mean(e < .5):.3f} r@1 {np.mean(e < 1):.3f} "
          f"median {np.median(e):.3f} m n {len(e)}", flush=True)
