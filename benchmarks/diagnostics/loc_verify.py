"""Choosing the render-verification settings (``rnr_viz.model.verify``) on the localization benchmark's queries.

python benchmarks/diagnostics/loc_verify.py [val|test] [PIXELS] [RESOLUTION]

F_loc (shipped loc weights) runs once per query; the 5 highest peaks x headings (-10, 0, +10 deg from each peak's
best rotation) are rendered once, and each setting (peaks k, heading offsets) picks the lowest loss among its subset.
Prints recall at 0.25 / 0.5 / 1 m, heading within 20 deg and the median ms of the verification per setting."""
import sys
import time

import numpy as np
import torch

from rnr_viz.benchmarks._locbench import load_models
from rnr_viz.benchmarks.localization import make_cases
from rnr_viz.model.localizer import localize
from rnr_viz.model.rnr_map import MapState
from rnr_viz.model.verify import VerifyConfig, verify_peaks
from rnr_viz.training.loc_data import yaw_error

torch.set_num_threads(1)


def main() -> None:
    split = sys.argv[1] if len(sys.argv) > 1 else "val"
    pixels = int(sys.argv[2]) if len(sys.argv) > 2 else 200
    resolution = int(sys.argv[3]) if len(sys.argv) > 3 else 0
    model, loc, _ = load_models("", "", "loc")
    cases = make_cases(model, 1000, "cache/trajectories", 0, split)
    full = VerifyConfig(peaks=5, yaw_offsets_deg=(-10.0, 0.0, 10.0), pixels=pixels, resolution=resolution,
                        refine_stages=())  # the verification alone (its losses are what this compares)
    settings = {f"top-{k}, yaw {'+-10' if len(ys) == 3 else '0'}": (k, ys)
                for k in (1, 2, 3, 5) for ys in ((1,), (0, 1, 2))}
    margins = (0.05, 0.1, 0.2)  # switch from the first peak only when another's loss is this much lower
    err = {s: [] for s in ["F_loc", *settings, *(f"top-3, yaw +-10, margin {m}" for m in margins)]}
    yerr = {s: [] for s in err}
    ms = []
    for case in cases:
        state = MapState(case.latents, case.counts)
        for qi in case.q_idx:
            rgb = torch.from_numpy(case.rgb[qi]).permute(2, 0, 1).float() / 255.0
            depth = torch.from_numpy(case.depth[qi])
            res = localize(loc, model, case.latents, case.counts, rgb, depth)
            true = case.poses[qi]
            err["F_loc"].append(float(np.hypot(res.xz[0] - true[0], res.xz[1] - true[1])))
            yerr["F_loc"].append(float(yaw_error(res.yaw_corr, true[2])))
            t0 = time.perf_counter()
            v = verify_peaks(model, state, res, rgb, depth, full)
            ms.append((time.perf_counter() - t0) * 1e3)
            for name, (k, ys) in settings.items():
                sub = v.losses[:k][:, list(ys)]
                p, y = np.unravel_index(int(np.argmin(sub)), sub.shape)
                c = v.candidates[p, ys[y]]
                err[name].append(float(np.hypot(c[0] - true[0], c[1] - true[1])))
                yerr[name].append(float(yaw_error(c[2], true[2])))
            sub = v.losses[:3]
            for m in margins:
                p, y = np.unravel_index(int(np.argmin(sub)), sub.shape)
                if sub[p, y] > (1.0 - m) * sub[0].min():
                    p, y = 0, int(np.argmin(sub[0]))
                c = v.candidates[p, y]
                err[f"top-3, yaw +-10, margin {m}"].append(float(np.hypot(c[0] - true[0], c[1] - true[1])))
                yerr[f"top-3, yaw +-10, margin {m}"].append(float(yaw_error(c[2], true[2])))
    print(f"{split}: {len(err['F_loc'])} queries, {pixels} pixels, resolution {resolution}; "
          f"verification of all 15 candidates "
          f"{np.median(ms):.1f} ms median")
    for name in err:
        e, y = np.array(err[name]), np.degrees(np.array(yerr[name]))
        print(f"  {name:28s} r@0.25 {np.mean(e < .25):.3f} r@0.5 {np.mean(e < .5):.3f} r@1 {np.mean(e < 1):.3f}"
              f" heading<20 {np.mean(y < 20):.3f} median {np.median(e):.3f} m", flush=True)


if __name__ == "__main__":
    main()
