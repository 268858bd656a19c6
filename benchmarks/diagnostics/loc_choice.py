"""Choosing among F_loc's peaks after the pose search: per-peak records for offline choice rules.

python benchmarks/diagnostics/loc_choice.py SPLIT QUERIES SHARD NSHARDS OUT.jsonl   # one shard (resumable)
python benchmarks/diagnostics/loc_choice.py --summary OUT.jsonl[.gz]...             # rules compared

Per query (the localization benchmark's queries of SPLIT, trajectories SHARD::NSHARDS; shipped loc weights): the
heatmap's ``PEAKS`` highest peaks (NMS 4 cells) as :func:`candidate_poses` makes them, each peak's best heading
searched by :func:`refine_pose` stage by stage (the 4 default stages at 12 x 12, the loss and pose after each stage
recorded), then the refined pose's loss re-rendered at 16 x 16 and 24 x 24. The summary replays choice rules (number
of peaks, stages before the choice, comparison resolution, margin) without rendering again: recall at 0.25 / 0.5 / 1 m
of the chosen peak's fully searched pose, and the renders each rule costs.
"""
import json
import math
import sys
from dataclasses import replace

import numpy as np
import torch
from _shards import pending_queries, read_jsonl

from rnr_viz.benchmarks._locbench import load_models
from rnr_viz.model.localizer import localize
from rnr_viz.model.rnr_map import MapState
from rnr_viz.model.verify import VerifyConfig, candidate_poses, coarse_target, refine_pose, render_losses

torch.set_num_threads(1)
PEAKS = 5
BASE = VerifyConfig(peaks=PEAKS, resolution=12, refine_all=True, choice_stages=4)
RES = (16, 24)


def main() -> None:
    split, queries, shard, nshards, out = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4]), sys.argv[5]
    model, loc, _ = load_models("", "", "loc")
    renderer = model.renderer
    with open(out, "a") as f:
        for case, todo in pending_queries(model, split, queries, shard, nshards, out):
            pm = renderer.prepare(case.latents, case.counts)
            for qi, rgb, depth in todo:
                res = localize(loc, model, case.latents, case.counts, rgb, depth)
                cands = candidate_poses(res, BASE, model.cfg.map.cell_size)  # (P, Y, 3)
                targets = {r: coarse_target(rgb, depth, replace(BASE, resolution=r)) for r in (12, *RES)}

                def loss_at(r: int, poses: np.ndarray) -> np.ndarray:
                    K, pix, g_rgb, g_d = targets[r]
                    return render_losses(renderer, pm, poses, K, pix, g_rgb, g_d, BASE.max_depth)

                losses = loss_at(12, cands.reshape(-1, 3)).reshape(cands.shape[:2])
                heat = np.asarray(res.heatmap)
                peaks = []
                for k in range(cands.shape[0]):
                    pose = cands[k, int(losses[k].argmin())]
                    stages = [{"pose": pose.tolist(), "loss": float(losses[k].min())}]
                    for st in BASE.refine_stages:
                        pose, lo = refine_pose(lambda p: loss_at(12, p), pose, (st,))
                        stages.append({"pose": pose.tolist(), "loss": lo})
                    hi = {str(r): float(loss_at(r, pose[None])[0]) for r in RES}
                    col = round(cands[k, 0, 0] / 0.25) + heat.shape[1] // 2
                    row = round(cands[k, 0, 1] / 0.25) + heat.shape[0] // 2
                    w = heat[max(row - 4, 0): row + 5, max(col - 4, 0): col + 5]
                    peaks.append({"stages": stages, "hi": hi, "mass": float(w.sum()), "max": float(w.max())})
                rec = {"scene": case.scene, "traj": case.traj, "qi": int(qi), "true": case.poses[qi].tolist(),
                       "peaks": peaks}
                f.write(json.dumps(rec) + "\n")
                f.flush()


def err(pose: list[float], true: list[float]) -> float:
    return math.hypot(pose[0] - true[0], pose[1] - true[1])


def choose(rec: dict, peaks: int, stage: int, res: str, margin: float, prior: float = 0.0) -> int:
    """Index of the chosen peak: the lowest loss after ``stage`` stages (``res`` "12": the search's own loss, else
    the refined pose re-rendered at that resolution) times ``(mass_0 / mass_k) ** prior`` (the heatmap mass of the
    peak's window as a prior), unless not ``margin`` below the first peak's."""
    ps = rec["peaks"][:peaks]
    ls = np.array([p["stages"][stage]["loss"] if res == "12" else p["hi"][res] for p in ps])
    ls = ls * np.array([(ps[0]["mass"] / max(p["mass"], 1e-9)) ** prior for p in ps])
    i = int(ls.argmin())
    return i if ls[i] <= (1.0 - margin) * ls[0] else 0


def summary(paths: list[str]) -> None:
    recs = [r for p in paths for r in read_jsonl(p)]
    n = len(recs)
    print(f"{n} queries")
    e_all = np.array([[err(p["stages"][-1]["pose"], r["true"]) for p in r["peaks"]] for r in recs])
    for k in (1, 3, 5):
        b = e_all[:, :k].min(1)
        print(f"  oracle best of {k} searched peaks: r@0.25 {np.mean(b < .25):.3f} r@0.5 {np.mean(b < .5):.3f} "
              f"r@1 {np.mean(b < 1):.3f}")
    rows = []
    for peaks in (3, 5):
        for stage in (0, 1, 2, 4):
            for margin in (0.0, 0.05, 0.1, 0.15):
                rows.append((peaks, stage, "12", margin))
        for res in RES:
            for margin in (0.0, 0.05, 0.1):
                rows.append((peaks, 4, str(res), margin))
    rows = [(*row, 0.0) for row in rows]
    for peaks in (3, 5):
        for prior in (0.02, 0.05, 0.1):
            rows.append((peaks, 4, "12", 0.0, prior))
    for peaks, stage, res, margin, prior in rows:
        e = np.array([err(r["peaks"][choose(r, peaks, stage, res, margin, prior)]["stages"][-1]["pose"], r["true"])
                      for r in recs])
        # renders per query: peaks x 3 headings, then 27 per stage for every peak up to `stage`, the chosen peak's
        # remaining stages, and one render per peak at `res` when it differs from the search's.
        cost = peaks * 3 + 27 * (peaks * stage + (4 - stage)) + (peaks if res != "12" else 0)
        print(f"  peaks {peaks} stage {stage} res {res:2s} margin {margin:.2f} prior {prior:.2f}: r@0.25 {np.mean(e < .25):.3f} "
              f"r@0.5 {np.mean(e < .5):.3f} r@1 {np.mean(e < 1):.3f}  renders {cost}")


    # the default rule's misses that a searched peak within 0.5 m could have avoided: is that peak's loss higher?
    higher = lower = 0
    for r in recs:
        e = [err(p["stages"][-1]["pose"], r["true"]) for p in r["peaks"][:3]]
        c = choose(r, 3, 2, "12", 0.1)
        if min(e) < 0.5 <= e[c]:
            g = int(np.argmin(e))
            if r["peaks"][g]["stages"][2]["loss"] > r["peaks"][c]["stages"][2]["loss"]:
                higher += 1
            else:
                lower += 1
    print(f"  default rule (3 peaks, 2 stages, margin 0.1): {higher + lower} misses with a searched peak within 0.5 m; "
          f"its loss higher than the chosen one's in {higher}, lower (within the margin) in {lower}")


if __name__ == "__main__":
    if sys.argv[1] == "--summary":
        summary(sys.argv[2:])
    else:
        main()
