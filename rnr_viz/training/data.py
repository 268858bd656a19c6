"""Training data for the RNR-Map networks: random navigation trajectories in the train-split scenes.

The paper (supp. B) collects 200 random navigation trajectories per Gibson scene, samples a subset of frames of one
trajectory, normalises their poses to the first frame of the subset and embeds them into one map. Here a trajectory is
recorded in our simulator (noise off) by walking a shortest-path follower to a chain of random goal points, with a few
in-place look-arounds; every step's RGB-D and ground-truth pose is kept. Trajectories are cached per scene as
``<root>/<split>/apt_<seed>/{rgb,depth,pose}.npy`` (uint8 / float16 / float32) so training reads them memory-mapped.

CLI: ``python -m rnr_viz.training.data --split train --trajectories 8 --steps 60 [--limit N] [--workers 2]``.
"""

import argparse
import json
import math
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
from jaxtyping import Float, UInt8

from rnr_viz.geometry.transforms import Pose2D
from rnr_viz.scene.types import Action
from rnr_viz.training.common import Batch

DEFAULT_ROOT = Path("cache/trajectories")


@dataclass(frozen=True)
class TrajectoryConfig:
    """How trajectories are recorded."""

    trajectories: int = 8
    """Trajectories per scene."""
    steps: int = 60
    """Frames per trajectory."""
    min_goal_distance: float = 2.0
    """Minimum geodesic distance of each random goal point, metres."""
    max_goal_distance: float = 8.0
    """Maximum geodesic distance of each random goal point, metres."""
    look_around_prob: float = 0.25
    """Probability of a look-around (3-9 turns in place) when a goal point is reached."""
    image_hw: tuple[int, int] = (128, 128)
    """Observation size (H, W), pixels."""
    seed: int = 0
    """Seed of the recording (combined with the scene seed)."""


@dataclass
class Trajectories:
    """T trajectories of L frames of one scene (world-frame ground-truth poses)."""

    rgb: UInt8[np.ndarray, "T L H W 3"]
    depth: Float[np.ndarray, "T L H W"]
    """z-depth, metres (float16 on disk)."""
    pose: Float[np.ndarray, "T L 3"]
    """(x, z, yaw) in the world frame."""


def _next_goal(sim, rng: np.random.Generator, cfg: TrajectoryConfig) -> np.ndarray | None:
    for _ in range(30):
        goal = sim.sample_navigable_pose(rng, min_clearance=0.25).xz
        d = sim.geodesic_distance(sim.pose.xz, goal)
        if cfg.min_goal_distance <= d <= cfg.max_goal_distance:
            return goal
    return None


def record_trajectory(sim, rng: np.random.Generator, cfg: TrajectoryConfig) -> tuple[list, list, list]:
    """One random navigation trajectory of ``cfg.steps`` frames from a random start (noise must be off)."""
    from rnr_viz.navigation.shortest_path import ShortestPathFollower

    obs = sim.reset(sim.sample_navigable_pose(rng, min_clearance=0.3))
    rgbs, depths, poses = [obs.rgb], [obs.depth], [obs.gt_pose.as_array()]
    plan: list[Action] = []
    follower = None
    while len(rgbs) < cfg.steps:
        if plan:
            action = plan.pop()
        else:
            if follower is None:
                goal = _next_goal(sim, rng, cfg)
                if goal is None:
                    plan = [Action.TURN_LEFT] * 6
                    continue
                follower = ShortestPathFollower(sim.nav_grid, goal)
            action = follower.next_action(sim.pose)
            if action == Action.STOP:
                follower = None
                if rng.random() < cfg.look_around_prob:
                    plan = [Action(rng.choice([Action.TURN_LEFT, Action.TURN_RIGHT]))] * int(rng.integers(3, 10))
                continue
        obs = sim.step(action)
        rgbs.append(obs.rgb)
        depths.append(obs.depth)
        poses.append(obs.gt_pose.as_array())
    return rgbs, depths, poses


def record_scene(scene_file: Path, scene_seed: int, cfg: TrajectoryConfig) -> Trajectories:
    """Record ``cfg.trajectories`` trajectories in one scene."""
    from rnr_viz.scene.mesh_io import load_scene
    from rnr_viz.scene.simulator import SimConfig, Simulator

    mesh = load_scene(scene_file)
    sim = Simulator(mesh, SimConfig(image_hw=cfg.image_hw, seed=cfg.seed))
    rng = np.random.default_rng([cfg.seed, scene_seed])
    out = [record_trajectory(sim, rng, cfg) for _ in range(cfg.trajectories)]
    return Trajectories(
        rgb=np.stack([np.stack(t[0]) for t in out]),
        depth=np.stack([np.stack(t[1]) for t in out]).astype(np.float16),
        pose=np.stack([np.stack(t[2]) for t in out]).astype(np.float32),
    )


def save_trajectories(traj: Trajectories, folder: Path, meta: dict) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    np.save(folder / "rgb.npy", traj.rgb)
    np.save(folder / "depth.npy", traj.depth.astype(np.float16))
    np.save(folder / "pose.npy", traj.pose.astype(np.float32))
    (folder / "meta.json").write_text(json.dumps(meta, indent=1))


def load_trajectories(folder: Path, mmap: bool = True) -> Trajectories:
    """Load one scene's cached trajectories (memory-mapped by default)."""
    folder = Path(folder)
    if not (folder / "pose.npy").exists():
        raise FileNotFoundError(f"no cached trajectories in {folder} (run python -m rnr_viz.training.data)")
    mode = "r" if mmap else None
    return Trajectories(np.load(folder / "rgb.npy", mmap_mode=mode), np.load(folder / "depth.npy", mmap_mode=mode),
                        np.load(folder / "pose.npy"))


def _job(args: tuple[str, int, str, TrajectoryConfig]) -> dict:
    split, seed, root, cfg = args
    from rnr_viz.scene.procedural import GENERATOR_VERSION
    from rnr_viz.scene.splits import scene_path

    folder = Path(root) / split / f"apt_{seed}"
    if (folder / "meta.json").exists():
        meta = json.loads((folder / "meta.json").read_text())
        if meta.get("generator_version") == GENERATOR_VERSION:
            return meta
        print(f"{folder}: recorded in a scene of generator version {meta.get('generator_version')} "
              f"(current: {GENERATOR_VERSION}); recording it again", file=sys.stderr, flush=True)
    t0 = time.perf_counter()
    traj = record_scene(scene_path(split, seed), seed, cfg)
    meta = {"split": split, "seed": seed, "generator_version": GENERATOR_VERSION, "config": asdict(cfg),
            "frames": int(traj.pose.shape[0] * traj.pose.shape[1]), "seconds": time.perf_counter() - t0}
    save_trajectories(traj, folder, meta)
    return meta


def cache_split(split: str, cfg: TrajectoryConfig, root: Path = DEFAULT_ROOT, limit: int | None = None,
                workers: int = 1) -> list[Path]:
    """Record (or reuse) the cached trajectories of a split's scenes; returns the scene folders."""
    from tqdm import tqdm

    from rnr_viz.scene.splits import split_seeds

    seeds = split_seeds(split)[:limit]
    jobs = [(split, s, str(root), cfg) for s in seeds]
    if workers > 1:
        with ProcessPoolExecutor(workers) as pool:
            list(tqdm(pool.map(_job, jobs), total=len(jobs), desc=f"trajectories {split}"))
    else:
        for j in tqdm(jobs, desc=f"trajectories {split}"):
            _job(j)
    return [Path(root) / split / f"apt_{s}" for s in seeds]


@dataclass
class SequenceSample:
    """Embedded frames plus the window's other (novel) frames, all in the first embedded frame's map frame."""

    rgb: UInt8[np.ndarray, "N H W 3"]
    depth: Float[np.ndarray, "N H W"]
    pose: Float[np.ndarray, "N 3"]
    novel_rgb: UInt8[np.ndarray, "M H W 3"]
    novel_depth: Float[np.ndarray, "M H W"]
    novel_pose: Float[np.ndarray, "M 3"]
    T_world_map: Pose2D


class TrajectoryBatchSource:
    """Draws 10-frame subsets of cached trajectories (paper supp. B) as training :class:`Batch` es.

    Args:
        folders: scene folders written by :func:`cache_split`.
        frames: frames per subset N.
        window: the subset is drawn (sorted, without replacement) from this many consecutive steps.
    """

    def __init__(self, folders: list[Path], frames: int = 10, window: int = 24) -> None:
        if not folders:
            raise ValueError("TrajectoryBatchSource needs at least one scene folder")
        self.scenes = [load_trajectories(f) for f in folders]
        self.frames, self.window = frames, window
        for f, s in zip(folders, self.scenes):
            if s.pose.shape[1] < window:
                raise ValueError(f"{f}: trajectories of {s.pose.shape[1]} steps are shorter than the window {window}")

    def draw(self, rng: np.random.Generator) -> SequenceSample:
        """One subset with its novel frames (the window's frames that were not embedded)."""
        sc = self.scenes[int(rng.integers(len(self.scenes)))]
        t = int(rng.integers(sc.pose.shape[0]))
        s = int(rng.integers(sc.pose.shape[1] - self.window + 1))
        idx = np.sort(rng.choice(self.window, self.frames, replace=False)) + s
        rest = np.setdiff1d(np.arange(s, s + self.window), idx)
        poses_w = [Pose2D(*map(float, p)) for p in sc.pose[t]]
        origin = poses_w[idx[0]]
        rel = lambda ids: np.stack([poses_w[i].relative_to(origin).as_array() for i in ids]).astype(np.float32)  # noqa: E731
        rest_rel = rel(rest) if len(rest) else np.zeros((0, 3), np.float32)
        return SequenceSample(
            rgb=np.asarray(sc.rgb[t, idx]), depth=np.asarray(sc.depth[t, idx], dtype=np.float32), pose=rel(idx),
            novel_rgb=np.asarray(sc.rgb[t, rest]), novel_depth=np.asarray(sc.depth[t, rest], dtype=np.float32),
            novel_pose=rest_rel, T_world_map=origin,
        )

    def sample(self, batch_size: int, rng: np.random.Generator) -> Batch:
        draws = [self.draw(rng) for _ in range(batch_size)]
        rgb = torch.from_numpy(np.stack([d.rgb for d in draws])).permute(0, 1, 4, 2, 3).float() / 255.0
        depth = torch.from_numpy(np.stack([d.depth for d in draws]))
        pose = torch.from_numpy(np.stack([d.pose for d in draws]))
        return Batch(rgb.contiguous(), depth, pose)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="Record and cache random navigation trajectories of a scene split.")
    ap.add_argument("--split", default="train", choices=["train", "val", "test"])
    ap.add_argument("--trajectories", type=int, default=TrajectoryConfig.trajectories)
    ap.add_argument("--steps", type=int, default=TrajectoryConfig.steps)
    ap.add_argument("--limit", type=int, default=None, help="only the first N scenes of the split")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--root", type=Path, default=DEFAULT_ROOT)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args(argv)
    cfg = TrajectoryConfig(trajectories=a.trajectories, steps=a.steps, seed=a.seed)
    t0 = time.perf_counter()
    folders = cache_split(a.split, cfg, a.root, a.limit, a.workers)
    frames = sum(json.loads((f / "meta.json").read_text())["frames"] for f in folders)
    print(f"{a.split}: {len(folders)} scenes, {frames} frames in {a.root / a.split} ({time.perf_counter() - t0:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())


def make_sources(cfg, root: Path = DEFAULT_ROOT) -> tuple[TrajectoryBatchSource, TrajectoryBatchSource]:
    """(train, val) sources over the cached train / val trajectories (recorded first if missing).

    ``cfg`` needs ``frames`` (frames per subset); an optional ``window`` (consecutive steps a subset is drawn from)."""
    window = getattr(cfg, "window", 24)
    folders = {}
    for split in ("train", "val"):
        from rnr_viz.scene.splits import split_seeds

        wanted = [Path(root) / split / f"apt_{s}" for s in split_seeds(split)]
        if not all((f / "meta.json").exists() for f in wanted):
            n = TrajectoryConfig.trajectories if split == "train" else 4
            cache_split(split, TrajectoryConfig(trajectories=n), root)
        folders[split] = wanted
    return (TrajectoryBatchSource(folders["train"], cfg.frames, window),
            TrajectoryBatchSource(folders["val"], cfg.frames, window))
