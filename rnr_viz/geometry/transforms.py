"""Planar (SE(2)) and 3-D (SE(3)) pose helpers in the frames of :mod:`rnr_viz.conventions`.

Names say which frame a pose maps from and to: ``T_world_cam`` maps camera-frame points to the world frame.
"""

import math
from dataclasses import dataclass

import numpy as np
import torch
from jaxtyping import Float

from rnr_viz.conventions import CAMERA_HEIGHT

R_AGENT_CAM: np.ndarray = np.diag([1.0, -1.0, -1.0])
"""Rotation from the OpenCV camera frame to the agent frame (camera looks along agent -Z, image down is -Y)."""


def wrap_angle(a: float) -> float:
    """Wrap an angle (radians) to [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


@dataclass(frozen=True)
class Pose2D:
    """A planar pose: position (x, z) on the floor plane of some frame and yaw about +Y (radians).

    ``Pose2D`` read as ``T_frame_agent``: it maps agent-frame floor coordinates into ``frame``.

    >>> p = Pose2D(1.0, 2.0, 0.0)
    >>> q = p.compose(Pose2D.from_odometry(1.0, 0.0, 0.0))  # one metre forward = -Z
    >>> (round(q.x, 6), round(q.z, 6))
    (1.0, 1.0)
    """

    x: float
    z: float
    yaw: float

    @staticmethod
    def identity() -> "Pose2D":
        return Pose2D(0.0, 0.0, 0.0)

    @staticmethod
    def from_odometry(forward: float, left: float, dyaw: float) -> "Pose2D":
        """A relative pose from (forward m, left m, dyaw rad) in the agent frame (forward = -Z, left = -X)."""
        return Pose2D(-left, -forward, dyaw)

    def to_odometry(self) -> tuple[float, float, float]:
        """Inverse of :meth:`from_odometry`: (forward, left, dyaw)."""
        return (-self.z, -self.x, self.yaw)

    @property
    def xz(self) -> np.ndarray:
        return np.array([self.x, self.z])

    def rotation(self) -> np.ndarray:
        """2x2 rotation acting on (x, z) column vectors (rotation about +Y by yaw)."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        return np.array([[c, s], [-s, c]])

    def apply(self, p_xz: Float[np.ndarray, "*N 2"]) -> Float[np.ndarray, "*N 2"]:
        """Map points from this pose's local frame into the parent frame."""
        return np.asarray(p_xz) @ self.rotation().T + self.xz

    def compose(self, other: "Pose2D") -> "Pose2D":
        """``self @ other``: T_a_b @ T_b_c = T_a_c."""
        x, z = self.apply(np.array([other.x, other.z]))
        return Pose2D(float(x), float(z), wrap_angle(self.yaw + other.yaw))

    def inverse(self) -> "Pose2D":
        """T_b_a from T_a_b."""
        x, z = -(self.rotation().T @ self.xz)
        return Pose2D(float(x), float(z), wrap_angle(-self.yaw))

    def relative_to(self, base: "Pose2D") -> "Pose2D":
        """T_base_self = base^-1 @ self (both in the same parent frame)."""
        return base.inverse().compose(self)

    def forward_xz(self) -> np.ndarray:
        """Unit forward direction in the parent frame's (x, z)."""
        return np.array([-math.sin(self.yaw), -math.cos(self.yaw)])

    def to_matrix(self, y: float = 0.0) -> np.ndarray:
        """4x4 ``T_world_agent`` with the agent origin at height ``y``."""
        T = np.eye(4)
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        T[:3, :3] = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
        T[:3, 3] = (self.x, y, self.z)
        return T

    def camera_matrix(self, floor_y: float = 0.0, camera_height: float = CAMERA_HEIGHT) -> np.ndarray:
        """4x4 ``T_world_cam`` (OpenCV camera) for an agent at this pose standing on ``floor_y``."""
        return self.to_matrix(floor_y) @ T_agent_cam(camera_height)

    def as_array(self) -> np.ndarray:
        return np.array([self.x, self.z, self.yaw])


def T_agent_cam(camera_height: float = CAMERA_HEIGHT) -> np.ndarray:
    """4x4 ``T_agent_cam``: OpenCV camera to agent frame."""
    T = np.eye(4)
    T[:3, :3] = R_AGENT_CAM
    T[1, 3] = camera_height
    return T


def invert_se3(T: Float[np.ndarray, "4 4"]) -> Float[np.ndarray, "4 4"]:
    """Inverse of a rigid 4x4 transform."""
    Ti = np.eye(4)
    Ti[:3, :3] = T[:3, :3].T
    Ti[:3, 3] = -T[:3, :3].T @ T[:3, 3]
    return Ti


def yaw_to_quat_wxyz(yaw: float) -> np.ndarray:
    """Quaternion (w, x, y, z) of a rotation by ``yaw`` about +Y."""
    return np.array([math.cos(yaw / 2.0), 0.0, math.sin(yaw / 2.0), 0.0])


def quat_wxyz_to_yaw(q: Float[np.ndarray, "4"]) -> float:
    """Yaw about +Y of a quaternion (w, x, y, z) (its heading component)."""
    w, x, y, z = (float(v) for v in q)
    # rotate -Z forward and read its heading
    fx = -(2.0 * (x * z + w * y))
    fz = -(1.0 - 2.0 * (x * x + y * y))
    return math.atan2(-fx, -fz)


def matrix_to_quat_wxyz(R: Float[np.ndarray, "3 3"]) -> np.ndarray:
    """Rotation matrix to a unit quaternion (w, x, y, z), w >= 0."""
    m = np.asarray(R, dtype=np.float64)
    t = np.trace(m)
    if t > 0:
        s = math.sqrt(t + 1.0) * 2
        q = [0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s]
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2]) * 2
        q = [(m[2, 1] - m[1, 2]) / s, 0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s]
    elif m[1, 1] > m[2, 2]:
        s = math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2]) * 2
        q = [(m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s]
    else:
        s = math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1]) * 2
        q = [(m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s]
    q = np.array(q)
    q /= np.linalg.norm(q)
    return q if q[0] >= 0 else -q


def pose2d_to_cam_torch(
    pose_xzyaw: Float[torch.Tensor, "*B 3"], camera_height: float = CAMERA_HEIGHT
) -> Float[torch.Tensor, "*B 4 4"]:
    """Differentiable ``T_frame_cam`` from planar poses (x, z, yaw) in some frame (e.g. the map), floor at y = 0."""
    x, z, yaw = pose_xzyaw.unbind(-1)
    c, s = torch.cos(yaw), torch.sin(yaw)
    zero, one = torch.zeros_like(c), torch.ones_like(c)
    # R_frame_agent @ diag(1, -1, -1)
    R = torch.stack(
        [
            torch.stack([c, zero, -s], -1),
            torch.stack([zero, -one, zero], -1),
            torch.stack([-s, zero, -c], -1),
        ],
        -2,
    )
    t = torch.stack([x, torch.full_like(x, camera_height), z], -1)
    top = torch.cat([R, t.unsqueeze(-1)], -1)
    bottom = torch.tensor([0.0, 0.0, 0.0, 1.0], dtype=pose_xzyaw.dtype, device=pose_xzyaw.device)
    bottom = bottom.expand(*top.shape[:-2], 1, 4)
    return torch.cat([top, bottom], -2)
