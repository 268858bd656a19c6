"""RNR-Map (paper Sec. 3): encoder theta_enc + registration F_reg / F_map + decoder F_dec, and checkpoint I/O."""

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from jaxtyping import Float
from torch import nn

from rnr_viz.geometry.camera import Intrinsics
from rnr_viz.geometry.transforms import pose2d_to_cam_torch
from rnr_viz.model.checkpoint import load_weights, read_payload, save_module, state_fingerprint
from rnr_viz.model.configs import RNRMapConfig
from rnr_viz.model.decoder import LatentRenderer, RenderOutput
from rnr_viz.model.encoder import Encoder
from rnr_viz.model.registration import depth_to_feature_res, fuse_frame, register_frame

CHECKPOINT_FORMAT = 1
"""Version of the checkpoint layout written by :func:`save_checkpoint`."""


def default_weights_path() -> Path:
    """Where the shipped autoencoder weights live (``rnr_viz/weights/autoencoder.pt``; may not exist)."""
    return Path(__file__).resolve().parents[1] / "weights" / "autoencoder.pt"


@dataclass
class MapState:
    """A map being built: latents (D, Hm, Wm) and counts (Hm, Wm) (a cell is observed iff count > 0)."""

    latents: Float[torch.Tensor, "D Hm Wm"]
    counts: Float[torch.Tensor, "Hm Wm"]


class RNRMap(nn.Module):
    """The RNR-Map autoencoder; all poses are planar (x_m, z_m, yaw) in the map frame."""

    def __init__(self, cfg: RNRMapConfig = RNRMapConfig()) -> None:
        super().__init__()
        self.cfg = cfg
        self.encoder = Encoder(cfg.encoder)
        self.renderer = LatentRenderer(cfg.decoder, cfg.map)

    def encoder_fingerprint(self) -> str:
        """Identifies the encoder's exact weights; F_loc and F_stop checkpoints record the one they were trained on."""
        return state_fingerprint(self.encoder)

    def encode(self, rgb: Float[torch.Tensor, "B 3 H W"], depth: Float[torch.Tensor, "B H W"], bf16: bool = False
               ) -> torch.Tensor:
        """Per-pixel latents (B, D, H/2, W/2), unit norm (``bf16``: see :meth:`Encoder.forward`)."""
        return self.encoder(rgb, depth, bf16)

    def register(
        self, feat: Float[torch.Tensor, "B D h w"], depth: Float[torch.Tensor, "B H W"], pose: Float[torch.Tensor, "B 3"],
        K: Intrinsics, map_ids: torch.Tensor | None = None, num_maps: int | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """F_reg of encoded frames: local maps (B, D, Hm, Wm) and counts (B, Hm, Wm). ``K``: full-image intrinsics.

        With ``map_ids`` / ``num_maps`` frames are registered jointly into ``num_maps`` maps (see register_frame)."""
        h, w = feat.shape[-2:]
        m = self.cfg.map
        return register_frame(feat, depth_to_feature_res(depth, h, w), K.scaled(h, w), pose2d_to_cam_torch(pose),
                              m.cells, m.cell_size, m.max_depth, map_ids, num_maps)

    def new_map(self, device: torch.device | str = "cpu") -> MapState:
        c = self.cfg.map.cells
        return MapState(torch.zeros(self.cfg.encoder.out_channels, c, c, device=device), torch.zeros(c, c, device=device))

    def integrate(
        self, state: MapState, rgb: Float[torch.Tensor, "3 H W"], depth: Float[torch.Tensor, "H W"],
        pose: Float[torch.Tensor, "3"], K: Intrinsics | None = None, bf16: bool = False,
    ) -> MapState:
        """One F_map step: encode one frame, register it at ``pose`` and fuse it into ``state``."""
        K = K or Intrinsics.from_hfov(*rgb.shape[-2:])
        feat = self.encode(rgb.unsqueeze(0), depth.unsqueeze(0), bf16)[0]
        h, w = feat.shape[-2:]
        m = self.cfg.map
        lat, cnt = fuse_frame(state.latents, state.counts, feat, depth_to_feature_res(depth.unsqueeze(0), h, w)[0],
                              K.scaled(h, w), pose2d_to_cam_torch(pose.reshape(1, 3))[0], m.cell_size, m.max_depth)
        return MapState(lat, cnt)

    def build_maps(
        self, rgb: Float[torch.Tensor, "B N 3 H W"], depth: Float[torch.Tensor, "B N H W"],
        pose: Float[torch.Tensor, "B N 3"], K: Intrinsics,
    ) -> tuple[Float[torch.Tensor, "B D Hm Wm"], Float[torch.Tensor, "B Hm Wm"]]:
        """F_map over whole sequences (training): all B*N frames encoded in one batch and registered in one scatter
        into their sequence's map (equal to N sequential F_map steps, tested)."""
        B, N = rgb.shape[:2]
        feat = self.encode(rgb.flatten(0, 1), depth.flatten(0, 1))
        ids = torch.arange(B, device=rgb.device).repeat_interleave(N)
        return self.register(feat, depth.flatten(0, 1), pose.reshape(B * N, 3), K, ids, B)

    def render(
        self, state: MapState, pose: Float[torch.Tensor, "3"], K: Intrinsics, pixel_idx: torch.Tensor | None = None,
        generator: torch.Generator | None = None,
    ) -> RenderOutput | tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Render pixels ``pixel_idx`` (RenderOutput) or, when None, the whole image ((H,W,3), (H,W), (H,W))."""
        T = pose2d_to_cam_torch(pose)
        if pixel_idx is None:
            return self.renderer.render_image(state.latents, state.counts, T, K)
        return self.renderer.render_pixels(state.latents, state.counts, T, K, pixel_idx, generator)


def save_checkpoint(model: RNRMap, path: str | Path, meta: dict[str, Any] | None = None) -> Path:
    """Write ``{format, config, state_dict, meta}`` to ``path`` (parent dirs created)."""
    return save_module(model, model.cfg.to_dict(), CHECKPOINT_FORMAT, path, meta)


def read_checkpoint(path: str | Path) -> dict[str, Any]:
    """Load and check a checkpoint dict; FileNotFoundError / ValueError name the path."""
    return read_payload(path, CHECKPOINT_FORMAT, "RNR-Map")


def load_checkpoint(path: str | Path) -> RNRMap:
    """Rebuild the model from a checkpoint's stored config and weights (eval mode)."""
    payload = read_checkpoint(path)
    return load_weights(RNRMap(RNRMapConfig.from_dict(payload["config"])), payload, path)
