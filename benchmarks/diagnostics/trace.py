"""Per-step trace of the rnr agent on given episodes: mode, last-mile text, true distance, dist to goal_est."""
import sys, json
import numpy as np
from rnr_viz.eval import EvalConfig, SimulatorPool, prepare_episode
from rnr_viz.tasks.episodes import load_episodes
from rnr_viz.tasks.runner import step_episode
from rnr_viz.tasks.measures import default_measures
import torch
torch.set_num_threads(1)
ids = sys.argv[1].split(",")
out = sys.argv[2]
eps = {e.episode_id: e for e in load_episodes("episodes/test.json.gz")}
cfg = EvalConfig(agent="rnr")
pool = SimulatorPool(cfg)
with open(out, "w") as f:
    for i in ids:
        ep = eps[i]
        sim, agent = prepare_episode(ep, cfg, pool)
        for rec in step_episode(sim, agent, ep, default_measures(max_steps=500), 500):
            v = agent.view
            ge = agent.goal_est
            dge = None if ge is None else float(np.linalg.norm(ge - agent.pose.xz))
            f.write(json.dumps({"ep": i, "t": rec.step, "a": int(rec.action), "mode": v.mode, "lm": v.last_mile,
                                "p": v.stop_prob, "d": rec.measures["distance_to_goal"], "dge": dge,
                                "rej": len(agent.rejected)}) + "\n")
        f.flush()
        print(i, "done", rec.step, rec.measures["success_habitat"], flush=True)
