"""Synthetic scenes and a render-free fake simulator for the tasks tests."""

import math

import numpy as np

from rnr_viz.conventions import FORWARD_STEP, TURN_ANGLE
from rnr_viz.geometry.transforms import Pose2D, wrap_angle
from rnr_viz.scene.types import Action, Observation, SceneMesh


def _box(lo, hi) -> np.ndarray:
    """(12, 3, 3) triangles of an axis-aligned box."""
    x0, y0, z0 = lo
    x1, y1, z1 = hi
    c = [[x, y, z] for x in (x0, x1) for y in (y0, y1) for z in (z0, z1)]
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    tris = []
    for a, b, cc, d in quads:
        tris += [[c[a], c[b], c[cc]], [c[a], c[cc], c[d]]]
    return np.array(tris, np.float32)


def two_room_mesh(door: tuple[float, float] = (1.6, 2.5)) -> SceneMesh:
    """Two 4 x 4 m rooms side by side (x in [0, 8], z in [0, 4]) joined by a door in the wall at x = 4.

    Args:
        door: (z0, z1) extent of the door opening, metres.
    """
    h, t = 2.5, 0.1
    parts = [np.array([[[0, 0, 0], [8, 0, 0], [8, 0, 4]], [[0, 0, 0], [8, 0, 4], [0, 0, 4]]], np.float32)]
    parts += [_box((-t, 0, -t), (8 + t, h, 0)), _box((-t, 0, 4), (8 + t, h, 4 + t)),
              _box((-t, 0, 0), (0, h, 4)), _box((8, 0, 0), (8 + t, h, 4)),
              _box((4 - t, 0, 0), (4 + t, h, door[0])), _box((4 - t, 0, door[1]), (4 + t, h, 4))]
    tri = np.concatenate(parts, 0)
    n = len(tri)
    return SceneMesh(vertices=tri.reshape(-1, 3), faces=np.arange(3 * n, dtype=np.int32).reshape(-1, 3),
                     face_uv=np.zeros((n, 3, 2), np.float32), face_texture=-np.ones(n, np.int32),
                     face_color=np.full((n, 3), 0.7, np.float32), textures=np.zeros((0, 4, 4, 3), np.uint8),
                     floor_y=0.0, name="two_rooms")


class FakeSim:
    """Render-free simulator on a NavGrid: forward steps stop at the last navigable point (no sliding), no noise."""

    def __init__(self, grid) -> None:
        self.nav_grid = grid
        self._pose: Pose2D | None = None
        self.steps = 0
        self.noise = (False, False)

    @property
    def pose(self) -> Pose2D:
        if self._pose is None:
            raise RuntimeError("step before reset")
        return self._pose

    def set_noise(self, actuation: bool, odometry: bool) -> None:
        self.noise = (actuation, odometry)

    def _obs(self, collided: bool = False) -> Observation:
        return Observation(rgb=np.zeros((4, 4, 3), np.uint8), depth=np.zeros((4, 4), np.float32),
                           odometry=(0.0, 0.0, 0.0), gt_pose=self.pose, collided=collided, step=self.steps)

    def reset(self, pose: Pose2D | None = None) -> Observation:
        self._pose = pose
        self.steps = 0
        return self._obs()

    def observe(self, pose: Pose2D):
        return np.zeros((4, 4, 3), np.uint8), np.zeros((4, 4), np.float32)

    def step(self, action: Action) -> Observation:
        p = self.pose
        self.steps += 1
        if action == Action.TURN_LEFT:
            self._pose = Pose2D(p.x, p.z, wrap_angle(p.yaw + TURN_ANGLE))
        elif action == Action.TURN_RIGHT:
            self._pose = Pose2D(p.x, p.z, wrap_angle(p.yaw - TURN_ANGLE))
        elif action == Action.MOVE_FORWARD:
            last = p.xz
            for t in np.linspace(0.0, FORWARD_STEP, 26)[1:]:
                q = p.xz + t * p.forward_xz()
                if not self.nav_grid.is_navigable_xz(float(q[0]), float(q[1])):
                    break
                last = q
            self._pose = Pose2D(float(last[0]), float(last[1]), p.yaw)
            return self._obs(collided=math.dist(last, p.xz) < FORWARD_STEP - 1e-6)
        return self._obs()
