"""The saved RNR-Map (paper Sec. 3: latent map m and mask n) with its anchor, resolution and a PCA visualisation."""

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from jaxtyping import Float, UInt8

from rnr_viz.conventions import MAP_CELL_SIZE
from rnr_viz.geometry.transforms import Pose2D

MAP_FORMAT_VERSION = 1
"""Version stored in every saved map file."""


@dataclass
class LatentMap:
    """An RNR-Map: latents (D, Hm, Wm), counts (Hm, Wm), anchored at ``T_world_map`` (see conventions)."""

    latents: Float[np.ndarray, "D Hm Wm"]
    """Latent codes, float32 (0 in never-observed cells)."""
    counts: Float[np.ndarray, "Hm Wm"]
    """Number of registered pixels per cell, float32."""
    T_world_map: Pose2D
    """Map origin (the episode's first pose) in the world frame."""
    cell_size: float = MAP_CELL_SIZE
    """Metres per cell."""
    floor_y: float = 0.0
    """World height of the floor the map heights are measured from, metres."""

    def __post_init__(self) -> None:
        self.latents = np.asarray(self.latents, np.float32)
        self.counts = np.asarray(self.counts, np.float32)
        if self.latents.ndim != 3 or self.counts.shape != self.latents.shape[1:]:
            raise ValueError(f"latents must be (D,Hm,Wm) and counts (Hm,Wm), got {self.latents.shape}, "
                             f"{self.counts.shape}")

    def observed_mask(self) -> np.ndarray:
        """(Hm, Wm) bool: count > 0."""
        return self.counts > 0

    def save(self, path: str | Path) -> Path:
        """Write a compressed ``.npz`` (format version, latents, counts, origin, cell size, floor height)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        with open(path, "wb") as f:
            np.savez_compressed(f, format_version=np.int64(MAP_FORMAT_VERSION), latents=self.latents,
                                counts=self.counts, T_world_map=self.T_world_map.as_array(),
                                cell_size=np.float64(self.cell_size), floor_y=np.float64(self.floor_y))
        return path

    @staticmethod
    def load(path: str | Path) -> "LatentMap":
        """Read a file written by :meth:`save`; FileNotFoundError / ValueError (naming the path) otherwise."""
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"latent map file not found: {path}")
        try:
            with np.load(path, allow_pickle=False) as z:
                data = {k: z[k] for k in z.files}
        except Exception as e:  # noqa: BLE001 - numpy raises several types on bad files
            raise ValueError(f"{path} is not a readable latent map (.npz): {e}") from e
        need = {"format_version", "latents", "counts", "T_world_map", "cell_size", "floor_y"}
        if not need <= data.keys():
            raise ValueError(f"{path} is not a latent map file: missing {sorted(need - data.keys())}")
        if int(data["format_version"]) != MAP_FORMAT_VERSION:
            raise ValueError(f"{path}: unsupported latent map format {int(data['format_version'])}")
        x, z, yaw = (float(v) for v in data["T_world_map"])
        return LatentMap(data["latents"], data["counts"], Pose2D(x, z, yaw), float(data["cell_size"]),
                         float(data["floor_y"]))

    def pca_rgb(
        self, basis: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
    ) -> tuple[UInt8[np.ndarray, "Hm Wm 3"], tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """Colour the map by its 3 principal components over observed cells (unobserved cells black).

        Returns the image and ``basis = (mean (D,), components (3, D), (lo, hi) (2, 3))``; pass it back to keep colours
        stable as the map grows.
        """
        D = self.latents.shape[0]
        obs = self.observed_mask()
        img = np.zeros((*obs.shape, 3), np.uint8)
        feats = self.latents.reshape(D, -1).T[obs.reshape(-1)]
        if basis is None:
            if len(feats) < 2:
                return img, (np.zeros(D), np.eye(3, D), np.stack([np.zeros(3), np.ones(3)]))
            mean = feats.mean(0)
            _, _, vt = np.linalg.svd(feats - mean, full_matrices=False)
            comps = np.zeros((3, D))
            comps[: min(3, len(vt))] = vt[:3]
            proj = (feats - mean) @ comps.T
            basis = (mean, comps, np.stack([np.percentile(proj, 2, 0), np.percentile(proj, 98, 0)]))
        mean, comps, lohi = basis
        proj = (feats - mean) @ comps.T
        span = np.maximum(lohi[1] - lohi[0], 1e-6)
        img[obs] = (np.clip((proj - lohi[0]) / span, 0.0, 1.0) * 255).astype(np.uint8)
        return img, basis
