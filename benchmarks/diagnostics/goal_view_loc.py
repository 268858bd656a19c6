"""F_loc inside a navigation episode: the agent's own current view against the goal view, on the agent's map.

    python benchmarks/diagnostics/goal_view_loc.py ID1,ID2 STEP OUT.jsonl [EPISODES_FILE]

Runs the rnr agent (noise off) to STEP (or its end) and localizes, with both F_loc variants (loc, nav), the view
from the agent's true pose (just registered into the map: a seen query) and the goal view (the episode's query);
prints each one's peak error (smoothed by the latent score's 0.5 m) against the privileged position and whether
the goal's own map cell is observed.
"""
import json
import sys
from pathlib import Path

import numpy as np
import torch

from rnr_viz.eval import EvalConfig, SimulatorPool, prepare_episode
from rnr_viz.geometry.grid import map_xz_to_cell
from rnr_viz.navigation.parts import build_query, load_localizer_or_none
from rnr_viz.tasks.episodes import load_episodes
from rnr_viz.tasks.measures import default_measures
from rnr_viz.tasks.runner import step_episode

torch.set_num_threads(1)
ids, T, out = sys.argv[1].split(","), int(sys.argv[2]), sys.argv[3]
eps = {e.episode_id: e for e in load_episodes(sys.argv[4] if len(sys.argv) > 4 else "episodes/test200.json.gz")}
cfg = EvalConfig(agent="rnr")
pool = SimulatorPool(cfg)
scorers = {v: load_localizer_or_none(Path(f"rnr_viz/weights/localizer_{v}.pt")) for v in ("loc", "nav")}
with open(out, "w") as f:
    for i in ids:
        ep = eps[i]
        sim, agent = prepare_episode(ep, cfg, pool)
        for rec in step_episode(sim, agent, ep, default_measures(max_steps=500), 500):
            if rec.step >= T:
                break
        cnt = agent.map_state.counts.numpy()
        row = {"ep": i, "step": rec.step, "observed_cells": int((cnt > 0).sum())}
        for name, pose in (("current", sim.pose), ("goal", ep.goal)):
            rgb, depth = sim.observe(pose)
            q = build_query(agent.model, rgb, depth, agent.K)
            rel = pose.relative_to(ep.start)
            g = map_xz_to_cell(rel.xz)
            row[f"{name}_cell_observed"] = bool(0 <= g[0] < cnt.shape[0] and 0 <= g[1] < cnt.shape[1] and cnt[g[0], g[1]] > 0)
            for v, fn in scorers.items():
                pk, _ = agent._heat_peak(fn(agent.map_state, q))  # smoothed by the latent score's sigma (0.5 m)
                row[f"{name}_{v}_err"] = float(np.linalg.norm(pk - rel.xz))
        f.write(json.dumps(row) + "\n")
        f.flush()
        print(json.dumps(row), flush=True)
