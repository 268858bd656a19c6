"""Every direct-alignment call of the rnr agent on given test episodes (noise off), with the estimate's true error
(privileged, diagnostic only): python benchmarks/diagnostics/direct_align_calls.py IDS OUT.jsonl"""
import json
import sys

import numpy as np
import torch

from rnr_viz.eval import EvalConfig, SimulatorPool, prepare_episode
from rnr_viz.navigation.last_mile import goal_in_map
from rnr_viz.tasks.episodes import load_episodes
from rnr_viz.tasks.measures import default_measures
from rnr_viz.tasks.runner import step_episode

torch.set_num_threads(1)
ids = sys.argv[1].split(",")
eps = {e.episode_id: e for e in load_episodes("episodes/test.json.gz")}
cfg = EvalConfig(agent="rnr")
pool = SimulatorPool(cfg)
with open(sys.argv[2], "w") as f:
    for i in ids:
        ep = eps[i]
        sim, agent = prepare_episode(ep, cfg, pool)
        goal_map = ep.start.inverse().apply(ep.goal.xz)
        calls = []

        def wrap(orig):
            def est(gray, depth):
                a = orig(gray, depth)
                err = (float(np.linalg.norm(goal_in_map(a, agent.pose) - goal_map)) if a.goal_cam is not None
                       else None)
                calls.append({"ep": i, "t": agent.t, "ok": a.ok, "reason": a.reason, "cost": a.cost, "vis": a.visible,
                              "margin": a.margin, "ncc": a.ncc, "coarse": a.coarse_cost, "dist": a.distance,
                              "err": err, "true_dist": float(np.linalg.norm(agent.pose.xz - goal_map))})
                return a
            return est

        reset = agent.reset

        def patched(*a, **k):
            reset(*a, **k)
            agent.aligner.estimate = wrap(agent.aligner.estimate)

        agent.reset = patched
        for rec in step_episode(sim, agent, ep, default_measures(max_steps=500), 500):
            pass
        for c in calls:
            f.write(json.dumps(c) + "\n")
        f.flush()
        print(i, "steps", rec.step, "success", rec.measures["success_habitat"], "calls", len(calls),
              "accepted", sum(c["ok"] for c in calls), flush=True)
