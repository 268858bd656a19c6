"""Image-based localization F_loc of RNR-Map (paper Sec. 4.1, eq. F_loc; supp. C):
``F_loc(m, m_trg) = F_E(Conv(F_k(m), {Rot_r(F_q(m_trg))}_r))``.

* F_k, F_q: two small U-Nets (widths 32 -> 64 -> 64, batch norm, bilinear up-sampling; the authors' are
  32 -> 256, 17 M parameters together with the heads) with an identity-initialised 1x1 skip and a zero-initialised
  last layer, so an untrained F_loc is the raw latent correlation. Their outputs are zeroed on unobserved cells, so the
  correlation only sums over cells observed in both maps.
* Conv: the R rotated query maps (R = 18 by default, 20 deg apart; the paper's 36 is a config value) (:mod:`rnr_viz.model.query`) cross-correlated with the key map, 'same' padding,
  computed with real FFTs (the key map's transform once, summed over channels by a complex batched matmul); divided by
  the number of observed query cells. Output (N, R, Hm, Wm); channel r = query yaw 2 pi r / R in the map frame, cell
  (u, v) = query camera at that cell.
* F_E1 (heatmap): conv 3x3 R -> 16, GroupNorm, ReLU, conv 3x3 16 -> 16, ReLU, conv 1x1 -> 1, plus a learned scale
  times the best correlation over rotations; unobserved cells masked, softmax over cells.
* F_E2 (heading): conv 3x3 stride 2 R -> 32, GN, ReLU, conv 3x3 32 -> 32, GN, ReLU, pooled with the (down-sampled)
  heatmap as attention, concatenated with the heatmap-weighted rotation profile (R values), MLP -> 18 bins of
  20 deg (bin k centred on yaw 20 k deg). Alternative read-out (``heading_from='corr'``): the best rotation channel at
  the argmax cell.

Loss (paper eq. loc): ``KL(E_gt || E) + CE(heading bin)``; see :func:`localization_loss`.
"""

import math
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import torch
import torch.nn.functional as F
from jaxtyping import Float
from torch import nn

from rnr_viz.model.checkpoint import check_encoder_fingerprint, load_weights, read_payload, save_module
from rnr_viz.model.query import QUERY_CELLS, rotate_all

if TYPE_CHECKING:
    from rnr_viz.model.rnr_map import RNRMap


@dataclass(frozen=True)
class LocalizerConfig:
    """Architecture of F_loc."""

    latent_dim: int = 32
    """RNR-Map channels D (input of F_k / F_q)."""
    widths: tuple[int, int, int] = (32, 64, 64)
    """U-Net channels at full, 1/2 and 1/4 resolution."""
    feat_dim: int = 8
    """Output channels of F_k / F_q (correlated channels; the identity-initialised skip keeps the first ones).
    8 with R = 18 measured 5x faster than 16 with R = 36 (LOCALIZER_CARD.md)."""
    rotations: int = 18
    """Query orientations R (20 deg steps, the heading-bin width; the paper uses 36)."""
    heading_bins: int = 18
    """Heading classes (20 deg bins)."""
    query_cells: int = QUERY_CELLS
    """Side of m_trg, cells (odd)."""
    head_hidden: int = 16
    """Channels of the heatmap head F_E1."""
    heading_hidden: int = 32
    """Channels of the heading head F_E2."""
    init_corr_scale: float = 20.0
    """Initial weight of the raw best-rotation correlation in the heatmap logits."""
    window_margin: int = 4
    """Cells kept around the observed cells' bounding box (see :func:`observed_window`)."""
    support_dilation: int = 2
    """The heatmap covers the observed cells and the cells within this many (Chebyshev) of one
    (:func:`heatmap_support`): a camera never sees the floor it stands on, and the query's own cell was unobserved
    in 25.5 % of the test queries (measured, LOCALIZER_CARD.md). 0 = observed cells only."""

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @staticmethod
    def from_dict(d: dict[str, Any]) -> "LocalizerConfig":
        try:
            d = dict(d)
            if "widths" in d:
                d["widths"] = tuple(d["widths"])
            return LocalizerConfig(**d)
        except TypeError as e:
            raise ValueError(f"bad LocalizerConfig dict: {e}") from e


def _conv_bn(cin: int, cout: int, stride: int = 1) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(cin, cout, 3, stride, 1, bias=False), nn.BatchNorm2d(cout), nn.ReLU(inplace=True))


class UNet(nn.Module):
    """Three-level U-Net ``cin -> cout`` at the input resolution, ``out = skip(x) + head(unet(x))``."""

    def __init__(self, cin: int, widths: tuple[int, int, int], cout: int) -> None:
        super().__init__()
        w1, w2, w3 = widths
        self.inc, self.down1, self.down2 = _conv_bn(cin, w1), _conv_bn(w1, w2, 2), _conv_bn(w2, w3, 2)
        self.up2, self.up1 = _conv_bn(w3 + w2, w2), _conv_bn(w2 + w1, w1)
        self.head = nn.Conv2d(w1, cout, 1)
        nn.init.zeros_(self.head.weight)
        nn.init.zeros_(self.head.bias)
        self.skip = nn.Conv2d(cin, cout, 1, bias=False)
        with torch.no_grad():
            self.skip.weight.zero_()
            for i in range(min(cin, cout)):
                self.skip.weight[i, i] = 1.0

    def forward(self, x: Float[torch.Tensor, "B C H W"]) -> Float[torch.Tensor, "B O H W"]:
        x = x.contiguous(memory_format=torch.channels_last)
        x1 = self.inc(x)
        x2 = self.down1(x1)
        x3 = self.down2(x2)
        u2 = self.up2(torch.cat([F.interpolate(x3, size=x2.shape[-2:], mode="bilinear", align_corners=False), x2], 1))
        u1 = self.up1(torch.cat([F.interpolate(u2, size=x1.shape[-2:], mode="bilinear", align_corners=False), x1], 1))
        return self.skip(x) + self.head(u1)


def _fast_len(n: int) -> int:
    """Smallest FFT-friendly length >= n (multiple of 16)."""
    return int(math.ceil(n / 16.0) * 16)


def observed_window(counts: Float[torch.Tensor, "B Hm Wm"], n: int, margin: int) -> tuple[int, int, int, int]:
    """Rows [r0, r1) and cols [c0, c1) of the map F_loc processes: the bounding box of the cells observed in any
    batch item, grown by ``margin`` and then (clamped to the map) to a size h with h + n - 1 FFT-friendly.

    Cells outside carry no observation, so their correlation is masked anyway; working on the window makes F_loc's
    cost scale with the explored area instead of the 32 m x 32 m map."""
    Hm, Wm = counts.shape[-2:]
    obs = (counts > 0).any(0)
    if not obs.any():
        raise ValueError("F_loc needs a map with at least one observed cell")
    rows, cols = obs.any(1).nonzero().squeeze(1), obs.any(0).nonzero().squeeze(1)

    def span(lo: int, hi: int, size: int) -> tuple[int, int]:
        lo, hi = max(0, lo - margin), min(size, hi + margin)
        want = min(size, _fast_len(hi - lo + n - 1) - n + 1)
        lo = max(0, min(lo - (want - (hi - lo)) // 2, size - want))
        return lo, lo + want

    r0, r1 = span(int(rows[0]), int(rows[-1]) + 1, Hm)
    c0, c1 = span(int(cols[0]), int(cols[-1]) + 1, Wm)
    return r0, r1, c0, c1


def heatmap_support(counts: Float[torch.Tensor, "B Hm Wm"], dilation: int) -> torch.Tensor:
    """Cells the heatmap may point to: observed (count > 0), grown by ``dilation`` cells (a (2d+1)^2 max filter)."""
    obs = counts > 0
    if dilation <= 0:
        return obs
    k = 2 * dilation + 1
    return F.max_pool2d(obs.unsqueeze(1).float(), k, stride=1, padding=dilation).squeeze(1) > 0


def key_spectrum(key: Float[torch.Tensor, "B C H W"], n: int) -> torch.Tensor:
    """rfft2 of the key map zero-padded for an n x n filter: (B, C, H+n-1, (W+n-1)//2+1) complex."""
    return torch.fft.rfft2(key, s=(key.shape[-2] + n - 1, key.shape[-1] + n - 1))


def correlate_fft(
    key_f: torch.Tensor, filt: Float[torch.Tensor, "B R C n n"], H: int, W: int
) -> Float[torch.Tensor, "B R H W"]:
    """'Same' cross-correlation ``out[r, y, x] = sum_{c,i,j} key[c, y+i-p, x+j-p] filt[r, c, i, j]`` (p = n // 2),
    from the key's spectrum (:func:`key_spectrum`): circular correlation on the zero-padded grid, then shifted by p."""
    B, R, C, n, _ = filt.shape
    s = (H + n - 1, W + n - 1)
    q_f = torch.fft.rfft2(filt, s=s)  # (B, R, C, Lh, Lw')
    prod = (q_f.conj() * key_f.unsqueeze(1)).sum(2)
    corr = torch.fft.irfft2(prod, s=s)
    p = n // 2
    return torch.roll(corr, shifts=(p, p), dims=(-2, -1))[..., :H, :W]


def correlate_direct(
    key: Float[torch.Tensor, "B C H W"], filt: Float[torch.Tensor, "B R C n n"]
) -> Float[torch.Tensor, "B R H W"]:
    """The same correlation with conv2d (reference for tests and speed comparison)."""
    n = filt.shape[-1]
    return torch.cat([F.conv2d(key[b : b + 1], filt[b], padding=n // 2) for b in range(key.shape[0])], 0)


@dataclass
class LocalizerOutput:
    """Raw F_loc outputs for a batch."""

    log_heatmap: Float[torch.Tensor, "B Hm Wm"]
    """log-probabilities over cells (-inf outside :func:`heatmap_support`)."""
    heading_logits: Float[torch.Tensor, "B K"]
    """Heading-bin logits (bin k centred on yaw 2 pi k / K)."""
    corr: Float[torch.Tensor, "B R Hm Wm"]
    """Normalised correlation volume."""


class Localizer(nn.Module):
    """F_loc = (F_k, F_q, F_E1, F_E2); inputs are RNR-Maps (latents, counts)."""

    def __init__(self, cfg: LocalizerConfig = LocalizerConfig()) -> None:
        super().__init__()
        if cfg.rotations % cfg.heading_bins != 0:
            raise ValueError(f"rotations ({cfg.rotations}) must be a multiple of heading_bins ({cfg.heading_bins})")
        self.cfg = cfg
        R, h, hh = cfg.rotations, cfg.head_hidden, cfg.heading_hidden
        self.f_k = UNet(cfg.latent_dim, cfg.widths, cfg.feat_dim)
        self.f_q = UNet(cfg.latent_dim, cfg.widths, cfg.feat_dim)
        self.e1 = nn.Sequential(nn.Conv2d(R, h, 3, padding=1), nn.GroupNorm(4, h), nn.ReLU(inplace=True),
                                nn.Conv2d(h, h, 3, padding=1), nn.ReLU(inplace=True), nn.Conv2d(h, 1, 1))
        self.corr_scale = nn.Parameter(torch.tensor(float(cfg.init_corr_scale)))
        self.e2_conv = nn.Sequential(nn.Conv2d(R, hh, 3, 2, 1), nn.GroupNorm(4, hh), nn.ReLU(inplace=True),
                                     nn.Conv2d(hh, hh, 3, padding=1), nn.GroupNorm(4, hh), nn.ReLU(inplace=True))
        self.e2_mlp = nn.Sequential(nn.Linear(hh + R, 64), nn.ReLU(inplace=True), nn.Linear(64, cfg.heading_bins))
        # channels-last convolutions (oneDNN's fast layout on this CPU: F_k on a 64 x 80 window 7.5 -> 5.0 ms, equal to
        # 1e-6); loaded weights keep the layout (load_state_dict copies into these parameters)
        self.to(memory_format=torch.channels_last)

    def key_features(self, latents: Float[torch.Tensor, "B D Hm Wm"], counts: Float[torch.Tensor, "B Hm Wm"],
                     bf16: bool = False) -> torch.Tensor:
        """F_k(m) masked to observed cells, as the FFT spectrum the correlation needs (reusable across queries)."""
        k = _unet(self.f_k, latents, bf16) * (counts > 0).unsqueeze(1).to(latents.dtype)
        return key_spectrum(k, self.cfg.query_cells)

    def query_filters(self, q_lat: Float[torch.Tensor, "B D n n"], q_cnt: Float[torch.Tensor, "B n n"],
                      bf16: bool = False) -> tuple[Float[torch.Tensor, "B R C n n"], Float[torch.Tensor, "B"]]:
        """{Rot_r(F_q(m_trg))}_r and the number of observed query cells."""
        obs = (q_cnt > 0).to(q_lat.dtype)
        q = _unet(self.f_q, q_lat, bf16) * obs.unsqueeze(1)
        return rotate_all(q, self.cfg.rotations), obs.flatten(1).sum(1)

    def forward(
        self, latents: Float[torch.Tensor, "B D Hm Wm"], counts: Float[torch.Tensor, "B Hm Wm"],
        q_lat: Float[torch.Tensor, "N D n n"], q_cnt: Float[torch.Tensor, "N n n"],
        map_idx: torch.Tensor | None = None,
        bf16: bool = False,
    ) -> LocalizerOutput:
        """F_loc on N (map, query map) pairs: query i goes with map ``map_idx[i]`` of the B maps (default i), so F_k
        and the key spectrum are computed once per map. ``bf16``: the two U-Nets under CPU bfloat16 autocast
        (inference speed, AMX; their outputs, the correlation and the heads stay float32).

        Each map runs on its window :func:`observed_window` (the observed cells' bounding box plus a margin, sized
        for a fast FFT); outputs are pasted back on the full grid (log-heatmap -inf and correlation 0 outside)."""
        if q_lat.shape[-1] != self.cfg.query_cells:
            raise ValueError(f"query maps must be {self.cfg.query_cells} cells wide, got {tuple(q_lat.shape)}")
        _, _, Hm, Wm = latents.shape
        N = q_lat.shape[0]
        map_idx = torch.arange(N) if map_idx is None else map_idx
        if map_idx.shape != (N,) or int(map_idx.max()) >= latents.shape[0]:
            raise ValueError(f"map_idx must be (N={N},) indices into {latents.shape[0]} maps")
        log_e = q_lat.new_full((N, Hm, Wm), float("-inf"))
        corr = q_lat.new_zeros((N, self.cfg.rotations, Hm, Wm))
        heading = q_lat.new_zeros((N, self.cfg.heading_bins))
        for m in torch.unique(map_idx).tolist():  # each map on its own window
            sel = (map_idx == m).nonzero().squeeze(1)
            r0, r1, c0, c1 = observed_window(counts[m : m + 1], self.cfg.query_cells, self.cfg.window_margin)
            lat, cnt = latents[m : m + 1, :, r0:r1, c0:c1], counts[m : m + 1, r0:r1, c0:c1]
            log_w, head_m, corr_w = self.forward_window(lat, cnt, q_lat[sel], q_cnt[sel], torch.zeros_like(sel), bf16)
            log_e = log_e.index_put((sel,), F.pad(log_w, (c0, Wm - c1, r0, Hm - r1), value=float("-inf")))
            corr = corr.index_put((sel,), F.pad(corr_w, (c0, Wm - c1, r0, Hm - r1)))
            heading = heading.index_put((sel,), head_m)
        return LocalizerOutput(log_e, heading, corr)

    def forward_window(
        self, lat: torch.Tensor, cnt: torch.Tensor, q_lat: torch.Tensor, q_cnt: torch.Tensor, map_idx: torch.Tensor,
        bf16: bool = False,
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """F_loc on already cropped maps: (log-heatmap, heading logits, correlation) on that grid, per query."""
        H, W = lat.shape[-2:]
        key_f = self.key_features(lat, cnt, bf16).index_select(0, map_idx)
        filt, nq = self.query_filters(q_lat, q_cnt, bf16)
        corr = correlate_fft(key_f, filt, H, W) / nq.clamp(min=1.0).view(-1, 1, 1, 1)
        support = heatmap_support(cnt, self.cfg.support_dilation).index_select(0, map_idx)
        logits = self.e1(corr).squeeze(1) + self.corr_scale * corr.amax(1)
        logits = logits.masked_fill(~support, float("-inf"))
        log_e = torch.log_softmax(logits.flatten(1), 1).view_as(logits)
        return log_e, self._heading(corr, log_e), corr

    def _heading(self, corr: torch.Tensor, log_e: torch.Tensor) -> torch.Tensor:
        e = log_e.exp()
        profile = torch.einsum("brhw,bhw->br", corr, e)
        feat = self.e2_conv(corr)
        att = F.adaptive_avg_pool2d(e.unsqueeze(1), feat.shape[-2:]) * (e.shape[-1] * e.shape[-2] / feat.shape[-1]
                                                                         / feat.shape[-2])
        pooled = (feat * att).flatten(2).sum(2)
        return self.e2_mlp(torch.cat([pooled, profile * 10.0], 1))


def _unet(net: "UNet", x: Float[torch.Tensor, "B C H W"], bf16: bool) -> Float[torch.Tensor, "B O H W"]:
    """``net(x)``, under CPU bfloat16 autocast when ``bf16`` (inference only), returned in ``x``'s dtype."""
    if not bf16:
        return net(x)
    with torch.autocast("cpu", dtype=torch.bfloat16):
        return net(x).to(x.dtype)


def heading_bin(yaw: Float[torch.Tensor, "B"], bins: int) -> torch.Tensor:
    """Bin index of a yaw (radians): bin k covers yaw within half a bin of 2 pi k / bins."""
    w = 2.0 * math.pi / bins
    return torch.remainder(torch.round(yaw / w), bins).long()


def gaussian_heatmap(
    target_rc: Float[torch.Tensor, "B 2"], counts: Float[torch.Tensor, "B Hm Wm"], sigma: float = 1.0,
    dilation: int = 0,
) -> Float[torch.Tensor, "B Hm Wm"]:
    """E_gt: a Gaussian (sigma in cells) at fractional cells (row, col), masked to the heatmap's support (observed
    cells grown by ``dilation``, :func:`heatmap_support`), summing to 1.

    A target whose Gaussian has (numerically) no mass on the support falls back to its nearest supported cell."""
    B, H, W = counts.shape
    r = torch.arange(H, dtype=torch.float32).view(1, H, 1)
    c = torch.arange(W, dtype=torch.float32).view(1, 1, W)
    d2 = (r - target_rc[:, 0].view(B, 1, 1)) ** 2 + (c - target_rc[:, 1].view(B, 1, 1)) ** 2
    obs = heatmap_support(counts, dilation)
    g = torch.exp(-0.5 * d2 / sigma**2) * obs
    s = g.flatten(1).sum(1)
    empty = s < 1e-6
    if empty.any():
        nearest = d2.masked_fill(~obs, float("inf")).flatten(1).argmin(1)
        g[empty] = F.one_hot(nearest[empty], H * W).view(-1, H, W).to(g.dtype)
        s = g.flatten(1).sum(1)
    return g / s.view(B, 1, 1)


def localization_loss(
    out: LocalizerOutput, e_gt: Float[torch.Tensor, "B Hm Wm"], yaw: Float[torch.Tensor, "B"], w_heading: float = 1.0
) -> tuple[torch.Tensor, dict[str, float]]:
    """``KL(E_gt || E) + w * CE(heading bin)`` (batch means) and its parts."""
    pos = e_gt > 0
    kl = (e_gt[pos] * (torch.log(e_gt[pos]) - out.log_heatmap[pos])).sum() / e_gt.shape[0]
    ce = F.cross_entropy(out.heading_logits, heading_bin(yaw, out.heading_logits.shape[1]))
    loss = kl + w_heading * ce
    return loss, {"loss": loss.item(), "kl": kl.item(), "heading_ce": ce.item()}


PEAK_RADIUS = 3
"""Half-side of the window around the heatmap's argmax whose probability-weighted mean is the position estimate
(7 x 7 cells). Chosen on the val split (``benchmarks/diagnostics/loc_subcell.py val``; LOCALIZER_CARD.md)."""


def subcell_peak(
    heat: Float[torch.Tensor, "B Hm Wm"], row: torch.Tensor, col: torch.Tensor, radius: int
) -> Float[torch.Tensor, "B 2"]:
    """Probability-weighted mean (row, col) over the (2r+1)^2 cells around (row, col), clipped at the map border.

    ``heat`` holds probabilities (cells outside the support are 0, so they carry no weight); radius 0 returns the
    given cell."""
    B, H, W = heat.shape
    out = torch.stack([row, col], 1).to(heat.dtype)
    if radius <= 0:
        return out
    for b in range(B):
        r0, r1 = max(int(row[b]) - radius, 0), min(int(row[b]) + radius + 1, H)
        c0, c1 = max(int(col[b]) - radius, 0), min(int(col[b]) + radius + 1, W)
        w = heat[b, r0:r1, c0:c1]
        s = w.sum()
        if s > 0:
            rr = torch.arange(r0, r1, dtype=heat.dtype)
            cc = torch.arange(c0, c1, dtype=heat.dtype)
            out[b, 0] = (w.sum(1) * rr).sum() / s
            out[b, 1] = (w.sum(0) * cc).sum() / s
    return out


def decode(out: LocalizerOutput, cell_size: float = 0.25, peak_radius: int = PEAK_RADIUS) -> dict[str, np.ndarray]:
    """Heatmap -> argmax ``cell`` (row, col) and map position ``xz`` (x_m, z_m): the probability-weighted mean over
    the argmax's (2 peak_radius + 1)^2 window (:func:`subcell_peak`; 0 = the argmax cell centre). Heading from the
    head's best bin (``yaw``) and from the best rotation at the argmax cell (``yaw_corr``)."""
    B, H, W = out.log_heatmap.shape
    flat = out.log_heatmap.flatten(1).argmax(1)
    row, col = flat // W, flat % W
    rc = subcell_peak(out.log_heatmap.detach().exp(), row, col, peak_radius)
    xz = torch.stack([(rc[:, 1] - W // 2) * cell_size, (rc[:, 0] - H // 2) * cell_size], 1)
    K, R = out.heading_logits.shape[1], out.corr.shape[1]
    yaw_head = out.heading_logits.argmax(1).float() * (2.0 * math.pi / K)
    best_r = out.corr[torch.arange(B), :, row, col].argmax(1)
    yaw_corr = best_r.float() * (2.0 * math.pi / R)
    wrap = lambda a: torch.remainder(a + math.pi, 2.0 * math.pi) - math.pi  # noqa: E731
    return {"cell": torch.stack([row, col], 1).numpy(), "xz": xz.detach().numpy(), "yaw": wrap(yaw_head).numpy(),
            "yaw_corr": wrap(yaw_corr).numpy()}


LOCALIZER_FORMAT = 1
"""Version of the checkpoint layout written by :func:`save_localizer`."""


def default_localizer_path(variant: str = "loc") -> Path:
    """Shipped F_loc weights: ``rnr_viz/weights/localizer_<variant>.pt`` (may not exist)."""
    if variant not in ("loc", "nav"):
        raise ValueError(f"unknown localizer variant {variant!r}; choose 'loc' or 'nav'")
    return Path(__file__).resolve().parents[1] / "weights" / f"localizer_{variant}.pt"


def save_localizer(loc: Localizer, path: str | Path, meta: dict[str, Any] | None = None) -> Path:
    """Write ``{format, config, state_dict, meta}`` to ``path`` (atomic)."""
    return save_module(loc, loc.cfg.to_dict(), LOCALIZER_FORMAT, path, meta)


def load_localizer(path: str | Path, encoder_fingerprint: str | None = None) -> Localizer:
    """Rebuild F_loc from a checkpoint (eval mode); FileNotFoundError / ValueError name the path. With
    ``encoder_fingerprint`` (``RNRMap.encoder_fingerprint()``), ValueError when it was trained on another encoder."""
    p = read_payload(path, LOCALIZER_FORMAT, "localizer")
    check_encoder_fingerprint(p.get("meta"), encoder_fingerprint, "F_loc", path)
    return load_weights(Localizer(LocalizerConfig.from_dict(p["config"])), p, path)


@dataclass
class LocalizationResult:
    """F_loc answer for one query against one map."""

    heatmap: Float[np.ndarray, "Hm Wm"]
    """Probabilities over cells (0 outside :func:`heatmap_support`, sums to 1)."""
    cell: tuple[int, int]
    """Argmax (row, col)."""
    xz: tuple[float, float]
    """Map-frame (x_m, z_m), metres: the heatmap's weighted mean around the argmax (:func:`decode`)."""
    yaw: float
    """Heading from the heading head, radians (map frame)."""
    yaw_corr: float
    """Heading of the best rotation channel at the argmax cell, radians."""
    rotation_scores: Float[np.ndarray, "R Hm Wm"] | None = None
    """F_loc's correlation per query rotation r (heading r * 2 pi / R) and cell (:class:`LocalizerOutput` ``corr``)."""


@torch.no_grad()
def localize(
    loc: Localizer, model: "RNRMap", latents: Float[torch.Tensor, "D Hm Wm"], counts: Float[torch.Tensor, "Hm Wm"],
    rgb: Float[torch.Tensor, "3 H W"], depth: Float[torch.Tensor, "H W"], bf16: bool = False,
) -> LocalizationResult:
    """Localize one query RGB-D (rgb in [0, 1], z-depth metres) in a map: m_trg, F_loc, argmax and heading.

    ``bf16`` (opt-in speed mode): the query encoder and F_loc's U-Nets under CPU bfloat16 autocast."""
    from rnr_viz.geometry.camera import Intrinsics
    from rnr_viz.model.query import embed_query

    K = Intrinsics.from_hfov(*rgb.shape[-2:])
    m = model.cfg.map
    feat = model.encode(rgb.unsqueeze(0), depth.unsqueeze(0), bf16=bf16)
    q_lat, q_cnt = embed_query(feat, depth.unsqueeze(0), K, loc.cfg.query_cells, m.cell_size, m.max_depth)
    out = loc(latents.unsqueeze(0), counts.unsqueeze(0), q_lat, q_cnt, bf16=bf16)
    d = decode(out, m.cell_size)
    return LocalizationResult(out.log_heatmap[0].exp().numpy(), (int(d["cell"][0, 0]), int(d["cell"][0, 1])),
                              (float(d["xz"][0, 0]), float(d["xz"][0, 1])), float(d["yaw"][0]),
                              float(d["yaw_corr"][0]), out.corr[0].float().numpy())
