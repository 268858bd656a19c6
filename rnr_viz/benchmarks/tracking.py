"""Benchmark of camera tracking F_track + mapping (paper supp. D.1, Table loc_exp (a)) against raw odometry.

Trajectories in the test scenes with ANS actuation and odometry noise on: the agent walks a shortest-path follower
to a chain of random goals (as ``training.data.record_trajectory``; the follower reads the true pose only to choose
actions). Estimates are in the map frame anchored at the first pose: raw = composed noisy odometry; tracked =
:class:`rnr_viz.model.tracker.TrackedMapper` (odometry -> F_track -> F_map). Metrics per trajectory, averaged: ATE
RMSE unaligned and after rigid 2-D (Horn / Umeyama) alignment, heading RMSE; time per step of tracking + mapping.
``python -m rnr_viz.bench tracking [--trajectories 100 --steps 300 --workers 2]`` (workers run 1 torch thread each).
With ``--parts-dir DIR`` every finished trajectory is saved to ``DIR/traj_XXXX.npz`` beside the run's configuration;
a rerun with the same configuration loads them and runs only the missing ones (an interrupted run resumes).
"""

import argparse
import contextlib
import functools
import hashlib
import json
import math
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict
from pathlib import Path

import cv2
import numpy as np
import torch

from rnr_viz.benchmarks._locbench import FIG_DIR, ate
from rnr_viz.benchmarks.common import format_table, git_sha, save_results
from rnr_viz.geometry.transforms import Pose2D
from rnr_viz.model.rnr_map import default_weights_path, load_checkpoint
from rnr_viz.model.tracker import TrackedMapper, Tracker, TrackerConfig, motion_class
from rnr_viz.scene.noise import odometry_bias
from rnr_viz.scene.types import Action


@functools.lru_cache(maxsize=1)
def _model(path: str):
    return load_checkpoint(path)


@functools.lru_cache(maxsize=2)
def _simulator(scene_seed: int, split: str = "test"):
    from rnr_viz.scene.mesh_io import load_scene
    from rnr_viz.scene.simulator import SimConfig, Simulator
    from rnr_viz.scene.splits import scene_path

    cfg = SimConfig(actuation_noise=True, odometry_noise=True)
    return Simulator(load_scene(scene_path(split, scene_seed)), cfg)


def _actions(sim, rng: np.random.Generator):
    """Endless actions of the random goal-chain walk."""
    from rnr_viz.navigation.shortest_path import ShortestPathFollower
    from rnr_viz.training.data import TrajectoryConfig, _next_goal

    tcfg = TrajectoryConfig()
    while True:
        goal = _next_goal(sim, rng, tcfg)
        if goal is None:
            yield from [Action.TURN_LEFT] * 6
            continue
        follower = ShortestPathFollower(sim.nav_grid, goal)
        for _ in range(200):
            a = follower.next_action(sim.pose)
            if a == Action.STOP:
                break
            yield a


def run_trajectory(job: tuple[int, int, int, dict, str, int, int, str]) -> dict:
    """One noisy trajectory: GT, raw-odometry and tracked map-frame poses and per-step times."""
    scene_seed, idx, steps, tcfg, ae_path, seed, threads, split = job
    torch.set_num_threads(threads)
    model, sim = _model(ae_path), _simulator(scene_seed, split)
    sim.reseed([seed, scene_seed, idx])
    rng = np.random.default_rng([seed, scene_seed, idx])
    obs = sim.reset(sim.sample_navigable_pose(rng, min_clearance=0.3))
    gt0 = obs.gt_pose
    mapper = TrackedMapper(model, Tracker(model, TrackerConfig(**tcfg)))
    mapper.reset(obs.rgb, obs.depth)
    odo = Pose2D.identity()
    gt, raw, est, ms, skipped = [np.zeros(3)], [np.zeros(3)], [np.zeros(3)], [], 0
    for _, action in zip(range(steps - 1), _actions(sim, rng)):
        obs = sim.step(action)
        odo = odo.compose(Pose2D.from_odometry(*obs.odometry))
        t0 = time.perf_counter()
        p = mapper.step(obs.rgb, obs.depth, obs.odometry)
        ms.append((time.perf_counter() - t0) * 1e3)
        skipped += int(mapper.last_info is None or mapper.last_info.skipped)
        gt.append(obs.gt_pose.relative_to(gt0).as_array())
        raw.append(odo.as_array())
        est.append(p.as_array())
    return {"scene": scene_seed, "idx": idx, "gt": np.stack(gt), "raw": np.stack(raw), "est": np.stack(est),
            "ms": ms, "skipped": skipped}


LATER_OPTIONS: dict[str, object] = {"trim": 0.0, "self_calibrate": False, "calib_prior_steps": 5.0,
                                    "calib_motions": ("forward", "left", "right"),
                                    "calib_axes": ("forward", "left", "yaw"),
                                    "lr_schedule": "constant", "select": "best", "tail": 5,
                                    "agent_frame": False, "side_scale": 1.0, "adam_betas": TrackerConfig.adam_betas,
                                    "optimizer": "adam", "fd_step": TrackerConfig.fd_step,
                                    "lm_damping": TrackerConfig.lm_damping, "lm_max_step": TrackerConfig.lm_max_step,
                                    "irls_eps": TrackerConfig.irls_eps}
"""TrackerConfig fields added after tracking parts were first saved, with their defaults."""


def relative_steps(poses: np.ndarray) -> np.ndarray:
    """(L, 3) map-frame poses -> (L - 1, 3) steps (forward m, left m, dyaw rad) in each previous pose's frame."""
    ps = [Pose2D(*map(float, p)) for p in poses]
    return np.array([b.relative_to(a).to_odometry() for a, b in zip(ps[:-1], ps[1:])]).reshape(-1, 3)


def oracle_calibrated(raw: np.ndarray, bias: dict[str, np.ndarray]) -> np.ndarray:
    """(L, 3) composed odometry with each reported step's mean error (``odometry_bias``, by the step's
    :func:`motion_class`) taken off: what an odometry calibrated offline against the noise model would report."""
    out, pose = [raw[0].copy()], Pose2D(*raw[0])
    for rep in relative_steps(raw):
        m = motion_class(tuple(rep))
        step = rep - bias[m] if m is not None else rep
        pose = pose.compose(Pose2D.from_odometry(*(float(v) for v in step)))
        out.append(pose.as_array())
    return np.stack(out)


def _config_key(tcfg: dict, ae_path: str, steps: int, seed: int, split: str = "test") -> str:
    """Hash of everything that decides a trajectory's result (the weights by content, not by path)."""
    # options added later are left out at their default, so parts saved before they existed still load
    tcfg = {k: v for k, v in tcfg.items() if not (k in LATER_OPTIONS and v == LATER_OPTIONS[k])}
    cfg = {"tracker": tcfg, "steps": steps, "seed": seed}
    if split != "test":  # the test split's key stays what it was before the option existed
        cfg["split"] = split
    h = hashlib.sha256(json.dumps(cfg, sort_keys=True).encode())
    h.update(Path(ae_path).read_bytes())
    return h.hexdigest()[:16]


def _part_path(parts_dir: Path, key: str, idx: int) -> Path:
    return parts_dir / key / f"traj_{idx:04d}.npz"


def save_part(parts_dir: Path, key: str, r: dict) -> None:
    path = _part_path(parts_dir, key, r["idx"])
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp.npz")
    np.savez(tmp, scene=r["scene"], idx=r["idx"], gt=r["gt"], raw=r["raw"], est=r["est"],
             ms=np.asarray(r["ms"]), skipped=r["skipped"])
    tmp.replace(path)  # atomic: a killed run never leaves a half-written part


def load_part(parts_dir: Path, key: str, idx: int) -> dict | None:
    path = _part_path(parts_dir, key, idx)
    if not path.exists():
        return None
    with np.load(path) as z:
        return {"scene": int(z["scene"]), "idx": int(z["idx"]), "gt": z["gt"], "raw": z["raw"], "est": z["est"],
                "ms": z["ms"].tolist(), "skipped": int(z["skipped"])}


def trajectory_figure(results: list[dict], path: Path, n: int = 3, size: int = 320) -> Path:
    """GT (green), raw odometry (red) and tracked (blue) paths of the first n trajectories, one panel each."""
    panels = []
    for r in results[:n]:
        pts = np.concatenate([r["gt"][:, :2], r["raw"][:, :2], r["est"][:, :2]])
        lo, hi = pts.min(0) - 0.5, pts.max(0) + 0.5
        s = (size - 20) / float(max(hi - lo))
        img = np.full((size, size, 3), 255, np.uint8)
        for key, col in (("gt", (0, 160, 0)), ("raw", (0, 0, 220)), ("est", (220, 90, 0))):
            p = ((r[key][:, :2] - lo) * s + 10).astype(np.int32)
            cv2.polylines(img, [p], False, col, 1, cv2.LINE_AA)
        m = ate(r["est"], r["gt"])["ate_m"], ate(r["raw"], r["gt"])["ate_m"]
        cv2.putText(img, f"ATE tracked {m[0]:.2f} m, odometry {m[1]:.2f} m", (6, 14), cv2.FONT_HERSHEY_SIMPLEX,
                    0.4, (0, 0, 0), 1)
        panels.append(img)
    fig = np.concatenate(panels, 1) if panels else np.zeros((size, size, 3), np.uint8)
    path.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(path), fig)
    return path


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(prog="python -m rnr_viz.bench tracking")
    ap.add_argument("--trajectories", type=int, default=100)
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--pixels", type=int, default=TrackerConfig.pixels)
    ap.add_argument("--iterations", type=int, default=TrackerConfig.iterations)
    ap.add_argument("--lr", type=float, default=TrackerConfig.lr)
    ap.add_argument("--yaw-scale", type=float, default=TrackerConfig.yaw_scale)
    ap.add_argument("--observed-only", action=argparse.BooleanOptionalAction, default=TrackerConfig.observed_only,
                    help="sample only pixels that back-project into observed cells")
    ap.add_argument("--yaw-scan", type=float, nargs="*", default=list(TrackerConfig.yaw_scan_deg),
                    help="yaw offsets (deg, both signs) tried without gradients before Adam")
    ap.add_argument("--w-depth", type=float, default=TrackerConfig.w_depth, help="weight of L1(depth / 10)")
    ap.add_argument("--edge-frac", type=float, default=TrackerConfig.edge_frac,
                    help="fraction of the pixels sampled from high-gradient pixels")
    ap.add_argument("--edge-quantile", type=float, default=TrackerConfig.edge_quantile,
                    help="share of the valid pixels counted as high-gradient")
    ap.add_argument("--blend", type=float, default=TrackerConfig.blend, help="damping of the correction")
    ap.add_argument("--min-gain", type=float, default=TrackerConfig.min_gain,
                    help="keep the odometry pose unless the loss falls by this fraction")
    ap.add_argument("--trim", type=float, default=TrackerConfig.trim,
                    help="share of the highest-residual pixels left out of the loss (trimmed L1)")
    ap.add_argument("--self-calibrate", action=argparse.BooleanOptionalAction, default=TrackerConfig.self_calibrate,
                    help="learn the odometry's per-motion bias online from F_track's corrections")
    ap.add_argument("--calib-prior-steps", type=float, default=TrackerConfig.calib_prior_steps,
                    help="shrinkage of the learned odometry bias (pseudo-steps at zero)")
    ap.add_argument("--calib-motions", nargs="+", choices=["forward", "left", "right"],
                    default=list(TrackerConfig.calib_motions), help="motion classes the self-calibration corrects")
    ap.add_argument("--calib-axes", nargs="+", choices=["forward", "left", "yaw"],
                    default=list(TrackerConfig.calib_axes), help="step components the self-calibration corrects")
    ap.add_argument("--lr-schedule", choices=["constant", "cosine"], default=TrackerConfig.lr_schedule,
                    help="Adam step size over the iterations")
    ap.add_argument("--select", choices=["best", "tail_mean"], default=TrackerConfig.select,
                    help="pose kept per frame: the lowest-loss iterate or the mean of the last --tail iterates")
    ap.add_argument("--tail", type=int, default=TrackerConfig.tail, help="iterates averaged by --select tail_mean")
    ap.add_argument("--agent-frame", action=argparse.BooleanOptionalAction, default=TrackerConfig.agent_frame,
                    help="optimise the translation as (forward, left) of the odometry pose instead of map (x, z)")
    ap.add_argument("--side-scale", type=float, default=TrackerConfig.side_scale,
                    help="with --agent-frame: sideways step scale")
    ap.add_argument("--adam-betas", type=float, nargs=2, default=list(TrackerConfig.adam_betas),
                    help="Adam's moment decay rates")
    ap.add_argument("--optimizer", choices=["adam", "lm"], default=TrackerConfig.optimizer,
                    help="pose optimiser: Adam (paper) or Levenberg-Marquardt (IRLS on the L1 loss)")
    ap.add_argument("--lm-damping", type=float, default=TrackerConfig.lm_damping, help="initial LM damping")
    ap.add_argument("--fd-step", type=float, nargs=3, metavar=("X_M", "Z_M", "YAW_DEG"),
                    default=[*TrackerConfig.fd_step[:2], math.degrees(TrackerConfig.fd_step[2])],
                    help="forward-difference step of the LM Jacobian")
    ap.add_argument("--threads", type=int, default=1, help="torch threads per worker")
    ap.add_argument("--autoencoder", default="")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--split", choices=["train", "val", "test"], default="test",
                    help="scenes the trajectories walk (tune tracker settings on val, report on test)")
    ap.add_argument("--results-dir", default=None)
    ap.add_argument("--figure-dir", default=str(FIG_DIR))
    ap.add_argument("--parts-dir", default="", help="save / resume finished trajectories here (empty: off)")
    a = ap.parse_args(argv)
    from rnr_viz.scene.splits import split_seeds

    ae = a.autoencoder or str(default_weights_path())
    tcfg = asdict(TrackerConfig(pixels=a.pixels, iterations=a.iterations, lr=a.lr, yaw_scale=a.yaw_scale,
                                      observed_only=a.observed_only, yaw_scan_deg=tuple(a.yaw_scan),
                                      w_depth=a.w_depth, edge_frac=a.edge_frac, edge_quantile=a.edge_quantile, blend=a.blend,
                                      min_gain=a.min_gain, trim=a.trim, self_calibrate=a.self_calibrate,
                                      calib_prior_steps=a.calib_prior_steps,
                                      calib_motions=tuple(a.calib_motions), calib_axes=tuple(a.calib_axes),
                                      lr_schedule=a.lr_schedule, select=a.select, tail=a.tail,
                                      agent_frame=a.agent_frame, side_scale=a.side_scale,
                                      adam_betas=(a.adam_betas[0], a.adam_betas[1]),
                                      optimizer=a.optimizer, lm_damping=a.lm_damping,
                                      fd_step=(a.fd_step[0], a.fd_step[1], math.radians(a.fd_step[2]))))
    scenes = split_seeds(a.split)
    jobs = [(scenes[i % len(scenes)], i, a.steps, tcfg, ae, a.seed, a.threads, a.split) for i in range(a.trajectories)]
    jobs.sort(key=lambda j: j[0])  # a worker reuses its simulator for consecutive jobs of one scene
    t0, git_start = time.perf_counter(), git_sha()
    parts = Path(a.parts_dir) if a.parts_dir else None
    key = _config_key(tcfg, ae, a.steps, a.seed, a.split) if parts else ""
    res = [r for r in (load_part(parts, key, j[1]) for j in jobs) if r is not None] if parts else []
    done = {r["idx"] for r in res}
    todo = [j for j in jobs if j[1] not in done]
    if parts:
        print(f"tracking: {len(done)} trajectories loaded from {parts / key}, {len(todo)} to run", flush=True)
    with ProcessPoolExecutor(a.workers) if a.workers > 1 else contextlib.nullcontext() as pool:
        for r in (pool.map if pool is not None else map)(run_trajectory, todo):
            res.append(r)
            if parts:
                save_part(parts, key, r)
            print(f"tracking: {len(res)}/{len(jobs)} trajectories ({time.perf_counter() - t0:.0f} s)", flush=True)
    res.sort(key=lambda r: r["idx"])
    bias = odometry_bias()
    for r in res:
        r["oracle"] = oracle_calibrated(r["raw"], bias)
    rows = []
    for name, key in (("raw odometry", "raw"), ("odometry - noise-model mean (oracle calibration)", "oracle"),
                      ("F_track + mapping", "est")):
        m = [ate(r[key], r["gt"]) for r in res]
        row = {"method": name, "trajectories": len(res), "steps": a.steps,
               **{k: float(np.mean([x[k] for x in m])) for k in m[0]}}
        if key == "est":
            ms = np.concatenate([r["ms"] for r in res])
            row.update(ms_per_step=float(np.median(ms)), hz=1e3 / float(np.median(ms)),
                       skipped_frac=float(sum(r["skipped"] for r in res) / max(1, len(ms))))
        rows.append(row)
    fig = trajectory_figure(res, Path(a.figure_dir) / "tracking.png")
    table = format_table(rows, ["method", "trajectories", "steps", "ate_m", "ate_aligned_m", "heading_rmse_deg",
                                "ms_per_step", "hz", "skipped_frac"])
    save_results("tracking", {**vars(a), "tracker": tcfg, "wall_s": time.perf_counter() - t0, "figure": str(fig),
                              "resumed_trajectories": len(done)},
                 rows, table, a.results_dir, git_start=git_start)
    return {"rows": rows}
