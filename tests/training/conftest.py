"""Shared data for the training tests: rendered box-room random walks."""

import numpy as np
import pytest

from rnr_viz.geometry.camera import Intrinsics
from rnr_viz.geometry.transforms import Pose2D
from rnr_viz.scene.renderer import Renderer
from rnr_viz.training.common import random_walk
from rnr_viz.training.data import Trajectories


def box_room_trajectories(box_room, n: int = 2, steps: int = 24) -> Trajectories:
    """``n`` random walks of ``steps`` frames in the box room, rendered at 32 x 32."""
    r = Renderer(box_room, Intrinsics.from_hfov(32, 32))
    rng = np.random.default_rng(0)
    lo, hi = box_room.bounds()
    free = lambda x, z: lo[0] + 0.5 < x < hi[0] - 0.5 and lo[2] + 0.5 < z < hi[2] - 0.5  # noqa: E731
    rgb, depth, pose = [], [], []
    for _ in range(n):
        start = Pose2D(float((lo[0] + hi[0]) / 2), float((lo[2] + hi[2]) / 2), float(rng.uniform(-3, 3)))
        poses = random_walk(rng, steps, free, start)
        outs = [r.render(p.camera_matrix(box_room.floor_y)) for p in poses]
        rgb.append(np.stack([o.rgb for o in outs]))
        depth.append(np.stack([o.depth for o in outs]))
        pose.append(np.stack([p.as_array() for p in poses]))
    return Trajectories(np.stack(rgb), np.stack(depth).astype(np.float16), np.stack(pose).astype(np.float32))


@pytest.fixture()
def make_trajectories(box_room):
    """``make_trajectories(n=2, steps=24)`` -> box-room :class:`Trajectories`."""
    return lambda n=2, steps=24: box_room_trajectories(box_room, n, steps)
