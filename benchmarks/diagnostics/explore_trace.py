"""Where the exploration goes: per step the agent's pose, mode and target, and at every re-scoring the chosen node's
scores and the latent score's best node, with privileged distances to the goal (start frame, noise off).

    python benchmarks/diagnostics/explore_trace.py ID1,ID2 OUT.jsonl [EPISODES_FILE] [rnr|frontier|rnr_no_latent] [R]
        [NAV_LOCALIZER.pt]

R: ``exploration.latent_inhibit_radius`` (default: the config's; '-' = the default). NAV_LOCALIZER: the nav F_loc
weights (default: the shipped ones).

Summary per episode printed: steps, success, the fraction of steps within 2 m of the goal, the distance of the
latent score's best node to the goal at each re-scoring (median), and the chosen node's latent share.
"""
import json
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

from rnr_viz.eval import EvalConfig, SimulatorPool, prepare_episode
from rnr_viz.geometry.grid import cell_to_map_xz, map_xz_to_cell
from rnr_viz.navigation.parts import load_localizer_or_none
from rnr_viz.training.loc_data import nearest_observed_cell
from rnr_viz.tasks.episodes import load_episodes
from rnr_viz.tasks.measures import default_measures
from rnr_viz.tasks.runner import step_episode

torch.set_num_threads(1)
ids = sys.argv[1].split(",")
out = sys.argv[2]
eps = {e.episode_id: e for e in load_episodes(sys.argv[3] if len(sys.argv) > 3 else "episodes/test200.json.gz")}
agent_name = sys.argv[4] if len(sys.argv) > 4 else "rnr"
cfg = EvalConfig(agent=agent_name)
if len(sys.argv) > 5 and sys.argv[5] != "-":
    cfg = replace(cfg, nav=replace(cfg.nav, exploration=replace(cfg.nav.exploration,
                                                                latent_inhibit_radius=float(sys.argv[5]))))
if len(sys.argv) > 6:
    cfg = replace(cfg, localizer_weights=Path(sys.argv[6]))
pool = SimulatorPool(cfg)
loc_scorer = load_localizer_or_none(Path("rnr_viz/weights/localizer_loc.pt"))  # compared, never used by the agent
with open(out, "w") as f:
    for i in ids:
        ep = eps[i]
        goal_xz = ep.goal.relative_to(ep.start).xz
        sim, agent = prepare_episode(ep, cfg, pool)
        last_scores = None
        lat_best_d, chosen_lat, near = [], [], 0
        for rec in step_episode(sim, agent, ep, default_measures(max_steps=500), 500):
            v = agent.view
            row = {"ep": i, "t": rec.step, "visited": [[float(x) for x in p] for p in agent.visited],
                   "a": int(rec.action), "mode": v.mode, "lm": v.last_mile,
                   "d": rec.measures["distance_to_goal"], "xz": [float(agent.pose.x), float(agent.pose.z)],
                   "target": None if v.target_xz is None else [float(x) for x in v.target_xz]}
            near += rec.measures["distance_to_goal"] < 2.0
            sc = v.scores
            if sc and sc.get("total") is not None and sc is not last_scores and len(sc["total"]):
                last_scores = sc
                nodes = np.asarray(v.nodes_xz)
                k = int(np.argmax(np.where(np.isfinite(sc["total"]), sc["total"], -np.inf)))
                dn = np.linalg.norm(nodes - goal_xz[None], axis=1)
                e = int(np.argmax(sc["exploration"]))
                row.update({"max_expl": float(sc["exploration"][e]), "max_expl_d_goal": float(dn[e]),
                            "max_expl_total": float(sc["total"][e]), "nodes_xz": nodes.round(2).tolist(),
                            "expl": np.round(sc["exploration"], 3).tolist(), "lat": np.round(sc["latent"], 3).tolist()})
                row.update({"n_nodes": len(nodes), "best": k, "best_d_goal": float(dn[k]),
                            "best_scores": {n: float(a[k]) for n, a in sc.items()}})
                if v.heatmap is not None:  # the latent score's heatmap: its smoothed peak, mass near it, error
                    cs = agent.model.cfg.map.cell_size
                    pxz, h = agent._heat_peak(v.heatmap)  # the agent's own peak rule (latent look, end game)
                    cxz = cell_to_map_xz(np.indices(h.shape).transpose(1, 2, 0).astype(np.float64), h.shape[0], cs)
                    dd = np.linalg.norm(cxz - pxz, axis=-1)
                    p_ = h[h > 0]
                    row.update({"peak_d_goal": float(np.linalg.norm(pxz - goal_xz)), "peak_mass1": float(h[dd <= 1.0].sum()),
                                "peak_mass05": float(h[dd <= 0.5].sum()), "heat_max": float(h.max()),
                                "heat_entropy": float(-(p_ * np.log(p_)).sum()), "heat_support": int((h > 0).sum()),
                                "agent_d_goal": float(rec.measures["distance_to_goal"])})
                    g_rc = map_xz_to_cell(goal_xz, h.shape[0], cs).astype(np.float64)
                    n_rc = nearest_observed_cell(agent.map_state.counts, g_rc)  # the nav variant's training target
                    n_xz = cell_to_map_xz(np.asarray(n_rc, np.float64), h.shape[0], cs)
                    pl, _ = agent._heat_peak(loc_scorer(agent.map_state, agent.query))
                    row["loc_peak_d_goal"] = float(np.linalg.norm(pl - goal_xz))
                    row.update({"nav_target_d_goal": float(np.linalg.norm(n_xz - goal_xz)),
                                "peak_d_nav_target": float(np.linalg.norm(pxz - n_xz))})
                if np.any(sc["latent"] > 0):
                    j = int(np.argmax(sc["latent"]))
                    row["lat_best_d_goal"] = float(dn[j])
                    lat_best_d.append(float(dn[j]))
                    chosen_lat.append(float(sc["latent"][k]))
            f.write(json.dumps(row) + "\n")
        f.flush()
        print(i, agent_name, "steps", rec.step, "success", rec.measures["success_nrns"],
              "steps<2m", near, "latent-best node to goal (median m)",
              None if not lat_best_d else round(float(np.median(lat_best_d)), 2),
              "chosen latent (median)", None if not chosen_lat else round(float(np.median(chosen_lat)), 2), flush=True)
