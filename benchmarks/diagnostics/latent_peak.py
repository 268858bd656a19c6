"""Where the nav F_loc heatmap peaks during an rnr episode, against the true goal (map frame), and its heading.

Usage: ``OMP_NUM_THREADS=1 python benchmarks/diagnostics/latent_peak.py IDS OUT [LOCALIZER]`` (IDS comma-separated);
every 10 steps: agent-goal distance, heatmap peak (smoothed 0.5 m) distance to the goal, peak probability mass
within 1 m, heading errors (head and best rotation) of the goal yaw."""
import json
import math
import sys

import numpy as np
import torch
from scipy import ndimage

from rnr_viz.eval import EvalConfig, SimulatorPool, prepare_episode
from rnr_viz.model.localizer import decode, load_localizer
from rnr_viz.navigation.nav_factory import WEIGHTS_DIR
from rnr_viz.tasks.episodes import load_episodes
from rnr_viz.tasks.measures import default_measures
from rnr_viz.tasks.runner import step_episode

torch.set_num_threads(1)
ids, out = sys.argv[1].split(","), sys.argv[2]
loc = load_localizer(sys.argv[3] if len(sys.argv) > 3 else WEIGHTS_DIR / "localizer_nav.pt").eval()
eps = {e.episode_id: e for e in load_episodes("episodes/test.json.gz")}
cfg = EvalConfig(agent="rnr")
pool = SimulatorPool(cfg)
wrap = lambda a: (a + math.pi) % (2 * math.pi) - math.pi  # noqa: E731
with open(out, "w") as f:
    for i in ids:
        ep = eps[i]
        sim, agent = prepare_episode(ep, cfg, pool)
        goal_m = ep.goal.relative_to(ep.start)
        for rec in step_episode(sim, agent, ep, default_measures(max_steps=500), 500):
            if rec.step % 10:
                continue
            st, q = agent.map_state, agent.query
            with torch.no_grad():
                o = loc(st.latents[None], st.counts[None], q.latents[None], q.counts[None])
            d = decode(o)
            h = ndimage.gaussian_filter(o.log_heatmap[0].exp().nan_to_num(0.0).numpy(), 2.0, mode="constant")
            r, c = np.unravel_index(int(h.argmax()), h.shape)
            peak = np.array([(c - h.shape[1] // 2) * 0.25, (r - h.shape[0] // 2) * 0.25])
            prob = o.log_heatmap[0].exp().nan_to_num(0.0).numpy()
            rr, cc = np.mgrid[: h.shape[0], : h.shape[1]]
            near = np.hypot((cc - h.shape[1] // 2) * 0.25 - peak[0], (rr - h.shape[0] // 2) * 0.25 - peak[1]) <= 1.0
            goal_obs = bool(st.counts[int(round(goal_m.z / 0.25)) + 64, int(round(goal_m.x / 0.25)) + 64] > 0)
            f.write(json.dumps({
                "ep": i, "t": rec.step, "d_goal": rec.measures["distance_to_goal"],
                "agent_goal_m": float(np.linalg.norm(agent.pose.xz - goal_m.xz)),
                "peak_goal_m": float(np.linalg.norm(peak - goal_m.xz)),
                "argmax_goal_m": float(np.linalg.norm(d["xz"][0] - goal_m.xz)),
                "agent_peak_m": float(np.linalg.norm(agent.pose.xz - peak)),
                "mass_1m": float(prob[near].sum()), "pmax": float(prob.max()), "goal_cell_observed": goal_obs,
                "yaw_err_head": abs(math.degrees(wrap(float(d["yaw"][0]) - goal_m.yaw))),
                "yaw_err_corr": abs(math.degrees(wrap(float(d["yaw_corr"][0]) - goal_m.yaw))),
                "success": rec.measures["success_habitat"], "mode": agent.view.mode}) + "\n")
            f.flush()
        print(i, "done", rec.step, flush=True)
