"""The stopper F_stop of RNR-Map (paper Sec. 5.3, supp. "Stopper F_stop"): is the agent near the target?

Inputs: the crop ``m'`` of the current RNR-Map around the agent and the target map ``m_trg``. Our crop is
**egocentric** (rotated with the agent's heading, nearest-cell sampling, :func:`egocentric_crop`), so it is laid out
like ``m_trg`` (camera at the centre looking towards row 0); it has m_trg's odd side (33 cells, 8.25 m) so the agent
sits on the centre cell. Each map gets an observed-mask channel.

Network (as the supplementary's diagram, with a smaller embedding for the CPU): a strided 3x3 conv stem per input
(33 x 33 -> 17 x 17 tokens of ``embed_dim``; the paper attends over all 32 x 32 = 1024 latent codes), learned
positional embeddings, one pre-norm self-attention block per sequence (LayerNorm + ``nn.MultiheadAttention`` + residual, MLP), a
cross-attention block (crop tokens attend to target tokens), the tokens unflattened to the grid, four conv layers and
a linear layer -> one logit of "within ``radius`` of the target".

Our addition (``corr_rotations > 0``, default): the pose-searched correlation of m_trg with the crop
(:func:`pose_correlation`, parameter-free, the F_loc correlation on raw latents) as one more channel of the conv head
and three summary numbers for the linear layer. Without it the attention network stayed at chance on our data
(validation BCE ln 2 after 300 steps, twice) although the hand-made correlation alone reaches ROC AUC 0.73.
"""

import math
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import torch
import torch.nn.functional as F
from jaxtyping import Float
from torch import nn

from rnr_viz.model.checkpoint import check_encoder_fingerprint, load_weights, read_payload, save_module

STOPPER_FORMAT = 3
"""Version of the checkpoint layout written by :func:`save_stopper`."""


@dataclass(frozen=True)
class StopperConfig:
    """Architecture of F_stop."""

    latent_dim: int = 32
    """RNR-Map channels D."""
    cells: int = 33
    """Side of the crop and of m_trg, cells (odd)."""
    cell_size: float = 0.25
    """RNR-Map cell size, metres."""
    embed_dim: int = 64
    """Token width."""
    heads: int = 4
    """Attention heads."""
    stem_stride: int = 2
    """Stride of the tokenising conv (2: 17 x 17 tokens)."""
    conv_channels: int = 64
    """Channels of the four-layer conv head."""
    radius: float = 1.0
    """Training label: a query within this many metres of the agent is positive (the success radius)."""
    corr_rotations: int = 18
    """Orientations of the pose-searched correlation (:func:`pose_correlation`) fed to the head (0 = off)."""
    corr_pool: int = 2
    """The correlation runs on maps pooled this many cells to one (2: 0.5 m, 4x cheaper than full resolution)."""
    corr_near: int = 2
    """Shifts within this many pooled cells of the agent count as "near" in the correlation's summary numbers."""

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @staticmethod
    def from_dict(d: dict[str, Any]) -> "StopperConfig":
        try:
            return StopperConfig(**d)
        except TypeError as e:
            raise ValueError(f"bad StopperConfig dict: {e}") from e


def egocentric_crop(latents: Float[torch.Tensor, "B D Hm Wm"], counts: Float[torch.Tensor, "B Hm Wm"],
                    pose: Float[torch.Tensor, "B 3"], cells: int, cell_size: float
                    ) -> tuple[Float[torch.Tensor, "B D n n"], Float[torch.Tensor, "B n n"]]:
    """The ``cells x cells`` window of the map around each agent pose (x_m, z_m, yaw), rotated so the agent looks
    towards row 0 (nearest-cell sampling; outside the map: unobserved).

    Crop cell (i, j) holds the map at the agent-frame point (x_a, z_a) = ((j - n//2) s, (i - n//2) s).
    """
    if cells % 2 != 1:
        raise ValueError(f"crop side must be odd, got {cells}")
    B, D, Hm, Wm = latents.shape
    off = (torch.arange(cells, dtype=latents.dtype, device=latents.device) - cells // 2) * cell_size
    za, xa = torch.meshgrid(off, off, indexing="ij")  # (n, n)
    x, z, yaw = pose[:, 0, None, None], pose[:, 1, None, None], pose[:, 2, None, None]
    c, s = torch.cos(yaw), torch.sin(yaw)
    xm = x + c * xa + s * za
    zm = z - s * xa + c * za
    col = xm / cell_size + Wm // 2
    row = zm / cell_size + Hm // 2
    grid = torch.stack([2 * col / (Wm - 1) - 1, 2 * row / (Hm - 1) - 1], -1)  # (B, n, n, 2), align_corners=True
    inp = torch.cat([latents, counts.unsqueeze(1)], 1)
    out = F.grid_sample(inp, grid, mode="nearest", padding_mode="zeros", align_corners=True)
    return out[:, :D], out[:, D]


def _pool_observed(lat: torch.Tensor, cnt: torch.Tensor, k: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Mean latent of the observed cells in each k x k block (ceil: 33 -> 17 for k = 2) and the block's observed
    mask; unobserved cells and blocks are zero."""
    obs = (cnt > 0).to(lat.dtype)[:, None]
    if k == 1:
        return lat * obs, obs[:, 0]
    s = F.avg_pool2d(lat * obs, k, k, ceil_mode=True)
    m = F.avg_pool2d(obs, k, k, ceil_mode=True)
    return s / m.clamp_min(1e-6) * (m > 0), (m[:, 0] > 0).to(lat.dtype)


def pose_correlation(crop_lat: Float[torch.Tensor, "B D n n"], crop_cnt: Float[torch.Tensor, "B n n"],
                     q_lat: Float[torch.Tensor, "B D n n"], q_cnt: Float[torch.Tensor, "B n n"], rotations: int,
                     pool: int = 2, chunk: int = 64) -> Float[torch.Tensor, "B m m"]:
    """How well m_trg explains the crop when its camera stands at each cell of the crop, best over ``rotations``
    headings, on maps pooled ``pool`` x ``pool`` (m = ceil(n / pool), every shift of the pooled grid):
    ``out[y, x] = max_r sum_{i,j} <crop[y+i-p, x+j-p], Rot_r(m_trg)[i, j]> / |observed Rot_r(m_trg)|`` (p = m // 2).
    Parameter-free: the F_loc correlation on raw latents, restricted to the crop. A target near the agent peaks near
    the centre. Measured on the F_stop val cache: the best value within 1 m of the centre alone separates near from
    far targets with ROC AUC 0.73 (full resolution 0.74 at 4x the cost; 6 ms per sample on one core at pool 2)."""
    return correlate_rotated(crop_lat, crop_cnt, rotated_target(q_lat, q_cnt, rotations, pool), pool, chunk)


def rotated_target(q_lat: Float[torch.Tensor, "B D n n"], q_cnt: Float[torch.Tensor, "B n n"], rotations: int,
                   pool: int = 2) -> Float[torch.Tensor, "B R D+1 m m"]:
    """The target maps of :func:`pose_correlation`, pooled, with their observed mask, at each of the ``rotations``
    headings (the per-target part of the correlation: an episode computes it once)."""
    from rnr_viz.model.query import rotate_all

    ql, qo = _pool_observed(q_lat, q_cnt, pool)
    return rotate_all(torch.cat([ql, qo[:, None]], 1), rotations)  # (B, R, D + 1, m, m)


def correlate_rotated(crop_lat: Float[torch.Tensor, "B D n n"], crop_cnt: Float[torch.Tensor, "B n n"],
                      rot: Float[torch.Tensor, "B R D+1 m m"], pool: int = 2, chunk: int = 64
                      ) -> Float[torch.Tensor, "B m m"]:
    """:func:`pose_correlation` of the crops with :func:`rotated_target`'s output."""
    cl, _ = _pool_observed(crop_lat, crop_cnt, pool)
    B, D, m, _ = cl.shape
    p = m // 2
    rotations = rot.shape[1]
    outs = []
    for b in range(0, B, chunk):  # one grouped conv per chunk: group = sample, its R rotated targets as filters
        k = min(chunk, B - b)
        w = rot[b:b + k, :, :-1].reshape(k * rotations, D, m, m)
        x = F.pad(cl[b:b + k], (p, p, p, p)).reshape(1, k * D, m + 2 * p, m + 2 * p)
        outs.append(F.conv2d(x, w, groups=k).view(k, rotations, m, m))
    corr = torch.cat(outs) / rot[:, :, -1].sum((-2, -1))[..., None, None].clamp_min(1.0)
    return corr.amax(1)


@dataclass
class TargetFeatures:
    """F_stop's per-target part for a batch of target maps (:meth:`Stopper.target_features`): it depends on m_trg
    alone, so an episode computes it once and every step reuses it (the same values as computing it anew)."""

    tokens: Float[torch.Tensor, "B T E"]
    """Target tokens after their self-attention block."""
    tokens_unit: Float[torch.Tensor, "B T E"]
    """... L2-normalised."""
    observed: Float[torch.Tensor, "B T"]
    """Token cells with an observed target cell nearby (1) or not (0)."""
    rotated: Float[torch.Tensor, "B R D+1 m m"] | None
    """:func:`rotated_target` (None without the correlation)."""


class _Block(nn.Module):
    """Pre-norm transformer block: x + Attn(LN(x), LN(ctx)), then x + MLP(LN(x)) (pre-norm trains from scratch
    more readily than post-norm; measured on F_stop: post-norm sat at BCE ln 2 for hundreds of steps)."""

    def __init__(self, dim: int, heads: int) -> None:
        super().__init__()
        self.attn = nn.MultiheadAttention(dim, heads, batch_first=True)
        self.n1, self.n2, self.nc = nn.LayerNorm(dim), nn.LayerNorm(dim), nn.LayerNorm(dim)
        self.mlp = nn.Sequential(nn.Linear(dim, 2 * dim), nn.GELU(), nn.Linear(2 * dim, dim))

    def forward(self, x: torch.Tensor, ctx: torch.Tensor | None = None) -> torch.Tensor:
        h = self.n1(x)
        kv = h if ctx is None else self.nc(ctx)
        x = x + self.attn(h, kv, kv, need_weights=False)[0]
        return x + self.mlp(self.n2(x))


class Stopper(nn.Module):
    """F_stop: ``(crop, m_trg) -> logit`` (see module docstring)."""

    def __init__(self, cfg: StopperConfig = StopperConfig()) -> None:
        super().__init__()
        self.cfg = cfg
        self.gate_threshold = 0.5
        """Probability at which the agent opens the last mile (set from the checkpoint by :func:`load_stopper`)."""
        E, D = cfg.embed_dim, cfg.latent_dim
        self.stem_map = nn.Conv2d(D + 1, E, 3, cfg.stem_stride, 1)
        self.stem_trg = nn.Conv2d(D + 1, E, 3, cfg.stem_stride, 1)
        self.side = math.ceil(cfg.cells / cfg.stem_stride)
        T = self.side * self.side
        self.pos_map = nn.Parameter(torch.randn(1, T, E) * 0.02)
        self.pos_trg = nn.Parameter(torch.randn(1, T, E) * 0.02)
        self.self_map, self.self_trg, self.cross = _Block(E, cfg.heads), _Block(E, cfg.heads), _Block(E, cfg.heads)
        C = cfg.conv_channels
        self.n_corr = 1 if cfg.corr_rotations > 0 else 0
        self.convs = nn.Sequential(
            nn.Conv2d(E + 1 + self.n_corr, C, 3, 1, 1), nn.ReLU(inplace=True), nn.Conv2d(C, C, 3, 2, 1), nn.ReLU(inplace=True),
            nn.Conv2d(C, C, 3, 2, 1), nn.ReLU(inplace=True), nn.Conv2d(C, C, 3, 2, 1), nn.ReLU(inplace=True))
        self.head = nn.Linear(C + 3 * self.n_corr, 1)

    def _tokens(self, stem: nn.Conv2d, pos: torch.Tensor, lat: torch.Tensor, cnt: torch.Tensor) -> torch.Tensor:
        obs = (cnt > 0).to(lat.dtype).unsqueeze(1)
        x = stem(torch.cat([lat * obs, obs], 1))  # (B, E, s, s)
        return x.flatten(2).transpose(1, 2) + pos

    def target_features(self, q_lat: Float[torch.Tensor, "B D n n"], q_cnt: Float[torch.Tensor, "B n n"],
                        rotated: bool = True) -> TargetFeatures:
        """The per-target part of :meth:`forward` (see :class:`TargetFeatures`); ``rotated=False`` leaves out the
        correlation's rotated targets (for callers that pass the correlation itself)."""
        self._check("q_lat", q_lat)
        xt = self.self_trg(self._tokens(self.stem_trg, self.pos_trg, q_lat, q_cnt))
        t_obs = F.max_pool2d((q_cnt > 0).to(xt.dtype)[:, None], 3, self.cfg.stem_stride, 1).flatten(1)  # (B, Tt)
        rot = rotated_target(q_lat, q_cnt, self.cfg.corr_rotations, self.cfg.corr_pool) if self.n_corr and rotated \
            else None
        return TargetFeatures(xt, F.normalize(xt, dim=-1), t_obs, rot)

    def _check(self, name: str, t: torch.Tensor) -> None:
        n = self.cfg.cells
        if t.ndim != 4 or t.shape[1:] != (self.cfg.latent_dim, n, n):
            raise ValueError(f"{name} must be (B, {self.cfg.latent_dim}, {n}, {n}), got {tuple(t.shape)}")

    def forward(self, crop_lat: Float[torch.Tensor, "B D n n"], crop_cnt: Float[torch.Tensor, "B n n"],
                q_lat: Float[torch.Tensor, "B D n n"] | None, q_cnt: Float[torch.Tensor, "B n n"] | None,
                corr: Float[torch.Tensor, "B m m"] | None = None, target: TargetFeatures | None = None
                ) -> Float[torch.Tensor, "B"]:
        """Logits of "near the target" for a batch of egocentric crops and target maps; ``corr`` is
        :meth:`correlation` of the same inputs when the caller has it (training caches it), else computed here;
        ``target`` is :meth:`target_features` of ``(q_lat, q_cnt)`` when the caller has it (then they may be None)."""
        self._check("crop_lat", crop_lat)
        if target is None:
            if q_lat is None or q_cnt is None:
                raise ValueError("F_stop needs the target map (q_lat, q_cnt) or its target_features")
            target = self.target_features(q_lat, q_cnt, rotated=corr is None)
        xm = self.self_map(self._tokens(self.stem_map, self.pos_map, crop_lat, crop_cnt))
        xt = target.tokens
        y = self.cross(xm, xt)
        B, T, E = y.shape
        # matching evidence attention cannot express (its weights sum to 1): each crop token's best cosine
        # similarity to an observed target token
        sim = F.normalize(xm, dim=-1) @ target.tokens_unit.transpose(1, 2)  # (B, Tm, Tt)
        best = sim.masked_fill(target.observed[:, None, :] < 0.5, -1.0).amax(-1)  # (B, Tm)
        g = torch.cat([y.transpose(1, 2), best[:, None]], 1).reshape(B, E + 1, self.side, self.side)
        extra: list[torch.Tensor] = []
        if self.n_corr:
            # the pose-searched correlation: as a map for the convs (resized to the token grid) and as three summary
            # numbers for the head (best near the agent, best anywhere, their difference)
            if corr is None and target.rotated is None:
                raise ValueError("target_features were computed without the rotated targets: pass corr")
            pc = corr if corr is not None else correlate_rotated(crop_lat, crop_cnt, target.rotated, self.cfg.corr_pool)
            p, r = pc.shape[-1] // 2, self.cfg.corr_near
            near = pc[:, p - r:p + r + 1, p - r:p + r + 1].amax((-2, -1))
            anywhere = pc.amax((-2, -1))
            g = torch.cat([g, F.interpolate(pc[:, None], size=(self.side, self.side), mode="nearest")], 1)
            extra = [torch.stack([near, anywhere, near - anywhere], -1) * 10.0]
        g = self.convs(g).mean((2, 3))
        return self.head(torch.cat([g, *extra], -1)).squeeze(-1)

    @torch.no_grad()
    def correlation(self, crop_lat: torch.Tensor, crop_cnt: torch.Tensor, q_lat: torch.Tensor,
                    q_cnt: torch.Tensor) -> Float[torch.Tensor, "B m m"]:
        """:func:`pose_correlation` with this model's settings (no parameters, no gradient)."""
        return pose_correlation(crop_lat, crop_cnt, q_lat, q_cnt, self.cfg.corr_rotations, self.cfg.corr_pool)

    @torch.no_grad()
    def probability(self, latents: Float[torch.Tensor, "D Hm Wm"], counts: Float[torch.Tensor, "Hm Wm"],
                    pose: Float[torch.Tensor, "3"], q_lat: Float[torch.Tensor, "D n n"] | None,
                    q_cnt: Float[torch.Tensor, "n n"] | None, target: TargetFeatures | None = None) -> float:
        """P(near the target) for one map, agent pose (map frame) and target map (eval mode); ``target``:
        :meth:`target_features` of ``(q_lat[None], q_cnt[None])`` computed once for the episode."""
        lat, cnt = egocentric_crop(latents[None], counts[None], pose.reshape(1, 3).to(latents.dtype),
                                   self.cfg.cells, self.cfg.cell_size)
        if target is None:
            if q_lat is None or q_cnt is None:
                raise ValueError("F_stop needs the target map (q_lat, q_cnt) or its target_features")
            q_lat, q_cnt = q_lat[None], q_cnt[None]
        return float(torch.sigmoid(self(lat, cnt, q_lat, q_cnt, target=target))[0])


def save_stopper(model: Stopper, path: str | Path, meta: dict[str, Any] | None = None) -> Path:
    """Write ``{format, config, state_dict, meta}`` (parent dirs created, atomic)."""
    return save_module(model, model.cfg.to_dict(), STOPPER_FORMAT, path, meta)


def load_stopper(path: str | Path, encoder_fingerprint: str | None = None) -> Stopper:
    """Rebuild F_stop from :func:`save_stopper` output (eval mode); FileNotFoundError / ValueError name the path.
    ``model.gate_threshold`` is the probability calibrated on validation at training's end (meta
    ``gate_threshold``; 0.5 when the checkpoint has none). With ``encoder_fingerprint``
    (``RNRMap.encoder_fingerprint()``), ValueError when it was trained on another encoder."""
    p = read_payload(path, STOPPER_FORMAT, "F_stop")
    check_encoder_fingerprint(p.get("meta"), encoder_fingerprint, "F_stop", path)
    model = load_weights(Stopper(StopperConfig.from_dict(p["config"])), p, path)
    model.gate_threshold = float((p.get("meta") or {}).get("gate_threshold", 0.5))
    return model


def default_stopper_path() -> Path:
    """Where the shipped F_stop weights live (``rnr_viz/weights/stopper.pt``; may not exist)."""
    return Path(__file__).resolve().parents[1] / "weights" / "stopper.pt"
