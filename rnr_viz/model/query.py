"""The query map m_trg of F_loc (paper Sec. 4.1, supp. C): the target RGB-D embedded alone at the origin, and its
rotations Rot_r to R orientations.

m_trg = F_reg(I_trg, p_0): the query frame registered at the identity pose into a fresh map, of which only the
``cells x cells`` window centred on the camera's cell is kept (the paper keeps 32 x 32; we keep an **odd** size, 33 by
default, so the camera cell is the exact centre: rotations about it are then exact permutations for multiples of
90 deg and the 'same'-padded correlation puts its peak on the camera cell, not half a cell off).

Rotation convention (tested in tests/model/test_localizer.py): ``Rot(q, a)`` is the query map as it appears in the map
frame when the query camera stands at yaw ``a`` (conventions: positive yaw turns left, counter-clockwise seen from
above; rows grow with +Z, columns with +X). A query-frame point at centred indices (i, j) = (row, col) lands at
``j' = cos(a) j + sin(a) i``, ``i' = -sin(a) j + cos(a) i`` (``Pose2D.rotation``), so for ``a = +90 deg``
``Rot(q)[i', j'] = q[j', -i']`` which is ``torch.rot90(q, k=1, dims=(-2, -1))``. Other angles use bilinear
``grid_sample`` with the inverse map ``j = c j' - s i'``, ``i = s j' + c i'`` (align_corners=True on an odd grid,
zeros outside).
"""

import math

import torch
import torch.nn.functional as F
from jaxtyping import Float

from rnr_viz.geometry.camera import Intrinsics
from rnr_viz.geometry.transforms import pose2d_to_cam_torch
from rnr_viz.model.registration import depth_to_feature_res, register_frame

QUERY_CELLS: int = 33
"""Default side of the kept query window, cells (odd; see module docstring)."""


def embed_query(
    feat: Float[torch.Tensor, "B D h w"], depth: Float[torch.Tensor, "B H W"], K: Intrinsics,
    cells: int = QUERY_CELLS, cell_size: float = 0.25, max_depth: float = 10.0,
) -> tuple[Float[torch.Tensor, "B D c c"], Float[torch.Tensor, "B c c"]]:
    """m_trg of encoded query frames: registered at the origin pose into a ``cells x cells`` map (camera at the centre).

    Args:
        feat: encoder features of the query frames (B, D, h, w).
        depth: full-resolution z-depth (B, H, W), metres.
        K: full-image intrinsics.
        cells: window side (odd).
        cell_size: metres per cell.
        max_depth: depth validity limit, metres.
    """
    if cells % 2 != 1:
        raise ValueError(f"query window must have an odd side (camera cell at the centre), got {cells}")
    B, _, h, w = feat.shape
    T = pose2d_to_cam_torch(torch.zeros(B, 3, dtype=feat.dtype, device=feat.device))
    return register_frame(feat, depth_to_feature_res(depth, h, w), K.scaled(h, w), T, cells, cell_size, max_depth)


def rotation_angles(R: int) -> Float[torch.Tensor, "R"]:
    """The R orientations ``2 pi r / R`` (radians, yaw convention) of Rot_r."""
    return torch.arange(R, dtype=torch.float32) * (2.0 * math.pi / R)


def rotate_grid(q: Float[torch.Tensor, "B C n n"], angle: float) -> Float[torch.Tensor, "B C n n"]:
    """Rot(q, angle): exact ``rot90`` for multiples of 90 deg, bilinear otherwise (convention in module docstring)."""
    n = q.shape[-1]
    if q.shape[-2] != n or n % 2 != 1:
        raise ValueError(f"rotation needs square odd-sized maps, got {tuple(q.shape[-2:])}")
    quarter = angle / (math.pi / 2.0)
    k = round(quarter)
    if abs(quarter - k) < 1e-9:
        return torch.rot90(q, k % 4, dims=(-2, -1))
    c, s = math.cos(angle), math.sin(angle)
    # output (x' = col, y' = row) samples the input at (x, y) = (c x' - s y', s x' + c y')
    theta = torch.tensor([[c, -s, 0.0], [s, c, 0.0]], dtype=q.dtype, device=q.device)
    grid = F.affine_grid(theta.expand(q.shape[0], 2, 3), list(q.shape), align_corners=True)
    return F.grid_sample(q, grid, mode="bilinear", padding_mode="zeros", align_corners=True)


def rotate_all(q: Float[torch.Tensor, "B C n n"], R: int) -> Float[torch.Tensor, "B R C n n"]:
    """{Rot_r(q)}_r for the R orientations of :func:`rotation_angles` (one batched grid_sample; the multiples of
    90 deg replaced by their exact rot90)."""
    B, C, n, _ = q.shape
    if q.shape[-2] != n or n % 2 != 1:
        raise ValueError(f"rotation needs square odd-sized maps, got {tuple(q.shape[-2:])}")
    a = rotation_angles(R).to(q.device, q.dtype)
    c, s, z = torch.cos(a), torch.sin(a), torch.zeros_like(a)
    theta = torch.stack([torch.stack([c, -s, z], -1), torch.stack([s, c, z], -1)], -2)  # (R, 2, 3)
    grid = F.affine_grid(theta.repeat(B, 1, 1), [B * R, C, n, n], align_corners=True)
    qr = q.unsqueeze(1).expand(B, R, C, n, n).reshape(B * R, C, n, n)
    out = F.grid_sample(qr, grid, mode="bilinear", padding_mode="zeros", align_corners=True).view(B, R, C, n, n)
    if R % 4 == 0:
        exact = torch.stack([torch.rot90(q, k, dims=(-2, -1)) for k in range(4)], 1)  # (B, 4, C, n, n)
        idx = torch.arange(4, device=q.device) * (R // 4)
        out = out.index_copy(1, idx, exact)
    return out
