"""Training plumbing shared by the RNR-Map trainers: the batch format, the batch-source protocol, a synthetic source.

The autoencoder (paper Sec. 3, supp. B) trains on sequences of frames embedded into one map: every batch is B
sequences of N frames with their map-frame poses, frame 0 of each sequence at the map origin.
"""

import math
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
import torch
from jaxtyping import Float

from rnr_viz.geometry.camera import Intrinsics
from rnr_viz.geometry.transforms import Pose2D


@dataclass
class Batch:
    """B sequences of N RGB-D frames and their planar poses in the sequence's map frame (frame 0 = origin)."""

    rgb: Float[torch.Tensor, "B N 3 H W"]
    """Colour in [0, 1], float32."""
    depth: Float[torch.Tensor, "B N H W"]
    """z-depth, metres, float32; 0 = invalid (no hit)."""
    pose: Float[torch.Tensor, "B N 3"]
    """(x_m, z_m, yaw) in the map frame, float32; ``pose[:, 0] == 0``."""

    def validate(self) -> "Batch":
        """Raise ValueError unless shapes, dtypes and ranges follow the format above."""
        B, N = self.rgb.shape[:2]
        H, W = self.rgb.shape[3:]
        if self.rgb.ndim != 5 or self.rgb.shape[2] != 3:
            raise ValueError(f"rgb must be (B,N,3,H,W), got {tuple(self.rgb.shape)}")
        if self.depth.shape != (B, N, H, W) or self.pose.shape != (B, N, 3):
            raise ValueError(f"depth must be {(B, N, H, W)} and pose {(B, N, 3)}, got "
                             f"{tuple(self.depth.shape)}, {tuple(self.pose.shape)}")
        for name, t in (("rgb", self.rgb), ("depth", self.depth), ("pose", self.pose)):
            if t.dtype != torch.float32:
                raise ValueError(f"{name} must be float32, got {t.dtype}")
        if float(self.rgb.min()) < 0.0 or float(self.rgb.max()) > 1.0:
            raise ValueError("rgb must lie in [0, 1]")
        return self


@runtime_checkable
class BatchSource(Protocol):
    """Anything that draws training batches deterministically from a numpy Generator."""

    def sample(self, batch_size: int, rng: np.random.Generator) -> Batch:
        """B sequences of ``frames`` frames (see :class:`Batch`)."""
        ...


def random_walk(rng: np.random.Generator, n: int, free: "callable", start: Pose2D) -> list[Pose2D]:
    """A random trajectory of n poses: forward 0.25 m or turns of 10-30 deg, never leaving ``free(x, z)``."""
    poses = [start]
    for _ in range(n - 1):
        p = poses[-1]
        for _try in range(20):
            if rng.random() < 0.5:
                q = p.compose(Pose2D.from_odometry(0.25, 0.0, 0.0))
            else:
                q = p.compose(Pose2D.from_odometry(0.0, 0.0, float(rng.choice([-1, 1]) * rng.uniform(0.17, 0.52))))
            if free(q.x, q.z):
                break
        else:
            q = p.compose(Pose2D.from_odometry(0.0, 0.0, math.pi / 2))
        poses.append(q)
    return poses


class SyntheticBatchSource:
    """Random box rooms (``scene.boxroom``) rendered by ``scene.renderer.Renderer`` along random walks (tests/demos).

    Args:
        image_hw: rendered (H, W); the camera keeps the 90 deg HFOV.
        frames: frames per sequence N.
        margin: minimum distance of the camera from walls and the obstacle, metres.
    """

    def __init__(self, image_hw: tuple[int, int] = (128, 128), frames: int = 10, margin: float = 0.4) -> None:
        if frames < 1 or min(image_hw) < 4:
            raise ValueError(f"need frames >= 1 and images >= 4 px, got {frames}, {image_hw}")
        self.K = Intrinsics.from_hfov(*image_hw)
        self.frames, self.margin = frames, margin

    def _sequence(self, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        from rnr_viz.scene.boxroom import make_box_room
        from rnr_viz.scene.renderer import Renderer

        sx, sz = rng.uniform(3.0, 6.0), rng.uniform(3.0, 7.0)
        ox, oz = rng.uniform(0.6, sx - 1.6), rng.uniform(0.6, sz - 1.6)
        obstacle = (ox, oz, ox + rng.uniform(0.4, 1.0), oz + rng.uniform(0.4, 1.0))
        mesh = make_box_room((sx, sz), height=rng.uniform(2.3, 3.0), obstacle=obstacle,
                             obstacle_height=rng.uniform(0.4, 1.2))
        m = self.margin

        def free(x: float, z: float) -> bool:
            inside = m <= x <= sx - m and m <= z <= sz - m
            hit_box = obstacle[0] - m <= x <= obstacle[2] + m and obstacle[1] - m <= z <= obstacle[3] + m
            return inside and not hit_box

        while True:
            start = Pose2D(rng.uniform(m, sx - m), rng.uniform(m, sz - m), rng.uniform(-math.pi, math.pi))
            if free(start.x, start.z):
                break
        poses = random_walk(rng, self.frames, free, start)
        renderer = Renderer(mesh, self.K)
        rgb, depth = [], []
        for p in poses:
            out = renderer.render(p.camera_matrix(mesh.floor_y))
            rgb.append(out.rgb)
            depth.append(out.depth)
        rel = np.stack([p.relative_to(poses[0]).as_array() for p in poses])
        rel[0] = 0.0  # exactly the origin (relative_to leaves ~1e-16 round-off)
        return np.stack(rgb), np.stack(depth), rel

    def sample(self, batch_size: int, rng: np.random.Generator) -> Batch:
        seqs = [self._sequence(rng) for _ in range(batch_size)]
        rgb = torch.from_numpy(np.stack([s[0] for s in seqs])).permute(0, 1, 4, 2, 3).float() / 255.0
        depth = torch.from_numpy(np.stack([s[1] for s in seqs]).astype(np.float32))
        pose = torch.from_numpy(np.stack([s[2] for s in seqs]).astype(np.float32))
        return Batch(rgb.contiguous(), depth, pose).validate()


class FixedBatchSource:
    """Always returns the same pre-drawn batch (overfitting tests, fixed validation sets)."""

    def __init__(self, batch: Batch) -> None:
        self.batch = batch.validate()

    def sample(self, batch_size: int, rng: np.random.Generator) -> Batch:
        b = self.batch
        if batch_size > b.rgb.shape[0]:
            raise ValueError(f"fixed batch has {b.rgb.shape[0]} sequences, asked for {batch_size}")
        return Batch(b.rgb[:batch_size], b.depth[:batch_size], b.pose[:batch_size])


def seed_everything(seed: int) -> np.random.Generator:
    """Seed torch and return the numpy Generator that drives batch sampling."""
    torch.manual_seed(seed)
    return np.random.default_rng(seed)


def read_jsonl(path: "str | Path") -> list[dict]:
    """All records of a JSON-lines log (missing file -> [])."""
    import json
    from pathlib import Path

    p = Path(path)
    if not p.is_file():
        return []
    return [json.loads(line) for line in p.read_text().splitlines() if line.strip()]


def plot_curves(records: list[dict], keys: list[str], png_path: "str | Path", size: tuple[int, int] = (900, 300)) -> None:
    """Draw one panel per key (value vs step, y auto-scaled) into a PNG with OpenCV (no matplotlib needed)."""
    import cv2

    W, H = size
    panels = []
    for key in keys:
        pts = [(r["step"], r[key]) for r in records if key in r and np.isfinite(r[key])]
        img = np.full((H, W, 3), 255, np.uint8)
        cv2.putText(img, key, (8, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1)
        if len(pts) >= 2:
            s = np.array(pts, np.float64)
            lo, hi = s[:, 1].min(), s[:, 1].max()
            x0, x1 = s[0, 0], max(s[-1, 0], s[0, 0] + 1)
            px = 40 + (s[:, 0] - x0) / (x1 - x0) * (W - 60)
            py = H - 25 - (s[:, 1] - lo) / max(hi - lo, 1e-12) * (H - 55)
            cv2.polylines(img, [np.stack([px, py], 1).astype(np.int32)], False, (200, 60, 20), 1, cv2.LINE_AA)
            txt = f"steps {int(x0)}-{int(s[-1, 0])}  min {lo:.4g}  max {hi:.4g}  last {s[-1, 1]:.4g}"
            cv2.putText(img, txt, (40, H - 6), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (60, 60, 60), 1)
        panels.append(img)
    cv2.imwrite(str(png_path), np.concatenate(panels, 0))
