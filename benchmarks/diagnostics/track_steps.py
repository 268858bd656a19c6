"""Per-step size of F_track's corrections against the odometry's per-step errors, from a tracking run's parts.

For every step t of every saved trajectory (``--parts-dir`` parts: gt / raw / est poses, map frame): the relative
motion ``T_{t-1}^-1 T_t`` of the estimate, of the raw odometry and of the ground truth. The tracker's correction is
the estimate's relative motion minus the odometry's (translation norm, |yaw| difference); the odometry's per-step error
is the odometry's relative motion minus the ground truth's. Prints the median and 90th percentile of each, and the
odometry's mean signed yaw error per step (its drift rate).

python benchmarks/diagnostics/track_steps.py PARTS_DIR KEY"""
import sys
from pathlib import Path

import numpy as np

from rnr_viz.benchmarks.tracking import load_part
from rnr_viz.geometry.transforms import Pose2D, wrap_angle


def relative_motions(poses: np.ndarray) -> np.ndarray:
    """(T, 3) map-frame poses -> (T - 1, 3) per-step motions (x, z, yaw) in the previous pose's frame."""
    ps = [Pose2D(*map(float, p)) for p in poses]
    return np.array([b.relative_to(a).as_array() for a, b in zip(ps[:-1], ps[1:])])


def main() -> None:
    parts, key = Path(sys.argv[1]), sys.argv[2]
    corr_t, corr_y, odo_t, odo_y, odo_y_signed = [], [], [], [], []
    files = sorted((parts / key).glob("traj_*.npz"))
    for f in files:
        d = load_part(parts, key, int(f.stem[5:]))  # the benchmark's own reader, as track_paired.py uses
        est, raw, gt = (relative_motions(d[k]) for k in ("est", "raw", "gt"))
        corr_t.append(np.linalg.norm(est[:, :2] - raw[:, :2], axis=1))
        corr_y.append(np.abs([wrap_angle(a) for a in est[:, 2] - raw[:, 2]]))
        odo_t.append(np.linalg.norm(raw[:, :2] - gt[:, :2], axis=1))
        dy = np.array([wrap_angle(a) for a in raw[:, 2] - gt[:, 2]])
        odo_y.append(np.abs(dy))
        odo_y_signed.append(dy)
    cat = np.concatenate
    print(f"{len(files)} trajectories, {sum(len(c) for c in corr_t)} steps ({parts / key})")
    for name, v, unit, k in (("F_track correction, translation", cat(corr_t), "m", 1.0),
                             ("odometry error, translation", cat(odo_t), "m", 1.0),
                             ("F_track correction, |yaw|", cat(corr_y), "deg", np.degrees(1.0)),
                             ("odometry error, |yaw|", cat(odo_y), "deg", np.degrees(1.0))):
        p50, p90 = np.percentile(v * k, [50, 90])
        print(f"{name:34s} median {p50:.4f} {unit}, p90 {p90:.4f} {unit}")
    print(f"odometry yaw drift: mean signed error {np.degrees(cat(odo_y_signed).mean()):+.4f} deg per step")


if __name__ == "__main__":
    main()
