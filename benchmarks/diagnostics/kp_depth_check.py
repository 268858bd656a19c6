"""Dense depth consistency of the agent's accepted keypoint (PnP) estimates: for every keypoint estimate the matcher
accepts during the given episodes, its true error (privileged goal, noise off) against the fraction of the current
view's pixels that, moved into the goal camera by the estimated pose and landing inside the goal image, agree with
the goal depth (``last_mile.depth_consistency``) and the grey-level difference there; and every accepted
direct-alignment estimate ("kind": "da") with its error, NCC and depth consistency. The agent runs with the depth
check off (every keypoint estimate logged) unless ``--check-on`` (the shipped agent) is given.

    python benchmarks/diagnostics/kp_depth_check.py ID1,ID2 OUT.jsonl [EPISODES_FILE] [--check-on]
"""
import json
import sys
from dataclasses import replace

import numpy as np
import torch

from rnr_viz.eval import EvalConfig, SimulatorPool, prepare_episode
from rnr_viz.navigation.direct_align import DirectAligner
from rnr_viz.navigation.last_mile import GoalMatcher, LastMileResult, _gray, depth_consistency, goal_in_map, warped_difference
from rnr_viz.tasks.episodes import load_episodes
from rnr_viz.tasks.measures import default_measures
from rnr_viz.tasks.runner import step_episode

torch.set_num_threads(1)
check_on = "--check-on" in sys.argv
sys.argv = [a for a in sys.argv if a != "--check-on"]
ids = sys.argv[1].split(",")
eps = {e.episode_id: e for e in load_episodes(sys.argv[3] if len(sys.argv) > 3 else "episodes/test200.json.gz")}
cfg = EvalConfig(agent="rnr")
if not check_on:
    cfg = replace(cfg, nav=replace(cfg.nav, last_mile=replace(cfg.nav.last_mile, min_depth_consistency=0.0)))  # the check off: every estimate logged
pool = SimulatorPool(cfg)
with open(sys.argv[2], "w") as f:
    for i in ids:
        ep = eps[i]
        goal_xz = ep.goal.relative_to(ep.start).xz
        sim, agent = prepare_episode(ep, cfg, pool)
        orig = GoalMatcher.estimate

        def logged(m, rgb, depth, min_inliers=None, _orig=orig, _agent=agent, _ep=i, _goal=goal_xz):
            res = _orig(m, rgb, depth, min_inliers=min_inliers)
            if res.ok:
                gray = _gray(rgb, 1.0).astype(np.float32)
                diff, frac = warped_difference(res, gray, depth, m._goal_gray, m._goal_depth, m.K)
                cons = depth_consistency(res, depth, m._goal_depth, m.K)
                err = float(np.linalg.norm(goal_in_map(res, _agent.pose) - _goal))
                f.write(json.dumps({"ep": _ep, "t": _agent.t, "err": err, "dist": res.distance, "inl": res.inliers,
                                    "kind": "kp", "agree": res.agree_3d, "diff": diff, "frac": frac, "cons": cons,
                                    "true_d": float(np.linalg.norm(_agent.pose.xz - _goal))}) + "\n")
            return res

        GoalMatcher.estimate = logged
        orig_da = DirectAligner.estimate

        def logged_da(al, gray, depth, _orig=orig_da, _agent=agent, _ep=i, _goal=goal_xz):
            a = _orig(al, gray, depth)
            if a.ok:
                res = LastMileResult(True, 0, 0, "direct", a.goal_cam, a.R_goal_cur)
                cons = depth_consistency(res, depth, _agent.matcher._goal_depth, al.K)
                err = float(np.linalg.norm(goal_in_map(res, _agent.pose) - _goal))
                f.write(json.dumps({"ep": _ep, "t": _agent.t, "kind": "da", "err": err, "dist": res.distance,
                                    "ncc": a.ncc, "cons": cons,
                                    "true_d": float(np.linalg.norm(_agent.pose.xz - _goal))}) + "\n")
            return a

        DirectAligner.estimate = logged_da
        for rec in step_episode(sim, agent, ep, default_measures(max_steps=500), 500):
            pass
        GoalMatcher.estimate = orig
        DirectAligner.estimate = orig_da
        f.flush()
        print(i, "done", rec.step, rec.measures["success_nrns"], flush=True)
