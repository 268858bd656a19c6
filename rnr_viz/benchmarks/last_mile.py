"""Benchmark of the last mile's goal estimate on rendered pairs: keypoints + PnP (``rnr_viz.navigation.last_mile``)
and the direct planar alignment fallback (``rnr_viz.navigation.direct_align``).

``python -m rnr_viz.bench last_mile [--scenes 4 --pairs-per-scene 40]``: in val-split apartments, a random goal camera
and a current camera 0.3-1.5 m behind it (lateral +-0.4 m, yaw +-25 deg); per matcher setting: how many estimates
are accepted, how many land within 0.5 m of the true goal ("good"), the median error, and ms per estimate. The
same settings on negatives (each goal against a current view of the same apartment from a camera >= 2.5 m from the
goal; an accepted estimate within 0.5 m of the goal is a correct one made from afar): ``neg_false_accepts``.
"""

import time
from dataclasses import dataclass, replace

import numpy as np

from rnr_viz.benchmarks.common import format_table, save_results


@dataclass(frozen=True)
class LastMileBenchConfig:
    """Pairs to sample."""

    scenes: int = 4
    """Val-split apartments used."""
    pairs_per_scene: int = 40
    """View/goal pairs per apartment."""
    seed: int = 0
    """Pair sampling seed."""


def _pairs(cfg: LastMileBenchConfig) -> list[tuple]:
    from rnr_viz.geometry.transforms import Pose2D
    from rnr_viz.scene.mesh_io import load_scene
    from rnr_viz.scene.simulator import SimConfig, Simulator
    from rnr_viz.scene.splits import scene_path, split_seeds

    rng = np.random.default_rng(cfg.seed)
    out = []
    for seed in split_seeds("val")[: cfg.scenes]:
        sim = Simulator(load_scene(scene_path("val", seed)), SimConfig())
        n = 0
        while n < cfg.pairs_per_scene:
            g = sim.sample_navigable_pose(rng, min_clearance=0.3)
            local = np.array([rng.uniform(-0.4, 0.4), rng.uniform(0.3, 1.5)])  # +z = behind the goal camera
            cxz = g.apply(local)
            if not sim.is_navigable(cxz):
                continue
            c = Pose2D(float(cxz[0]), float(cxz[1]), g.yaw + np.radians(rng.uniform(-25, 25)))
            out.append((*sim.observe(g), *sim.observe(c), c, g))
            n += 1
    return out


def _negatives(pairs: list[tuple], per_scene: int, seed: int) -> list[tuple]:
    """Each goal with the current view of a pair (same apartment) whose camera is >= 2.5 m from that goal."""
    rng = np.random.default_rng(seed + 1)
    out = []
    for i, (g_rgb, g_depth, _, _, _, g) in enumerate(pairs):
        blk = (i // per_scene) * per_scene
        far = [j for j in range(blk, blk + per_scene) if np.linalg.norm(pairs[j][4].xz - g.xz) >= 2.5]
        if far:
            j = int(rng.choice(far))
            out.append((g_rgb, g_depth, pairs[j][2], pairs[j][3], pairs[j][4], g))
    return out


def _estimates(pairs: list[tuple], lm_cfg, use_goal_depth: bool, direct) -> tuple[list[float], list[float]]:
    """Errors (m) of the accepted estimates and ms per estimate; ``direct``: None (keypoints only), "only" or
    "fallback" (keypoints, else direct alignment: the agent's last mile)."""
    from rnr_viz.geometry.camera import Intrinsics
    from rnr_viz.navigation.direct_align import DirectAligner, gray_image
    from rnr_viz.navigation.last_mile import GoalMatcher, goal_in_map

    K = Intrinsics.from_hfov(*pairs[0][0].shape[:2])
    errs, ms = [], []
    for g_rgb, g_depth, c_rgb, c_depth, c, g in pairs:
        m = GoalMatcher(g_rgb, K, lm_cfg, g_depth if use_goal_depth else None)
        al = DirectAligner(gray_image(g_rgb), g_depth, K) if direct else None
        t0 = time.perf_counter()
        r = m.estimate(c_rgb, c_depth) if direct != "only" else None
        if al is not None and (r is None or not r.ok):
            r = al.estimate(gray_image(c_rgb), c_depth)
        ms.append((time.perf_counter() - t0) * 1e3)
        if r.ok:
            errs.append(float(np.linalg.norm(goal_in_map(r, c) - g.xz)))
    return errs, ms


def _run(pairs: list[tuple], negatives: list[tuple], lm_cfg, use_goal_depth: bool, direct=None) -> dict[str, float]:
    errs, ms = _estimates(pairs, lm_cfg, use_goal_depth, direct)
    e = np.asarray(errs)
    ne = np.asarray(_estimates(negatives, lm_cfg, use_goal_depth, direct)[0]) if negatives else np.zeros(0)
    return {"pairs": len(pairs), "accepted": len(e), "good_0.5m": int((e < 0.5).sum()),
            "false_accepts": int((e >= 0.5).sum()), "median_error_m": float(np.median(e)) if len(e) else float("nan"),
            "ms_median": float(np.median(ms)), "negatives": len(negatives), "neg_accepted": len(ne),
            "neg_false_accepts": int((ne >= 0.5).sum())}


def main(argv: list[str] | None = None) -> dict:
    import tyro

    from rnr_viz.navigation.last_mile import LastMileConfig

    cfg = tyro.cli(LastMileBenchConfig, args=argv, prog="python -m rnr_viz.bench last_mile")
    pairs = _pairs(cfg)
    negatives = _negatives(pairs, cfg.pairs_per_scene, cfg.seed)
    base = LastMileConfig()
    old = replace(base, ratio=0.8, contrast_threshold=0.04, n_features=500)
    no_dc = replace(base, min_depth_consistency=0.0)
    settings = {"previous (SIFT ct 0.04, ratio 0.8, no 3-D check)": (old, False, None),
                "SIFT ct 0.01, ratio 0.85, no 3-D check": (base, False, None),
                "keypoints: SIFT ct 0.01, ratio 0.85, 3-D check, no depth consistency": (no_dc, True, None),
                "keypoints: SIFT ct 0.01, ratio 0.85, 3-D check + depth consistency": (base, True, None),
                "relaxed (F_loc-corroborated looks): 12 matches / 12 inliers, 3-D check + depth consistency":
                    (replace(base, min_matches=12, min_inliers=12), True, None),
                "8 matches / 8 inliers, 3-D check + depth consistency":
                    (replace(base, min_matches=8, min_inliers=8), True, None),
                "direct planar alignment alone": (base, True, "only"),
                "keypoints (no depth consistency), else direct alignment": (no_dc, True, "fallback"),
                "default (the agent's): keypoints, else direct alignment": (base, True, "fallback")}
    rows = {name: _run(pairs, negatives, c, d, direct) for name, (c, d, direct) in settings.items()}
    table = format_table([{"setting": k, **v} for k, v in rows.items()])
    save_results("last_mile", dict(cfg.__dict__), rows, table)
    return rows
