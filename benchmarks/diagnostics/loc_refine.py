"""Choosing the pose search after render verification (``VerifyConfig.refine_stages`` / ``refine_all``).

python benchmarks/diagnostics/loc_refine.py SPLIT QUERIES SHARD NSHARDS OUT.jsonl     # one shard (resumable)
python benchmarks/diagnostics/loc_refine.py --summary OUT.jsonl...                    # the table

Per query (the localization benchmark's queries of SPLIT, trajectories SHARD::NSHARDS): F_loc (shipped loc
weights), then :func:`verify_peaks` with each configuration below; one JSON line per query with each configuration's
(x, z, yaw) and ms. The summary prints recall at 0.25 / 0.5 / 1 m, heading within 20 deg and the median ms.
"""
import json
import math
import sys
import time

import numpy as np
import torch
from _shards import pending_queries, read_jsonl

from rnr_viz.benchmarks._locbench import load_models
from rnr_viz.model.localizer import localize
from rnr_viz.model.rnr_map import MapState
from rnr_viz.model.verify import VerifyConfig, verify_peaks
from rnr_viz.training.loc_data import yaw_error

torch.set_num_threads(1)
S3 = ((0.1, 4.0), (0.05, 2.0), (0.025, 1.0))
S4 = ((0.2, 6.0), *S3)
CONFIGS = {  # explicit, so a re-run reproduces the committed rows whatever VerifyConfig's defaults become
    "verify": VerifyConfig(resolution=16, refine_stages=(), refine_all=False),
    "chosen_s4_r16": VerifyConfig(resolution=16, refine_stages=S4, refine_all=False),
    "chosen_s4_r12": VerifyConfig(resolution=12, refine_stages=S4, refine_all=False),
    "all_s3_r16": VerifyConfig(resolution=16, refine_stages=S3, refine_all=True, choice_stages=3),
    "all_s4_r12": VerifyConfig(resolution=12, refine_stages=S4, refine_all=True, choice_stages=4),
    "all_s4_r16": VerifyConfig(resolution=16, refine_stages=S4, refine_all=True, choice_stages=4),
}


def main() -> None:
    split, queries, shard, nshards, out = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4]), sys.argv[5]
    model, loc, _ = load_models("", "", "loc")
    with open(out, "a") as f:
        for case, todo in pending_queries(model, split, queries, shard, nshards, out):
            state = MapState(case.latents, case.counts)
            for qi, rgb, depth in todo:
                res = localize(loc, model, case.latents, case.counts, rgb, depth)
                rec = {"scene": case.scene, "traj": case.traj, "qi": int(qi), "true": case.poses[qi].tolist(),
                       "floc": [*res.xz, res.yaw_corr], "ms": {}}
                for name, cfg in CONFIGS.items():
                    t0 = time.perf_counter()
                    v = verify_peaks(model, state, res, rgb, depth, cfg)
                    rec["ms"][name] = (time.perf_counter() - t0) * 1e3
                    rec[name] = [*v.xz, v.yaw]
                f.write(json.dumps(rec) + "\n")
                f.flush()


def summary(paths: list[str]) -> None:
    recs = [r for p in paths for r in read_jsonl(p)]
    keys = [k for k in recs[0] if isinstance(recs[0][k], list) and k != "true"]
    print(f"{len(recs)} queries")
    for k in keys:
        e = np.array([math.hypot(r[k][0] - r["true"][0], r[k][1] - r["true"][1]) for r in recs])
        y = np.degrees(np.array([float(yaw_error(r[k][2], r["true"][2])) for r in recs]))
        ms = np.median([r["ms"][k] for r in recs]) if k in recs[0]["ms"] else float("nan")
        print(f"  {k:16s} r@0.25 {np.mean(e < .25):.3f} r@0.5 {np.mean(e < .5):.3f} r@1 {np.mean(e < 1):.3f} "
              f"heading<20 {np.mean(y < 20):.3f} median {np.median(e):.3f} m  verify {ms:.0f} ms")


if __name__ == "__main__":
    if sys.argv[1] == "--summary":
        summary(sys.argv[2:])
    else:
        main()
