"""Encoder theta_enc of RNR-Map (paper Sec. 3 / supp. A): RGB-D image -> L2-normalised per-pixel latent features.

3x3 conv 4 (RGB-D; 5 with the optional per-pixel height channel) -> stem, one down-sampling residual block
stem -> block, 1x1 conv block -> D, LeakyReLU(0.2), no batch norm. Output at half the input resolution (64 x 64
for 128 x 128 inputs), each pixel's feature of unit L2 norm.
"""

import torch
import torch.nn.functional as F
from jaxtyping import Float
from torch import nn

from rnr_viz.geometry.camera import Intrinsics, camera_rays_torch
from rnr_viz.model.configs import EncoderConfig


class DownResBlock(nn.Module):
    """Residual block halving the resolution: two 3x3 convs (first strided) + a strided 1x1 skip."""

    def __init__(self, cin: int, cout: int) -> None:
        super().__init__()
        self.conv1 = nn.Conv2d(cin, cout, 3, stride=2, padding=1)
        self.conv2 = nn.Conv2d(cout, cout, 3, padding=1)
        self.skip = nn.Conv2d(cin, cout, 1, stride=2)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        h = F.leaky_relu(self.conv1(x), 0.2)
        h = self.conv2(h)
        return F.leaky_relu(h + self.skip(x), 0.2)


def pixel_height(
    depth: Float[torch.Tensor, "B H W"], hfov_deg: float, camera_height: float
) -> Float[torch.Tensor, "B H W"]:
    """Height above the floor (metres) of each pixel's 3-D point for a level camera (camera +Y points down;
    z-depth ``depth``; intrinsics from ``Intrinsics.from_hfov``, the conventions' pixel centres)."""
    H, W = depth.shape[-2:]
    ray_y = camera_rays_torch(Intrinsics.from_hfov(H, W, hfov_deg), depth.device)[..., 1].to(depth.dtype)  # (H, W)
    return camera_height - ray_y * depth


class Encoder(nn.Module):
    """theta_enc: ``(rgb (B,3,H,W) in [0,1], depth (B,H,W) metres) -> feat (B,D,H/2,W/2)``, unit norm per pixel."""

    def __init__(self, cfg: EncoderConfig = EncoderConfig()) -> None:
        super().__init__()
        self.cfg = cfg
        self.stem = nn.Conv2d(cfg.in_channels + int(cfg.height_input), cfg.stem_channels, 3, padding=1)
        self.block = DownResBlock(cfg.stem_channels, cfg.block_channels)
        self.out = nn.Conv2d(cfg.block_channels, cfg.out_channels, 1)
        # channels-last convolutions measured ~2x faster on this CPU (MODEL_CARD.md)
        self.to(memory_format=torch.channels_last)

    def forward(
        self, rgb: Float[torch.Tensor, "B 3 H W"], depth: Float[torch.Tensor, "B H W"], bf16: bool = False
    ) -> Float[torch.Tensor, "B D h w"]:
        """``bf16``: convolutions under bfloat16 autocast (opt-in, faster on CPUs with AMX; the weights were trained
        in float32, so features differ slightly: ``python -m rnr_viz.bench mapping_speed`` prints by how much)."""
        if rgb.ndim != 4 or rgb.shape[1] != 3 or depth.shape != (rgb.shape[0], *rgb.shape[2:]):
            raise ValueError(f"expected rgb (B,3,H,W) and depth (B,H,W), got {tuple(rgb.shape)}, {tuple(depth.shape)}")
        d = torch.nan_to_num(depth, nan=0.0).clamp(0.0, self.cfg.max_depth) / self.cfg.max_depth
        chans = [rgb, d.unsqueeze(1)]
        if self.cfg.height_input:
            valid = (depth > 0) & torch.isfinite(depth)
            h = pixel_height(d * self.cfg.max_depth, self.cfg.hfov_deg, self.cfg.camera_height)
            chans.append(torch.where(valid, h / self.cfg.height_scale, torch.zeros_like(h)).unsqueeze(1))
        x = torch.cat(chans, 1).contiguous(memory_format=torch.channels_last)
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
            x = F.leaky_relu(self.stem(x), 0.2)
            x = self.block(x)
            x = self.out(x)
        return F.normalize(x.float(), dim=1, eps=1e-6).contiguous()
