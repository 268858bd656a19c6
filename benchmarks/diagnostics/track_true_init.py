"""F_track's own systematic step error: track each frame starting from the TRUE step (perfect odometry).

On ``N`` val-split trajectories of the tracking benchmark (same scenes, actions and actuation noise as
``python -m rnr_viz.bench tracking --split val``), the mapper is fed the ground-truth step instead of the noisy
odometry, so the tracker starts at the true pose relative to its previous estimate. The tracked step's error per
motion class (forward cm, left cm, dyaw deg; mean = the tracker's own bias, std = its noise) says whether F_track
pulls a correct start away, and which way (e.g. towards the previous pose: shorter steps, smaller turns).

python benchmarks/diagnostics/track_true_init.py [N_TRAJ] [STEPS] [PIXELS] [ITERATIONS] [YAW_SCALE] [OPTIMIZER]

(PIXELS, ITERATIONS, YAW_SCALE, OPTIMIZER (adam | lm): the tracker's, default the shipped ``TrackerConfig``'s.)"""
import math
import sys

import numpy as np
import torch

from rnr_viz.benchmarks.tracking import _actions, _model, _simulator
from rnr_viz.geometry.transforms import wrap_angle
from rnr_viz.model.rnr_map import default_weights_path
from rnr_viz.model.tracker import MOTIONS, TrackedMapper, Tracker, TrackerConfig, motion_class
from rnr_viz.scene.splits import split_seeds

UNITS = np.array([100.0, 100.0, 180.0 / math.pi])  # m, m, rad -> cm, cm, deg


def main() -> None:
    n_traj = int(sys.argv[1]) if len(sys.argv) > 1 else 4
    steps = int(sys.argv[2]) if len(sys.argv) > 2 else 100
    shipped = TrackerConfig()
    cfg = TrackerConfig(pixels=int(sys.argv[3]) if len(sys.argv) > 3 else shipped.pixels,
                        iterations=int(sys.argv[4]) if len(sys.argv) > 4 else shipped.iterations,
                        yaw_scale=float(sys.argv[5]) if len(sys.argv) > 5 else shipped.yaw_scale,
                        optimizer=sys.argv[6] if len(sys.argv) > 6 else shipped.optimizer)
    torch.set_num_threads(2)
    model = _model(str(default_weights_path()))
    scenes = split_seeds("val")
    err = {m: [] for m in MOTIONS}
    for idx in range(n_traj):
        scene_seed = scenes[idx % len(scenes)]
        sim = _simulator(scene_seed, "val")
        sim.reseed([0, scene_seed, idx])
        rng = np.random.default_rng([0, scene_seed, idx])
        obs = sim.reset(sim.sample_navigable_pose(rng, min_clearance=0.3))
        mapper = TrackedMapper(model, Tracker(model, cfg))
        mapper.reset(obs.rgb, obs.depth)
        prev_gt = obs.gt_pose
        for _, action in zip(range(steps - 1), _actions(sim, rng)):
            obs = sim.step(action)
            true = obs.gt_pose.relative_to(prev_gt).to_odometry()
            prev_est = mapper.pose
            est = mapper.step(obs.rgb, obs.depth, true)
            m = motion_class(tuple(obs.odometry))
            if m is not None:
                e = np.asarray(est.relative_to(prev_est).to_odometry()) - np.asarray(true)
                e[2] = wrap_angle(float(e[2]))
                err[m].append(e * UNITS)
            prev_gt = obs.gt_pose
        print(f"trajectory {idx} (scene {scene_seed}) done", flush=True)
    print(f"{n_traj} val trajectories x {steps} steps, {cfg.pixels} pixels, {cfg.iterations} iterations,"
          f" yaw_scale {cfg.yaw_scale}, {cfg.optimizer}, started at the true step; tracked - true step (forward cm, left cm, dyaw deg)")
    for m in MOTIONS:
        a = np.array(err[m]).reshape(-1, 3)
        se = a.std(0) / math.sqrt(max(len(a), 1))
        print(f"  {m:7s} n={len(a):5d} mean {np.round(a.mean(0), 3)} +- {np.round(1.96 * se, 3)} (95 %)"
              f" std {np.round(a.std(0), 3)}")


if __name__ == "__main__":
    main()
