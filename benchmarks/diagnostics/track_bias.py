"""Systematic per-motion errors of odometry and of F_track, and the oracle-calibrated odometry, from a run's parts.

For every step of every saved trajectory (``python -m rnr_viz.bench tracking --parts-dir``): the step's motion class
from the reported odometry (``rnr_viz.model.tracker.motion_class``: forward / left / right), and in the previous
pose's agent frame (forward cm, left cm, dyaw deg) the odometry's error (reported - true) and the tracked step's
error (tracked - true). Prints their means (the systematic part) and standard deviations (the random part) per
class, and the ATE of raw, oracle-calibrated (``oracle_calibrated``: the sensor model's mean taken off each step) and
tracked poses.

python benchmarks/diagnostics/track_bias.py PARTS_DIR KEY"""
import math
import sys
from pathlib import Path

import numpy as np

from rnr_viz.benchmarks._locbench import ate
from rnr_viz.benchmarks.tracking import load_part, oracle_calibrated, relative_steps
from rnr_viz.geometry.transforms import wrap_angle
from rnr_viz.model.tracker import MOTIONS, motion_class
from rnr_viz.scene.noise import odometry_bias

UNITS = np.array([100.0, 100.0, 180.0 / math.pi])  # m, m, rad -> cm, cm, deg


def main() -> None:
    parts, key = Path(sys.argv[1]), sys.argv[2]
    odo_err = {m: [] for m in MOTIONS}
    trk_err = {m: [] for m in MOTIONS}
    ates = []
    bias = odometry_bias()
    for f in sorted((parts / key).glob("traj_*.npz")):
        d = load_part(parts, key, int(f.stem[5:]))
        for rep, true, est in zip(relative_steps(d["raw"]), relative_steps(d["gt"]), relative_steps(d["est"])):
            m = motion_class(tuple(rep))
            if m is None:
                continue
            for store, v in ((odo_err, rep - true), (trk_err, est - true)):
                v[2] = wrap_angle(float(v[2]))
                store[m].append(v * UNITS)
        ates.append([ate(d["raw"], d["gt"])["ate_m"], ate(oracle_calibrated(d["raw"], bias), d["gt"])["ate_m"],
                     ate(d["est"], d["gt"])["ate_m"]])
    print(f"{len(ates)} trajectories; per-step errors in the previous pose's frame (forward cm, left cm, dyaw deg)")
    for m in MOTIONS:
        for name, store in (("odometry", odo_err), ("tracked", trk_err)):
            e = np.asarray(store[m])
            print(f"  {m:7s} {name:8s} n={len(e):5d} mean {np.round(e.mean(0), 3)} std {np.round(e.std(0), 3)}")
    a = np.mean(ates, 0)
    print(f"ATE m: raw {a[0]:.3f}, oracle-calibrated odometry {a[1]:.3f}, tracked {a[2]:.3f} "
          f"(ratios to raw {a[1] / a[0]:.3f}, {a[2] / a[0]:.3f})")


if __name__ == "__main__":
    main()
