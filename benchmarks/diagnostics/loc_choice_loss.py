"""The loss that chooses among the searched peaks: does another form of the render loss choose better?

python benchmarks/diagnostics/loc_choice_loss.py OUT.json          # re-render (about 5 min on one core)
python benchmarks/diagnostics/loc_choice_loss.py --summary OUT.json

From the ``loc_choice.py`` val records (``benchmarks/results/loc_choice_val_shard*.jsonl.gz``): each query's 3
peaks are re-rendered at their poses after 2 search stages (where the default choice is made), 12 x 12 against the
area-averaged query, keeping per-pixel colour and depth errors and the opacity. The summary replays the choice
(margin 0.1 unless named) with the mean L1 (the shipped loss; it reproduces the records' choice), trimmed L1, colour
or depth alone, other depth weights and the median, scored at each chosen peak's fully searched pose.
"""
import json
import math
import sys
from pathlib import Path

import numpy as np
import torch
from _shards import read_jsonl

from rnr_viz.benchmarks._locbench import load_models
from rnr_viz.benchmarks.localization import make_cases
from rnr_viz.model.verify import VerifyConfig, coarse_target, render_poses

torch.set_num_threads(1)
CHOICE_STAGE = 2


def main(out: str) -> None:
    recs = {}
    for p in sorted(Path("benchmarks/results").glob("loc_choice_val_shard*.jsonl.gz")):
        for r in read_jsonl(p):
            recs[(r["scene"], r["traj"], r["qi"])] = r
    model, _, _ = load_models("", "", "loc")
    cfg = VerifyConfig()
    rows = []
    for case in make_cases(model, 1000, "cache/trajectories", 0, "val"):
        pm = model.renderer.prepare(case.latents, case.counts)
        for qi in case.q_idx:
            r = recs[(case.scene, case.traj, int(qi))]
            rgb = torch.from_numpy(case.rgb[qi]).permute(2, 0, 1).float() / 255.0
            K, pix, g_rgb, g_d = coarse_target(rgb, torch.from_numpy(case.depth[qi]), cfg)
            peaks = []
            for pk in r["peaks"][:3]:
                rgb_n3, dep_n, op_n = (t[0] for t in render_poses(model.renderer, pm, np.array(
                    [pk["stages"][CHOICE_STAGE]["pose"]]), K, pix))
                peaks.append({"rgb": (rgb_n3 - g_rgb).abs().mean(1).tolist(),
                              "dep": ((dep_n - g_d).abs() / cfg.max_depth).tolist(),
                              "op": op_n.tolist(), "pose": pk["stages"][-1]["pose"]})
            rows.append({"true": r["true"], "peaks": peaks})
    Path(out).write_text(json.dumps(rows))
    print(f"wrote {len(rows)} queries to {out}")


def trimmed(t: float):
    def f(rgb: np.ndarray, dep: np.ndarray) -> float:
        pp = rgb + dep
        return float(np.sort(pp)[: max(1, int(math.ceil((1 - t) * len(pp))))].mean())
    return f


def summary(path: str) -> None:
    recs = json.loads(Path(path).read_text())
    rules = [("mean L1 (shipped), margin 0", lambda a, b: a.mean() + b.mean(), 0.0),
             ("mean L1 (shipped)", lambda a, b: a.mean() + b.mean(), 0.1),
             *((f"trimmed L1, worst {int(100 * t)} % dropped", trimmed(t), 0.1) for t in (0.1, 0.2, 0.3, 0.5)),
             ("colour only", lambda a, b: a.mean(), 0.1), ("depth only", lambda a, b: b.mean(), 0.1),
             ("depth weight x2", lambda a, b: a.mean() + 2 * b.mean(), 0.1),
             ("depth weight x0.5", lambda a, b: a.mean() + 0.5 * b.mean(), 0.1),
             ("median per pixel", lambda a, b: float(np.median(a + b)), 0.1)]
    print(f"{len(recs)} queries")
    for name, f, margin in rules:
        e = []
        for r in recs:
            ls = np.array([f(np.array(p["rgb"]), np.array(p["dep"])) for p in r["peaks"]])
            i = int(ls.argmin())
            i = i if ls[i] <= (1 - margin) * ls[0] else 0
            e.append(math.hypot(r["peaks"][i]["pose"][0] - r["true"][0], r["peaks"][i]["pose"][1] - r["true"][1]))
        e = np.array(e)
        print(f"  {name:36s} r@0.25 {np.mean(e < .25):.3f} r@0.5 {np.mean(e < .5):.3f} r@1 {np.mean(e < 1):.3f}")


if __name__ == "__main__":
    summary(sys.argv[2]) if sys.argv[1] == "--summary" else main(sys.argv[1])
