"""Reconstruction losses and metrics of the RNR-Map autoencoder (paper eq. recon: L1 between rendered and observed
RGB-D; the depth term is weighted and restricted to valid ground-truth depth)."""

import torch
from jaxtyping import Float


def masked_l1(pred: Float[torch.Tensor, "N"], target: Float[torch.Tensor, "N"], valid: torch.Tensor) -> torch.Tensor:
    """Mean |pred - target| over ``valid`` entries (0 when none is valid)."""
    n = valid.sum()
    return ((pred - target).abs() * valid).sum() / n.clamp(min=1)


def reconstruction_loss(
    rgb: Float[torch.Tensor, "N 3"], depth: Float[torch.Tensor, "N"], gt_rgb: Float[torch.Tensor, "N 3"],
    gt_depth: Float[torch.Tensor, "N"], w_rgb: float, w_depth: float,
) -> tuple[torch.Tensor, dict[str, float]]:
    """``w_rgb * L1(rgb) + w_depth * L1(depth in metres, valid GT depth only)`` and its parts as floats."""
    l_rgb = (rgb - gt_rgb).abs().mean()
    l_depth = masked_l1(depth, gt_depth, gt_depth > 0)
    loss = w_rgb * l_rgb + w_depth * l_depth
    return loss, {"loss": loss.item(), "rgb_l1": l_rgb.item(), "depth_l1": l_depth.item()}


def psnr(rgb: Float[torch.Tensor, "N 3"], gt_rgb: Float[torch.Tensor, "N 3"]) -> float:
    """Peak signal-to-noise ratio in dB for colours in [0, 1]."""
    mse = float(((rgb - gt_rgb) ** 2).mean())
    return float("inf") if mse == 0 else -10.0 * torch.log10(torch.tensor(mse)).item()
