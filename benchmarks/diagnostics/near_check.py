"""Distributions of the near-identity check statistics: true near-goal views vs wrong near-identity estimates."""
import json, math, sys, zlib
import numpy as np
from rnr_viz.eval import EvalConfig, SimulatorPool
from rnr_viz.tasks.episodes import load_episodes
from rnr_viz.navigation.last_mile import GoalMatcher, LastMileConfig, solve_goal_pose, agreement_3d, warped_difference, _gray
from rnr_viz.geometry.camera import Intrinsics
from rnr_viz.geometry.transforms import Pose2D

eps = load_episodes("episodes/test.json.gz")
rng = np.random.default_rng(int(sys.argv[1]))
sel = [eps[i] for i in rng.choice(len(eps), int(sys.argv[2]), replace=False)]
pool = SimulatorPool(EvalConfig(agent="rnr"))
cfg = LastMileConfig()
out = open(sys.argv[3], "w")
for ep in sel:
    sim = pool.get(ep.scene_id)
    grgb, gdep = sim.observe(ep.goal)
    K = Intrinsics.from_hfov(*grgb.shape[:2])
    m = GoalMatcher(grgb, K, cfg, gdep)
    ggray = _gray(grgb, 1.0).astype(np.float32)
    poses = []
    for _ in range(12):
        r, a = rng.uniform(0.0, 0.5), rng.uniform(0, 2 * math.pi)
        poses.append(("near", Pose2D(ep.goal.x + r * math.cos(a), ep.goal.z + r * math.sin(a), ep.goal.yaw + math.radians(rng.uniform(-14, 14)))))
    for _ in range(150):
        poses.append(("far", sim.sample_navigable_pose(rng)))
    for kind, p in poses:
        d_true = float(np.hypot(p.x - ep.goal.x, p.z - ep.goal.z))
        if kind == "far" and d_true < 1.5:
            continue
        if kind == "near" and not sim.is_navigable(p.xz):
            continue
        rgb, dep = sim.observe(p)
        cu, gu = m.match(rgb)
        res = solve_goal_pose(cu, gu, dep, K, cfg)
        if not res.ok:
            continue
        res.agree_3d = agreement_3d(res, cu, gu, dep, gdep, K, cfg.max_3d_residual)
        need = max(cfg.min_inliers, math.ceil(cfg.min_agree_fraction * res.inliers))
        if res.agree_3d < need or res.distance >= cfg.near_distance:
            continue
        ang = math.degrees(math.acos(max(-1.0, min(1.0, (float(np.trace(res.R_goal_cur)) - 1.0) / 2.0))))
        if ang >= cfg.near_angle_deg:
            continue
        g = _gray(rgb, 1.0).astype(np.float32)
        raw = float(np.abs(g - ggray).mean())
        wd, frac = warped_difference(res, g, dep, ggray, gdep, K)
        out.write(json.dumps({"ep": ep.episode_id, "kind": kind, "d_true": d_true, "d_est": res.distance,
                              "ang": ang, "raw": raw, "warped": wd, "frac": frac, "inl": res.inliers, "tilt": math.degrees(math.acos(max(-1.0, min(1.0, float(res.R_goal_cur[1, 1]))))), "cam_y": float(res.goal_cam[1])}) + "\n")
        out.flush()
