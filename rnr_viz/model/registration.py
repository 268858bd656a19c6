"""Registration F_reg and map integration F_map of RNR-Map (paper Sec. 3, eqs. inverse projection, map_pixel, F_map).

Every pixel feature with a valid depth is back-projected into the map frame and averaged into the cell below it
(height ignored: the 2.5-D map). ``row = round(z_m / s) + Hm // 2``, ``col = round(x_m / s) + Wm // 2``.
Fusion across frames is the paper's count-weighted mean, without the reference code's count-1 dilution: a cell is
observed iff its count > 0, and never-seen cells keep value 0 and count 0.

Depth for the back-projection is the full-resolution depth resized to the feature resolution by nearest-neighbour
sampling (:func:`depth_to_feature_res`): it never mixes depths across object edges (averaging or bilinear would
create points floating between a foreground edge and the background).
"""

import torch
import torch.nn.functional as F
from jaxtyping import Float

from rnr_viz.geometry.camera import Intrinsics, camera_rays_torch


def depth_to_feature_res(depth: Float[torch.Tensor, "B H W"], h: int, w: int) -> Float[torch.Tensor, "B h w"]:
    """Nearest-neighbour resize of a z-depth image to the feature resolution (invalid pixels stay invalid)."""
    if depth.shape[-2:] == (h, w):
        return depth
    return F.interpolate(depth.unsqueeze(1), size=(h, w), mode="nearest").squeeze(1)


def project_to_cells(
    depth: Float[torch.Tensor, "B h w"],
    K_feat: Intrinsics,
    T_map_cam: Float[torch.Tensor, "B 4 4"],
    cells: int,
    cell_size: float,
    max_depth: float,
    map_ids: torch.Tensor | None = None,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Flat cell index (B*h*w,) over stacked (maps, cells*cells) tables and validity mask (B*h*w,) of every pixel.

    Frame ``i`` goes to map ``map_ids[i]`` (default: map ``i``)."""
    B, h, w = depth.shape
    if K_feat.hw != (h, w):
        raise ValueError(f"K_feat is {K_feat.hw} but depth is {(h, w)}")
    rays = camera_rays_torch(K_feat, depth.device).to(depth.dtype)  # (h, w, 3), z = 1
    d = depth.detach()
    valid = torch.isfinite(d) & (d > 0) & (d < max_depth)
    d = torch.where(valid, d, torch.zeros_like(d))
    p_cam = rays.unsqueeze(0) * d.unsqueeze(-1)  # (B, h, w, 3)
    T = T_map_cam.detach().to(depth.dtype)
    p_map = torch.einsum("bij,bhwj->bhwi", T[:, :3, :3], p_cam) + T[:, None, None, :3, 3]
    col = torch.floor(p_map[..., 0] / cell_size + 0.5).long() + cells // 2
    row = torch.floor(p_map[..., 2] / cell_size + 0.5).long() + cells // 2
    valid = valid & (row >= 0) & (row < cells) & (col >= 0) & (col < cells)
    b = (torch.arange(B, device=depth.device) if map_ids is None else map_ids.to(depth.device)).view(B, 1, 1)
    flat = (b * cells + row.clamp(0, cells - 1)) * cells + col.clamp(0, cells - 1)
    return flat.reshape(-1), valid.reshape(-1)


def register_frame(
    feat: Float[torch.Tensor, "B D h w"],
    depth: Float[torch.Tensor, "B h w"],
    K_feat: Intrinsics,
    T_map_cam: Float[torch.Tensor, "B 4 4"],
    cells: int = 128,
    cell_size: float = 0.25,
    max_depth: float = 10.0,
    map_ids: torch.Tensor | None = None,
    num_maps: int | None = None,
) -> tuple[Float[torch.Tensor, "M D Hm Wm"], Float[torch.Tensor, "M Hm Wm"]]:
    """F_reg: per-frame local map (mean feature per cell) and local count (number of pixels per cell).

    Args:
        feat: pixel features at feature resolution.
        depth: z-depth in metres at the same resolution; <= 0, >= max_depth or NaN is not registered.
        K_feat: intrinsics scaled to (h, w).
        T_map_cam: OpenCV camera to map frame, per batch item.
        cells: map side Hm = Wm.
        cell_size: metres per cell.
        max_depth: depth validity limit, metres.
        map_ids: optional (B,) index of the map each frame is registered into (default: one map per frame). Putting
            all frames of a sequence into one map gives exactly the sequential F_map result (the count-weighted mean
            of per-frame means is the mean over all pixels of the cell) in one scatter.
        num_maps: number of output maps M (required with ``map_ids``).

    Returns:
        ``(local_map, local_count)``; differentiable w.r.t. ``feat`` (not w.r.t. depth or pose: cells are discrete).
    """
    B, D, h, w = feat.shape
    if depth.shape != (B, h, w):
        raise ValueError(f"depth must be {(B, h, w)} (feature resolution), got {tuple(depth.shape)}")
    if (map_ids is None) != (num_maps is None):
        raise ValueError("map_ids and num_maps go together")
    M = B if num_maps is None else num_maps
    flat, valid = project_to_cells(depth, K_feat, T_map_cam, cells, cell_size, max_depth, map_ids)
    idx = flat[valid]
    src = feat.permute(0, 2, 3, 1).reshape(-1, D)[valid]
    sums = feat.new_zeros(M * cells * cells, D).index_add_(0, idx, src)
    count = torch.bincount(idx, minlength=M * cells * cells).to(feat.dtype)
    mean = sums / count.clamp(min=1.0).unsqueeze(1)
    local_map = mean.view(M, cells, cells, D).permute(0, 3, 1, 2)
    return local_map, count.view(M, cells, cells)


def fuse(
    map_: Float[torch.Tensor, "*B D Hm Wm"],
    count: Float[torch.Tensor, "*B Hm Wm"],
    local_map: Float[torch.Tensor, "*B D Hm Wm"],
    local_count: Float[torch.Tensor, "*B Hm Wm"],
) -> tuple[Float[torch.Tensor, "*B D Hm Wm"], Float[torch.Tensor, "*B Hm Wm"]]:
    """F_map: ``m_t = (m_l n_l + m_{t-1} n_{t-1}) / (n_l + n_{t-1})``, ``n_t = n_l + n_{t-1}`` (0 where both are 0)."""
    if map_.shape != local_map.shape or count.shape != local_count.shape:
        raise ValueError(f"shape mismatch: {tuple(map_.shape)} vs {tuple(local_map.shape)}")
    n = count + local_count
    num = local_map * local_count.unsqueeze(-3) + map_ * count.unsqueeze(-3)
    fused = num / n.clamp(min=1e-12).unsqueeze(-3)
    fused = torch.where((n > 0).unsqueeze(-3), fused, torch.zeros_like(fused))
    return fused, n


def fuse_frame(
    map_: Float[torch.Tensor, "D Hm Wm"],
    count: Float[torch.Tensor, "Hm Wm"],
    feat: Float[torch.Tensor, "D h w"],
    depth: Float[torch.Tensor, "h w"],
    K_feat: Intrinsics,
    T_map_cam: Float[torch.Tensor, "4 4"],
    cell_size: float = 0.25,
    max_depth: float = 10.0,
) -> tuple[Float[torch.Tensor, "D Hm Wm"], Float[torch.Tensor, "Hm Wm"]]:
    """F_reg + F_map of one frame touching only the cells it sees: the same values as
    ``fuse(map_, count, *register_frame(...))`` (the same equation on the frame's cells; every other cell is copied)
    without the passes over the whole map. Inputs are not modified (new tensors are returned)."""
    D, Hm, Wm = map_.shape
    flat, valid = project_to_cells(depth.unsqueeze(0), K_feat, T_map_cam.unsqueeze(0), Hm, cell_size, max_depth)
    idx = flat[valid]
    map_flat, cnt_flat = map_.reshape(D, Hm * Wm), count.reshape(Hm * Wm)
    if idx.numel() == 0:
        return map_.clone(), count.clone()
    cells, inv = torch.unique(idx, return_inverse=True)
    src = feat.reshape(D, -1).t()[valid]  # (N, D)
    n_l = torch.bincount(inv, minlength=cells.numel()).to(feat.dtype)  # (U,)
    m_l = feat.new_zeros(cells.numel(), D).index_add_(0, inv, src) / n_l.unsqueeze(1)  # per-frame cell means
    n_old = cnt_flat[cells]
    n = n_old + n_l
    fused = (m_l * n_l.unsqueeze(1) + map_flat[:, cells].t() * n_old.unsqueeze(1)) / n.unsqueeze(1)  # (U, D)
    out_map = map_flat.index_copy(1, cells, fused.t().to(map_.dtype))
    out_cnt = cnt_flat.index_copy(0, cells, n.to(count.dtype))
    return out_map.view(D, Hm, Wm), out_cnt.view(Hm, Wm)
