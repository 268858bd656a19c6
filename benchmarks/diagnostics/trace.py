"""Per-step trace of the rnr agent on given episodes: mode, last-mile text, true distance, distance to the goal
estimate and that estimate's error against the privileged goal (start frame), the match's NCC.

    python benchmarks/diagnostics/trace.py ID1,ID2 OUT.jsonl [EPISODES_FILE (episodes/test.json.gz)] [noise]

With ``noise`` the simulator's actuation and odometry noise are on (F_track on), and each row also has the agent's
pose error against the true pose in the start frame (``perr`` m, ``yerr`` deg; the true pose is after the step's
action, the estimate before it), and both poses (``true``, ``est``: x, z, yaw).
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
noise = len(sys.argv) > 4 and sys.argv[4] == "noise"
cfg = EvalConfig(agent="rnr", noise=noise)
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
            true = sim.pose.relative_to(ep.start)
            perr = float(np.hypot(true.x - agent.pose.x, true.z - agent.pose.z))
            yerr = float(np.degrees(np.angle(np.exp(1j * (true.yaw - agent.pose.yaw)))))
            last = agent.estimate_log[-1] if agent.estimate_log else None
            lerr = None if last is None else float(np.linalg.norm(last - goal_xz))
            f.write(json.dumps({"ep": i, "t": rec.step, "a": int(rec.action), "mode": v.mode, "lm": v.last_mile,
                                "p": v.stop_prob, "d": rec.measures["distance_to_goal"], "dge": dge, "gerr": gerr,
                                "n_est": len(agent.estimate_log), "last_err": lerr, "ncc": agent.match_ncc,
                                "rej": len(agent.rejected),
                                "perr": perr, "yerr": yerr,
                                "true": [true.x, true.z, true.yaw], "est": [agent.pose.x, agent.pose.z, agent.pose.yaw]}) + "\n")
        f.flush()
        print(i, "done", rec.step, rec.measures["success_habitat"], flush=True)
