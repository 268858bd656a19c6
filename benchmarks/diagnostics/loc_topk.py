"""How often the F_loc heatmap's true place is among its top-k peaks (an upper bound for re-ranking its peaks).

python benchmarks/diagnostics/loc_topk.py [val|test] [NMS_CELLS]

For each query of the localization benchmark (shipped loc weights, sub-cell position at each peak), the heatmap's
local maxima are taken in order of probability with non-maximum suppression of ``NMS_CELLS`` (default 4 = 1 m);
prints the recall at 0.25 / 0.5 / 1 m of the first peak and of the best of the first k (an oracle picking among
them), and how much heatmap mass the first peak's window holds for hits and misses."""
import sys

import numpy as np
import torch

from rnr_viz.benchmarks._locbench import load_models
from rnr_viz.benchmarks.localization import make_cases, run_floc
from rnr_viz.model.localizer import PEAK_RADIUS, subcell_peak
from rnr_viz.model.verify import heatmap_peaks

torch.set_num_threads(1)


def main() -> None:
    split = sys.argv[1] if len(sys.argv) > 1 else "val"
    nms = int(sys.argv[2]) if len(sys.argv) > 2 else 4
    model, loc, _ = load_models("", "", "loc")
    cases = make_cases(model, 1000, "cache/trajectories", 0, split)
    ks = (1, 2, 3, 5, 8)
    errs = {k: [] for k in ks}
    mass_hit, mass_miss = [], []
    for case in cases:
        for qi in case.q_idx:
            out = run_floc(loc, model, case, case.rgb[qi], case.depth[qi], int(qi))
            heat, true = out["heat"], np.asarray(out["true_rc"], dtype=float)
            ps = heatmap_peaks(heat, max(ks), nms)
            e = []
            for r, c in ps:
                rc = subcell_peak(torch.from_numpy(heat)[None], torch.tensor([r]), torch.tensor([c]), PEAK_RADIUS)
                e.append(float(np.hypot(*(rc[0].numpy() - true))) * 0.25)
            for k in ks:
                errs[k].append(min(e[:k]))
            r, c = ps[0]
            m = float(heat[max(r - nms, 0): r + nms + 1, max(c - nms, 0): c + nms + 1].sum())
            (mass_hit if e[0] < 1.0 else mass_miss).append(m)
    for k in ks:
        a = np.array(errs[k])
        print(f"{split} best of top-{k}: r@0.25 {np.mean(a < .25):.3f} r@0.5 {np.mean(a < .5):.3f} "
              f"r@1 {np.mean(a < 1):.3f} n {len(a)}", flush=True)
    print(f"first peak's window mass: hits (< 1 m) median {np.median(mass_hit):.2f}, misses median "
          f"{np.median(mass_miss) if mass_miss else float('nan'):.2f} ({len(mass_miss)} misses)")


if __name__ == "__main__":
    main()
