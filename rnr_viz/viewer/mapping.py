"""The viewer's RNR-Map mapping pipeline (paper Sec. 3, F_map): every observation is registered into a latent map.

Agents that do not build an RNR-Map themselves (manual driving, the oracle, the random walk) still get one in the
viewer: :class:`MapPipeline` integrates each RGB-D frame at its map-frame pose (dead-reckoned odometry by default,
or the ground truth), the map frame being anchored at the episode's first pose (conventions: ``T_world_map``).
It also keeps the PCA colouring stable from step to step (:class:`StablePca`) and renders the map from any pose
(F_dec) for the "map view" panel and the novel views.

Thread safety: :meth:`RNRMap.integrate` returns new tensors, so :attr:`MapPipeline.state` is replaced, never
mutated; a render worker that read the reference keeps a consistent snapshot while the loop integrates.
"""

import time
from dataclasses import dataclass
from typing import Literal

import numpy as np
import torch
from jaxtyping import Float, UInt8

from rnr_viz.geometry.camera import Intrinsics
from rnr_viz.geometry.transforms import Pose2D
from rnr_viz.model.latent_map import LatentMap
from rnr_viz.model.rnr_map import MapState, RNRMap

PcaBasis = tuple[np.ndarray, np.ndarray, np.ndarray]
"""(mean (D,), components (3, D), (lo, hi) (2, 3)) as returned by :meth:`LatentMap.pca_rgb`."""


@dataclass(frozen=True)
class MappingConfig:
    """How the viewer builds and colours its RNR-Map."""

    pose_source: Literal["odometry", "gt"] = "odometry"
    """Register frames at the dead-reckoned odometry pose (what a real agent knows) or the ground truth."""
    pca_refit_every: int = 25
    """Refit the PCA basis at most every this many integrated frames."""
    pca_refit_growth: float = 1.5
    """...or sooner, when the observed cell count grew by this factor since the last fit."""


class StablePca:
    """PCA colouring of a latent map that keeps its basis between refits and aligns signs across refits."""

    def __init__(self, cfg: MappingConfig) -> None:
        self.cfg = cfg
        self.basis: PcaBasis | None = None
        self._fit_frames = 0
        self._fit_cells = 0
        self.refits = 0

    def reset(self) -> None:
        self.basis, self._fit_frames, self._fit_cells = None, 0, 0

    def _needs_refit(self, frames: int, cells: int) -> bool:
        if self.basis is None or self._fit_cells < 2:
            return True
        return frames - self._fit_frames >= self.cfg.pca_refit_every or cells >= self.cfg.pca_refit_growth * self._fit_cells

    def image(self, lmap: LatentMap, frames: int) -> UInt8[np.ndarray, "Hm Wm 3"]:
        """The map's PCA image (unobserved cells black); refits the basis when due."""
        cells = int(lmap.observed_mask().sum())
        if self._needs_refit(frames, cells):
            _, new = lmap.pca_rgb(None)
            if self.basis is not None:
                new = _align_signs(self.basis, new)
            self.basis, self._fit_frames, self._fit_cells = new, frames, cells
            self.refits += 1
        img, _ = lmap.pca_rgb(self.basis)
        return img


def _align_signs(old: PcaBasis, new: PcaBasis) -> PcaBasis:
    """Flip new components (and their ranges) that point against the old ones, so colours do not invert."""
    mean, comps, lohi = (np.array(a, dtype=np.float64, copy=True) for a in new)
    for k in range(3):
        if float(comps[k] @ old[1][k]) < 0:
            comps[k] *= -1.0
            lohi[:, k] = -lohi[::-1, k]
    return mean, comps, lohi


class MapPipeline:
    """Integrates observations into an RNR-Map and renders it (see module docstring).

    Args:
        model: the RNR-Map autoencoder (trained or randomly initialised).
        K: intrinsics of the observations.
        cfg: mapping settings.
    """

    def __init__(self, model: RNRMap, K: Intrinsics, cfg: MappingConfig | None = None) -> None:
        self.model = model.eval()
        self.K = K
        self.cfg = cfg or MappingConfig()
        self.pca = StablePca(self.cfg)
        self.state: MapState = model.new_map()
        self.T_world_map = Pose2D.identity()
        self.floor_y = 0.0
        self.frames = 0
        self.seconds_integrate = 0.0

    def reset(self, T_world_map: Pose2D, floor_y: float) -> None:
        """Start an empty map anchored at ``T_world_map`` (world frame)."""
        self.state = self.model.new_map()
        self.T_world_map, self.floor_y, self.frames = T_world_map, float(floor_y), 0
        self.pca.reset()

    def integrate(self, rgb: UInt8[np.ndarray, "H W 3"], depth: Float[np.ndarray, "H W"], pose_map: Pose2D) -> None:
        """F_map: register one frame at ``pose_map`` (map frame) and fuse it."""
        t0 = time.perf_counter()
        rgb_t = torch.from_numpy(np.array(rgb, dtype=np.uint8)).permute(2, 0, 1).float().div_(255.0)
        depth_t = torch.from_numpy(np.array(depth, dtype=np.float32))
        pose_t = torch.tensor(pose_map.as_array(), dtype=torch.float32)
        with torch.no_grad():  # inference is thread-safe; the render worker runs beside the loop
            self.state = self.model.integrate(self.state, rgb_t, depth_t, pose_t, self.K)
        self.frames += 1
        self.seconds_integrate = time.perf_counter() - t0

    def latent_map(self, state: MapState | None = None) -> LatentMap:
        """The current (or given) map as a :class:`LatentMap` (numpy views of the tensors, no copy)."""
        s = state if state is not None else self.state
        return LatentMap(s.latents.numpy(), s.counts.numpy(), self.T_world_map, self.model.cfg.map.cell_size,
                         self.floor_y)

    def pca_image(self) -> UInt8[np.ndarray, "Hm Wm 3"]:
        return self.pca.image(self.latent_map(), self.frames)

    def world_to_map(self, pose_world: Pose2D) -> Pose2D:
        """A world-frame pose in this map's frame (``T_map_world @ pose``)."""
        return pose_world.relative_to(self.T_world_map)

    def render(
        self, pose_map: Pose2D, K: Intrinsics, state: MapState | None = None
    ) -> tuple[UInt8[np.ndarray, "h w 3"], Float[np.ndarray, "h w"]]:
        """F_dec: the map's RGB (uint8) and depth (metres) seen from ``pose_map`` (map frame) with intrinsics ``K``."""
        s = state if state is not None else self.state
        pose_t = torch.tensor(pose_map.as_array(), dtype=torch.float32)
        with torch.no_grad():  # inference is thread-safe; the render worker runs beside the loop
            rgb, depth, _ = self.model.render(s, pose_t, K)  # float32: bf16 measured no faster (render_speed)
        return (rgb.clamp(0, 1) * 255.0 + 0.5).to(torch.uint8).numpy(), depth.numpy().astype(np.float32)

    def render_camera(
        self, T_world_cam: Float[np.ndarray, "4 4"], K: Intrinsics, state: MapState | None = None
    ) -> tuple[UInt8[np.ndarray, "h w 3"], Float[np.ndarray, "h w"]]:
        """Render from an arbitrary OpenCV camera ``T_world_cam`` (camera -> world), e.g. a browser's camera.

        F_dec is posed by a planar pose at the map's camera height, so the camera is reduced to its position on the
        floor plane and its heading; pitch, roll and height are dropped (the panel says so).
        """
        return self.render(self.world_to_map(camera_to_pose2d(T_world_cam)), K, state)


def camera_to_pose2d(T_world_cam: Float[np.ndarray, "4 4"]) -> Pose2D:
    """Planar pose (world frame) under an OpenCV camera: its floor position and the heading of its optical axis.

    The agent looks along -Z_agent at yaw 0 and forward is ``(-sin yaw, -cos yaw)``; the camera's forward is +Z_cam.
    """
    fwd = np.asarray(T_world_cam)[:3, 2]
    yaw = float(np.arctan2(-fwd[0], -fwd[2]))
    return Pose2D(float(T_world_cam[0, 3]), float(T_world_cam[2, 3]), yaw)
