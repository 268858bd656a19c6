"""Per-step trace of the rnr agent's path follower on one test200 episode: action, mode, true distance, the last-mile
status, the pose estimate's error, the goal estimate's true error and estimated distance, whether the forward step
looked free, the blocked-step count and the heading error to the target (rows without ``free``: the follower found
no path and turned on the spot).

    python benchmarks/diagnostics/follow_trace.py EPISODE_ID OUT.jsonl [MAX_STEPS (500)] [noise] [approach] [hold]

``noise``: actuation and odometry noise on (F_track on); ``approach``: ``NavAgentConfig.approach_unreachable_goal``;
``hold``: ``NavAgentConfig.verify_hold_radius`` 0.8 m.
"""
import json
import sys
from dataclasses import replace

import numpy as np
import torch

from rnr_viz.eval import EvalConfig, SimulatorPool, prepare_episode
from rnr_viz.navigation import agent as agmod
from rnr_viz.navigation.planner import heading_to
from rnr_viz.tasks.episodes import load_episodes
from rnr_viz.tasks.measures import default_measures
from rnr_viz.tasks.runner import step_episode

torch.set_num_threads(1)
eid, out = sys.argv[1], sys.argv[2]
tmax = int(sys.argv[3]) if len(sys.argv) > 3 else 500
flags = set(sys.argv[4:])
ep = {e.episode_id: e for e in load_episodes("episodes/test200.json.gz")}[eid]
cfg = EvalConfig(agent="rnr", noise="noise" in flags)
sim, agent = prepare_episode(ep, cfg, SimulatorPool(cfg))
if "approach" in flags:
    agent.cfg = replace(agent.cfg, approach_unreachable_goal=True)
if "hold" in flags:
    agent.cfg = replace(agent.cfg, verify_hold_radius=0.8)
log: dict = {}
follow, forward_free = agmod.RNRNavAgent._follow, agmod.RNRNavAgent._forward_free


def logged_free(self):
    log["free"] = forward_free(self)
    return log["free"]


def logged_follow(self, tm):
    a = follow(self, tm)
    log["blocked"] = self.blocked_turns
    if self.target is not None:
        log["err_target_deg"] = float(np.degrees(heading_to(self.pose.xz, self.pose.yaw, self.target)))
    return a


agmod.RNRNavAgent._follow, agmod.RNRNavAgent._forward_free = logged_follow, logged_free
goal_xz = ep.goal.relative_to(ep.start).xz  # the true goal in the agent's frame (the start pose)
seen_pose = ep.start
with open(out, "w") as f:
    for rec in step_episode(sim, agent, ep, default_measures(max_steps=500), 500):
        row = {"t": rec.step, "a": int(rec.action), "mode": agent.view.mode, "d": rec.measures["distance_to_goal"],
               "lm": agent.view.last_mile, **log}
        # agent.pose estimates the pose of the observation the action was chosen on (the previous record's)
        row["pose_err"] = float(np.linalg.norm(agent.pose.xz - seen_pose.relative_to(ep.start).xz))
        seen_pose = rec.obs.gt_pose
        if agent.goal_est is not None:
            row["goal_est_err"] = float(np.linalg.norm(agent.goal_est - goal_xz))
            row["goal_est_dist"] = float(np.linalg.norm(agent.goal_est - agent.pose.xz))
        log.clear()
        f.write(json.dumps(row) + "\n")
        if rec.step >= tmax:
            break
print(eid, "steps", rec.step, "success", rec.measures["success_habitat"])
