"""Is F_loc's error systematic? Error vectors (pred - true) in the query agent's frame (forward, left)."""
import sys, math, numpy as np, torch
torch.set_num_threads(1)
from rnr_viz.benchmarks._locbench import load_models
from rnr_viz.benchmarks.localization import make_cases, run_floc
from rnr_viz.geometry.transforms import Pose2D
model, loc, _ = load_models("", sys.argv[1] if len(sys.argv) > 1 else "", "loc")
cases = make_cases(model, 1000, "cache/trajectories", 0)[: int(sys.argv[2]) if len(sys.argv) > 2 else 40]
F, Lf, E, C = [], [], [], []
for c in cases:
    for qi in c.q_idx:
        r = run_floc(loc, model, c, c.rgb[qi], c.depth[qi], qi)
        x, z, yaw = c.poses[qi]
        p = Pose2D(float(x), float(z), float(yaw))
        pred = np.array([ (r["pred_rc"][1] - c.counts.shape[0] // 2) * 0.25, (r["pred_rc"][0] - c.counts.shape[0] // 2) * 0.25])
        loc_ = p.inverse().apply(pred)  # agent frame (x, z): forward = -z, left = -x
        F.append(-loc_[1]); Lf.append(-loc_[0]); E.append(r["err"])
        C.append(float(c.counts[int(r["true_rc"][0]), int(r["true_rc"][1])]) if 0 <= int(r["true_rc"][0]) < 128 else -1)
F, Lf, E, C = map(np.array, (F, Lf, E, C))
print("n", len(E), "r@.25 %.3f r@.5 %.3f r@1 %.3f median %.3f" % ((E < .25).mean(), (E < .5).mean(), (E < 1).mean(), np.median(E)))
print("forward err mean %.3f median %.3f | left mean %.3f median %.3f" % (F.mean(), np.median(F), Lf.mean(), np.median(Lf)))
m = E < 1.0
print("within 1 m: forward mean %.3f median %.3f | left mean %.3f median %.3f" % (F[m].mean(), np.median(F[m]), Lf[m].mean(), np.median(Lf[m])))
print("forward hist (cells):", np.histogram(np.clip(np.round(F[m] / .25), -4, 4), bins=np.arange(-4.5, 5))[0])
print("left hist (cells):", np.histogram(np.clip(np.round(Lf[m] / .25), -4, 4), bins=np.arange(-4.5, 5))[0])
print("query cell observed: r@.25 %.3f (n %d) | unobserved: r@.25 %.3f (n %d)" % ((E[C > 0] < .25).mean(), (C > 0).sum(), (E[C <= 0] < .25).mean(), (C <= 0).sum()))
