"""Per-step trace of the rnr agent on given episodes: mode, last-mile text, true distance, distance to the goal
estimate and that estimate's error against the privileged goal (start frame), the match's NCC.

    python benchmarks/diagnostics/trace.py ID1,ID2 OUT.jsonl [EPISODES_FILE (episodes/test.json.gz)]
"""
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
eps = {e.episode_id: e for e in load_episodes(sys.argv[3] if len(sys.argv) > 3 else "episodes/test.json.gz")}
cfg = EvalConfig(agent="rnr")
pool = SimulatorPool(cfg)
with open(out, "w") as f:
    for i in ids:
        ep = eps[i]
        goal_xz = ep.goal.relative_to(ep.start).xz
        sim, agent = prepare_episode(ep, cfg, pool)
        for rec in step_episode(sim, agent, ep, default_measures(max_steps=500), 500):
            v = agent.view
            ge = agent.goal_est
            dge = None if ge is None else float(np.linalg.norm(ge - agent.pose.xz))
            gerr = None if ge is None else float(np.linalg.norm(ge - goal_xz))
            last = agent.estimate_log[-1] if agent.estimate_log else None
            lerr = None if last is None else float(np.linalg.norm(last - goal_xz))
            f.write(json.dumps({"ep": i, "t": rec.step, "a": int(rec.action), "mode": v.mode, "lm": v.last_mile,
                                "p": v.stop_prob, "d": rec.measures["distance_to_goal"], "dge": dge, "gerr": gerr,
                                "n_est": len(agent.estimate_log), "last_err": lerr, "ncc": agent.match_ncc,
                                "rej": len(agent.rejected)}) + "\n")
        f.flush()
        print(i, "done", rec.step, rec.measures["success_habitat"], flush=True)
