"""Pinhole intrinsics, pixel rays and depth unprojection (OpenCV camera, z-depth; see conventions)."""

import math
from dataclasses import dataclass

import numpy as np
import torch
from jaxtyping import Float

from rnr_viz.conventions import HFOV_DEG, IMAGE_HW


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole camera intrinsics for an (H, W) image; pixel (v, u) centre at (u + 0.5, v + 0.5).

    >>> K = Intrinsics.from_hfov(128, 128, 90.0)
    >>> (K.fx, K.cx)
    (64.0, 64.0)
    """

    height: int
    width: int
    fx: float
    fy: float
    cx: float
    cy: float

    @staticmethod
    def from_hfov(height: int = IMAGE_HW[0], width: int = IMAGE_HW[1], hfov_deg: float = HFOV_DEG) -> "Intrinsics":
        f = round((width / 2.0) / math.tan(math.radians(hfov_deg) / 2.0), 9)  # 90 deg gives exactly W / 2
        return Intrinsics(height, width, f, f, width / 2.0, height / 2.0)

    def scaled(self, height: int, width: int) -> "Intrinsics":
        """The same field of view at another resolution."""
        sx, sy = width / self.width, height / self.height
        return Intrinsics(height, width, self.fx * sx, self.fy * sy, self.cx * sx, self.cy * sy)

    def matrix(self) -> np.ndarray:
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def hw(self) -> tuple[int, int]:
        return (self.height, self.width)


def pixel_grid(K: Intrinsics) -> Float[np.ndarray, "H W 2"]:
    """Image coordinates (u, v) of every pixel centre."""
    v, u = np.meshgrid(np.arange(K.height) + 0.5, np.arange(K.width) + 0.5, indexing="ij")
    return np.stack([u, v], -1)


def camera_rays(K: Intrinsics) -> Float[np.ndarray, "H W 3"]:
    """Camera-frame ray directions with z = 1 (so a point is ``depth * ray``)."""
    uv = pixel_grid(K)
    x = (uv[..., 0] - K.cx) / K.fx
    y = (uv[..., 1] - K.cy) / K.fy
    return np.stack([x, y, np.ones_like(x)], -1)


def project(K: Intrinsics, p_cam: Float[np.ndarray, "N 3"]) -> tuple[Float[np.ndarray, "N 2"], Float[np.ndarray, "N"]]:
    """Camera-frame points to image coordinates (u, v) and z-depth."""
    z = p_cam[:, 2]
    u = K.fx * p_cam[:, 0] / z + K.cx
    v = K.fy * p_cam[:, 1] / z + K.cy
    return np.stack([u, v], -1), z


def unproject(K: Intrinsics, uv: Float[np.ndarray, "N 2"], depth: Float[np.ndarray, "N"]) -> Float[np.ndarray, "N 3"]:
    """Image coordinates and z-depth to camera-frame points (inverse of :func:`project`)."""
    x = (uv[:, 0] - K.cx) / K.fx * depth
    y = (uv[:, 1] - K.cy) / K.fy * depth
    return np.stack([x, y, depth], -1)


def depth_to_points(K: Intrinsics, depth_hw: Float[np.ndarray, "H W"]) -> Float[np.ndarray, "H W 3"]:
    """Camera-frame point of every pixel from a z-depth image (invalid pixels give z = 0)."""
    return camera_rays(K) * depth_hw[..., None]


def camera_rays_torch(K: Intrinsics, device: torch.device | str = "cpu") -> Float[torch.Tensor, "H W 3"]:
    """Torch version of :func:`camera_rays` (float32)."""
    return torch.from_numpy(camera_rays(K).astype(np.float32)).to(device)
