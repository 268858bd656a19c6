import numpy as np, torch, torch.nn.functional as F
import rnr_viz.model.localizer as L
from rnr_viz.benchmarks._locbench import load_models
from rnr_viz.benchmarks.localization import make_cases, run_floc
torch.set_num_threads(1)
DIL = {"r": 0}
def fw(self, lat, cnt, q_lat, q_cnt, map_idx):
    H, W = lat.shape[-2:]
    key_f = self.key_features(lat, cnt).index_select(0, map_idx)
    filt, nq = self.query_filters(q_lat, q_cnt)
    corr = L.correlate_fft(key_f, filt, H, W) / nq.clamp(min=1.0).view(-1, 1, 1, 1)
    obs = (cnt > 0).float()
    r = DIL["r"]
    if r > 0:
        obs = F.max_pool2d(obs.unsqueeze(1), 2 * r + 1, 1, r).squeeze(1)
    observed = obs.index_select(0, map_idx) > 0
    logits = self.e1(corr).squeeze(1) + self.corr_scale * corr.amax(1)
    logits = logits.masked_fill(~observed, float("-inf"))
    log_e = torch.log_softmax(logits.flatten(1), 1).view_as(logits)
    return log_e, self._heading(corr, log_e), corr
L.Localizer.forward_window = fw
model, loc, _ = load_models("", "", "loc")
cases = make_cases(model, 1000, "cache/trajectories", 0)
for r in (3, 4, 6):
    DIL["r"] = r
    e = []
    for case in cases:
        for qi in case.q_idx:
            e.append(run_floc(loc, model, case, case.rgb[qi], case.depth[qi], int(qi))["err"])
    e = np.array(e)
    print(f"dilate {r}: r@0.25 {np.mean(e < .25):.3f} r@0.5 {np.mean(e < .5):.3f} r@1 {np.mean(e < 1):.3f} n {len(e)}", flush=True)
