"""Browser cameras and clicks in our frames: viser camera -> ``T_world_cam``, pinhole intrinsics, floor picking.

viser's ``client.camera.wxyz`` / ``position`` are the R and t of ``p_world = R p_cam + t`` with an **OpenCV**
camera (+Z look direction, -Y up; viser's ``CameraHandle.wxyz`` docstring), the same camera convention as ours
(``rnr_viz.conventions``), so ``T_world_cam`` is built from them directly. ``fov`` is the vertical field of view.
Tested against our renderer with a known pose (tests/viewer/test_camera.py) and against a real browser's camera
(tests/browser).
"""

import math
from dataclasses import dataclass

import numpy as np
from jaxtyping import Float

from rnr_viz.geometry.camera import Intrinsics


def quat_wxyz_to_matrix(wxyz: Float[np.ndarray, "4"]) -> Float[np.ndarray, "3 3"]:
    """Unit quaternion (w, x, y, z) to a rotation matrix (normalised first)."""
    w, x, y, z = np.asarray(wxyz, dtype=np.float64) / np.linalg.norm(wxyz)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def viser_to_T_world_cam(wxyz: Float[np.ndarray, "4"], position: Float[np.ndarray, "3"]) -> Float[np.ndarray, "4 4"]:
    """4x4 ``T_world_cam`` (OpenCV camera -> world) of a viser camera."""
    T = np.eye(4)
    T[:3, :3] = quat_wxyz_to_matrix(wxyz)
    T[:3, 3] = np.asarray(position, dtype=np.float64)
    return T


@dataclass(frozen=True)
class CameraState:
    """A browser camera at one instant (nerfview's ``CameraState``): pose, vertical FOV and aspect."""

    T_world_cam: Float[np.ndarray, "4 4"]
    """OpenCV camera -> world."""
    fov_rad: float
    """Vertical field of view, radians."""
    aspect: float
    """Width / height."""

    def intrinsics(self, height: int, max_width: int | None = None) -> Intrinsics:
        """Pinhole intrinsics with ``height`` rows and the camera's aspect (width capped at ``max_width``)."""
        width = max(1, round(height * self.aspect))
        if max_width is not None:
            width = min(width, max_width)
        f = round((height / 2.0) / math.tan(self.fov_rad / 2.0), 9)
        return Intrinsics(height, width, f, f, width / 2.0, height / 2.0)

    def same_view(self, other: "CameraState | None", tol: float = 1e-4) -> bool:
        return other is not None and np.allclose(self.T_world_cam, other.T_world_cam, atol=tol) and abs(
            self.fov_rad - other.fov_rad) < tol and abs(self.aspect - other.aspect) < tol


def floor_hit(
    origin: Float[np.ndarray, "3"], direction: Float[np.ndarray, "3"], floor_y: float, renderer=None,
    max_above_floor: float = 0.2, skip_above: float | None = None, max_skips: int = 4,
) -> Float[np.ndarray, "3"] | None:
    """Where a click ray first meets the floor: the scene hit if it lies on the floor, else the floor plane.

    Args:
        origin: ray origin, world frame.
        direction: ray direction, world frame (any length).
        floor_y: floor height, metres.
        renderer: a ``scene.renderer.Renderer`` (``render_rays``) or None for the plane only.
        max_above_floor: a scene hit higher than this above the floor is not floor (a wall, a table): None.
        skip_above: hits higher than this world height are passed through (the hidden ceiling); None keeps all.
        max_skips: how many such hits to pass through.

    Returns:
        The world point, or None when the ray misses the floor or hits something else first.
    """
    o = np.asarray(origin, dtype=np.float64)
    d = np.asarray(direction, dtype=np.float64)
    d = d / np.linalg.norm(d)
    if renderer is not None:
        start = o.copy()
        for _ in range(max_skips + 1):
            t, face, _, _ = renderer.render_rays(start[None].astype(np.float32), d[None].astype(np.float32))
            if face[0] < 0 or not np.isfinite(t[0]):
                break
            p = start + float(t[0]) * d
            if skip_above is not None and p[1] > skip_above:
                start = p + 1e-3 * d
                continue
            return p if p[1] - floor_y <= max_above_floor else None
    if d[1] >= -1e-9:
        return None
    s = (floor_y - o[1]) / d[1]
    return o + s * d if s > 0 else None


def heading_of(direction: Float[np.ndarray, "3"]) -> float:
    """Yaw (conventions: forward ``(-sin yaw, -cos yaw)``) of a world direction projected on the floor plane."""
    d = np.asarray(direction, dtype=np.float64)
    return float(math.atan2(-d[0], -d[2]))
