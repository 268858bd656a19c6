"""Features of every STOP of the rnr agent (noise off) with its true distance to the goal (privileged, diagnostic
only), to tune a STOP check on the val split:
``python benchmarks/diagnostics/stop_features.py EPISODES.json.gz WORKER NWORKERS PER_SPLIT OUT.jsonl``.

At the STOP step it logs the verifying match (keypoint inliers / matches / 3-D agreement, or the direct alignment's
cost, overlap, margin, NCC), F_stop's probability, the nav F_loc heatmap mass within 1 m of the goal estimate, and a
render check: the RNR-Map rendered (64 x 64) at the estimated goal camera pose against the goal image, and at the
agent's pose against the current view (the map's own rendering error there, as a reference).
"""
import json
import sys

import numpy as np
import torch

from rnr_viz.eval import EvalConfig, SimulatorPool, prepare_episode
from rnr_viz.geometry.grid import cell_to_map_xz
from rnr_viz.geometry.transforms import Pose2D
from rnr_viz.navigation.render_check import GoalRenderCheck
from rnr_viz.scene.types import Action
from rnr_viz.tasks.episodes import SPLITS, load_episodes
from rnr_viz.tasks.measures import default_measures
from rnr_viz.tasks.runner import step_episode

torch.set_num_threads(1)
path, worker, nworkers, per_split, out = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4]), sys.argv[5]
eps = load_episodes(path)
chosen = []
for s in SPLITS:
    chosen += [e for e in eps if e.split == s][:per_split]
chosen = chosen[worker::nworkers]
cfg = EvalConfig(agent="rnr", episodes=path)
pool = SimulatorPool(cfg)


def render_err(agent, pose: Pose2D, rgb: np.ndarray, depth: np.ndarray) -> dict:
    """The agent's map rendered at ``pose`` against a view: the render check's own measure (64 x 64)."""
    r = GoalRenderCheck(rgb, depth).check(agent.model, agent.map_state, pose)
    return {"psnr": r.psnr, "depth_l1": None if np.isnan(r.depth_l1) else r.depth_l1, "rendered": r.rendered}


with open(out, "w") as f:
    for ep in chosen:
        sim, agent = prepare_episode(ep, cfg, pool)
        calls: dict = {}
        goal_img: dict = {}

        def wrap_kp(orig):
            def est(rgb, depth, **kw):
                r = orig(rgb, depth, **kw)
                calls["kp"] = {"t": agent.t, "ok": r.ok, "matches": r.matches, "inliers": r.inliers,
                               "agree": r.agree_3d, "dist": r.distance if r.ok else None}
                return r
            return est

        def wrap_da(orig):
            def est(gray, depth):
                a = orig(gray, depth)
                calls["da"] = {"t": agent.t, "ok": a.ok, "cost": a.cost, "vis": a.visible, "margin": a.margin,
                               "ncc": a.ncc, "coarse": a.coarse_cost, "dist": a.distance if a.ok else None}
                return a
            return est

        reset = agent.reset

        def patched(episode, goal_rgb, goal_depth):
            reset(episode, goal_rgb, goal_depth)
            goal_img["rgb"], goal_img["depth"] = goal_rgb, goal_depth
            agent.matcher.estimate = wrap_kp(agent.matcher.estimate)
            if agent.aligner is not None:
                agent.aligner.estimate = wrap_da(agent.aligner.estimate)

        agent.reset = patched
        rec = None
        gen = step_episode(sim, agent, ep, default_measures(max_steps=500), 500)
        for rec in gen:
            if rec.action == Action.STOP:
                t = agent.t - 1
                row = {"ep": ep.episode_id, "split": ep.split, "t": rec.step, "d": rec.measures["distance_to_goal"],
                       "p": agent.view.stop_prob, "rejected": len(agent.rejected),
                       "kp": calls.get("kp") if calls.get("kp", {}).get("t") == t else None,
                       "da": calls.get("da") if calls.get("da", {}).get("t") == t else None}
                if agent.goal_est is not None and agent.goal_yaw is not None:
                    gp = Pose2D(float(agent.goal_est[0]), float(agent.goal_est[1]), float(agent.goal_yaw))
                    row["render_goal"] = render_err(agent, gp, goal_img["rgb"], goal_img["depth"])
                    row["render_cur"] = render_err(agent, agent.pose, rec.obs.rgb, rec.obs.depth)
                    if agent.latent_score_fn is not None:
                        heat = agent.latent_score_fn(agent.map_state, agent.query)
                        n = heat.shape[0]
                        xz = cell_to_map_xz(np.indices(heat.shape).transpose(1, 2, 0), n, agent.model.cfg.map.cell_size)
                        near = np.linalg.norm(xz - agent.goal_est, axis=-1) <= 1.0
                        row["heat_mass"] = float(heat[near].sum())
                        row["heat_peak_dist"] = float(np.linalg.norm(
                            xz.reshape(-1, 2)[int(np.argmax(heat))] - agent.goal_est))
                f.write(json.dumps(row) + "\n")
        f.write(json.dumps({"ep": ep.episode_id, "split": ep.split, "final": True, "steps": rec.step,
                            "success": rec.measures["success_habitat"], "d": rec.measures["distance_to_goal"]}) + "\n")
        f.flush()
        print(ep.episode_id, rec.step, rec.measures["success_habitat"], flush=True)
