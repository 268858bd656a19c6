"""Decoder F_dec of RNR-Map (paper Sec. 3 / supp. A, after GSN): a locally conditioned radiance field + colour head.

Per sample along a ray: the 32-d latent is looked up bilinearly at its map position (x_m, z_m) (cell centres at
integer cell indices, :func:`bilinear_lookup`); its position is encoded as coordinates local to the nearest cell
(scaled to [-1, 1)) plus the global height; a StyleGAN2-style modulated MLP (weights scaled by a per-sample style
``A(latent)``, demodulated) gives a density (softplus) and a feature. Volume rendering accumulates the feature and
the z-depth; a per-pixel colour head ``Linear(F+dir -> 64) ReLU Linear(64 -> 3) sigmoid`` turns the feature into RGB,
composited over a grey background. Samples whose nearest cell is unobserved (count 0) or outside the map have
density 0 and are never evaluated, so unobserved space renders empty (grey, opacity 0, depth 0).

Optional (``DecoderConfig``): ``context_layers`` 3x3 convolutions over the latent map before the lookup
(:class:`LatentContext`, the shipped weights use 2) and a second, dilated stage after it (``context2_layers``; the
shipped weights use 2 dilated by 2: a sample sees 13 x 13 cells), ``latent_to_mlp`` / ``latent_to_head`` direct
latent paths.

Speed choices (measured, see MODEL_CARD.md): few samples (32 stratified over [0.1, 8] m), a narrow MLP, all samples
of all rays in one batch per marching group, rays that saturated (transmittance < 1e-3) dropped from later groups,
the affine style computed per sample from the interpolated latent (identical to interpolating per-cell styles
because A is linear, and cheaper than gathering 4 styles per sample).
"""

import logging
import math
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from jaxtyping import Float
from torch import nn

from rnr_viz.geometry.camera import Intrinsics, camera_rays_torch
from rnr_viz.model.configs import DecoderConfig, MapConfig

log = logging.getLogger("rnr_viz.model")

EAGER_CHUNK: int = 1024
"""Rays per marching chunk of :meth:`LatentRenderer.render_image` with the eager field (2048 and 3072 were not
faster, interleaved on this CPU, 2 threads)."""
COMPILED_CHUNK: int = 2048
"""Rays per chunk with the compiled field: 188 ms against 208 ms at 1024 and 200 ms at 4096 (full 128x128 render,
medians of 12 interleaved, 2 threads; the A/B is in MODEL_CARD.md)."""


@dataclass
class RenderOutput:
    """Rendered rays: colour in [0, 1], expected depth (z-depth for camera-z = 1 directions, 0 when empty), opacity."""

    rgb: Float[torch.Tensor, "N 3"]
    depth: Float[torch.Tensor, "N"]
    opacity: Float[torch.Tensor, "N"]


@dataclass
class PreparedMap:
    """A map laid out for lookups: per-cell latent table and observed mask."""

    table: Float[torch.Tensor, "HW D"]
    observed: torch.Tensor  # (Hm * Wm,) bool
    cells: int
    cell_size: float
    image: Float[torch.Tensor, "1 D Hm Wm"] | None = None
    """The table as an image for :func:`grid_lookup` (built from ``table`` when not given)."""

    def __post_init__(self) -> None:
        if self.image is None:
            D = self.table.shape[1]
            self.image = self.table.t().reshape(1, D, self.cells, self.cells).contiguous()


def positional_encoding(x: Float[torch.Tensor, "M C"], freqs: int) -> Float[torch.Tensor, "M E"]:
    """``[x, sin(2^k pi x), cos(2^k pi x)]`` for k < freqs, E = C * (1 + 2 freqs)."""
    if freqs == 0:
        return x
    scales = (2.0 ** torch.arange(freqs, dtype=x.dtype, device=x.device)) * math.pi
    xs = (x.unsqueeze(-1) * scales).flatten(-2)
    return torch.cat([x, torch.sin(xs), torch.cos(xs)], -1)


def bilinear_lookup(
    table: Float[torch.Tensor, "HW C"], cells: int, cell_size: float, x: torch.Tensor, z: torch.Tensor
) -> Float[torch.Tensor, "M C"]:
    """Bilinear interpolation of a per-cell table at map positions; cell (r, c) centre = ((c-Hm/2) s, (r-Hm/2) s).

    Equals ``grid_sample(align_corners=True, padding_mode='zeros')`` with grid ``(col / (W-1) * 2 - 1, ...)``;
    differentiable w.r.t. the positions (and the table).
    """
    cf = x / cell_size + cells // 2
    rf = z / cell_size + cells // 2
    c0, r0 = torch.floor(cf).detach(), torch.floor(rf).detach()
    fc, fr = cf - c0, rf - r0
    out = table.new_zeros(x.shape[0], table.shape[1])
    for dr, wr in ((0, 1.0 - fr), (1, fr)):
        for dc, wc in ((0, 1.0 - fc), (1, fc)):
            r, c = r0 + dr, c0 + dc
            inb = (r >= 0) & (r < cells) & (c >= 0) & (c < cells)
            idx = (r.clamp(0, cells - 1) * cells + c.clamp(0, cells - 1)).long()
            out = out + (wr * wc * inb).unsqueeze(1) * table.index_select(0, idx)
    return out


def grid_lookup(
    image: Float[torch.Tensor, "1 C Hm Wm"], cell_size: float, x: torch.Tensor, z: torch.Tensor
) -> Float[torch.Tensor, "M C"]:
    """:func:`bilinear_lookup` through ``F.grid_sample`` on the table laid out as an image (one fused kernel: 1.8x
    faster forward, 2.6x forward + backward w.r.t. the positions at 20k points on this CPU); equal to it to float
    rounding, the same zero padding outside the map."""
    cells = image.shape[-1]
    k = 2.0 / (cells - 1)
    grid = torch.stack([(x / cell_size + cells // 2) * k - 1.0, (z / cell_size + cells // 2) * k - 1.0], -1)
    out = F.grid_sample(image, grid.view(1, 1, -1, 2), mode="bilinear", padding_mode="zeros", align_corners=True)
    return out[0, :, 0].t()


class ModulatedMLP(nn.Module):
    """StyleGAN2-style modulated linear layers: ``y = demod * (W (x * s)) + b``, ``demod = rsqrt((s^2) @ (W^2)^T)``."""

    def __init__(self, latent_dim: int, in_dim: int, width: int, layers: int) -> None:
        super().__init__()
        self.dims = [in_dim] + [width] * layers
        self.style = nn.Linear(latent_dim, sum(self.dims[:-1]))
        nn.init.zeros_(self.style.bias)
        with torch.no_grad():
            self.style.weight.mul_(0.5)
        self.weights = nn.ParameterList(
            [nn.Parameter(torch.randn(o, i) / math.sqrt(i)) for i, o in zip(self.dims[:-1], self.dims[1:])]
        )
        self.biases = nn.ParameterList([nn.Parameter(torch.zeros(o)) for o in self.dims[1:]])

    def forward(self, x: Float[torch.Tensor, "M I"], q: Float[torch.Tensor, "M D"]) -> Float[torch.Tensor, "M F"]:
        styles = torch.split(self.style(q) + 1.0, self.dims[:-1], dim=1)
        for s, W, b in zip(styles, self.weights, self.biases):
            demod = torch.rsqrt((s * s) @ (W * W).t() + 1e-8)
            x = F.leaky_relu(torch.addcmul(b, (x * s) @ W.t(), demod), 0.2)
        return x


class LatentContext(nn.Module):
    """``latent + convs(cat(latent, observed))`` on observed cells (zero elsewhere), computed on the observed
    cells' bounding box grown by the receptive field; the last conv starts at zero (identity at initialisation)."""

    def __init__(self, latent_dim: int, width: int, layers: int, dilation: int = 1) -> None:
        super().__init__()
        dims = [latent_dim + 1] + [width] * (layers - 1) + [latent_dim]
        self.convs = nn.ModuleList(nn.Conv2d(i, o, 3, padding=dilation, dilation=dilation)
                                   for i, o in zip(dims[:-1], dims[1:]))
        nn.init.zeros_(self.convs[-1].weight)
        nn.init.zeros_(self.convs[-1].bias)
        self.margin = layers * dilation

    def forward(self, latent_map: Float[torch.Tensor, "D Hm Wm"], observed: Float[torch.Tensor, "Hm Wm"]
                ) -> Float[torch.Tensor, "D Hm Wm"]:
        rows, cols = observed.nonzero(as_tuple=True)
        if rows.numel() == 0:
            return latent_map
        Hm, Wm = observed.shape
        r0, r1 = max(int(rows.min()) - self.margin, 0), min(int(rows.max()) + self.margin + 1, Hm)
        c0, c1 = max(int(cols.min()) - self.margin, 0), min(int(cols.max()) + self.margin + 1, Wm)
        m = observed[r0:r1, c0:c1].to(latent_map.dtype)
        x = torch.cat([latent_map[:, r0:r1, c0:c1], m[None]], 0)[None]
        for i, conv in enumerate(self.convs):
            x = conv(x)
            if i < len(self.convs) - 1:
                x = F.leaky_relu(x, 0.2)
        crop = (latent_map[:, r0:r1, c0:c1] + x[0]) * m
        return F.pad(crop, (c0, Wm - c1, r0, Hm - r1))


class LatentRenderer(nn.Module):
    """F_dec: render RGB, z-depth and opacity of arbitrary rays from a latent map (D, Hm, Wm) and counts (Hm, Wm)."""

    def __init__(self, cfg: DecoderConfig = DecoderConfig(), map_cfg: MapConfig = MapConfig()) -> None:
        super().__init__()
        self.cfg, self.map_cfg = cfg, map_cfg
        pos_dim = 3 * (1 + 2 * cfg.pos_freqs)
        dir_dim = 3 * (1 + 2 * cfg.dir_freqs)
        self.mlp = ModulatedMLP(cfg.latent_dim, pos_dim + cfg.latent_dim * cfg.latent_to_mlp, cfg.width, cfg.layers)
        self.out = nn.Linear(cfg.width, 1 + cfg.feature_dim)
        # per-sample vector composited along a ray: the MLP feature (+ the latent with ``latent_to_head``)
        self.acc_dim = cfg.feature_dim + cfg.latent_dim * cfg.latent_to_head
        self.head = nn.Sequential(
            nn.Linear(self.acc_dim + dir_dim, cfg.head_hidden), nn.ReLU(), nn.Linear(cfg.head_hidden, 3)
        )
        self.context = LatentContext(cfg.latent_dim, cfg.context_width, cfg.context_layers) if cfg.context_layers else None
        self.context2 = (LatentContext(cfg.latent_dim, cfg.context_width, cfg.context2_layers, cfg.context2_dilation)
                         if cfg.context2_layers else None)
        self._compiled_field = None  # set by compile_field()

    def prepare(self, latent_map: Float[torch.Tensor, "D Hm Wm"], count: Float[torch.Tensor, "Hm Wm"]) -> PreparedMap:
        D, Hm, Wm = latent_map.shape
        if D != self.cfg.latent_dim or Hm != Wm or count.shape != (Hm, Wm):
            raise ValueError(f"expected latent (D={self.cfg.latent_dim}, H, H) and count (H, H), got "
                             f"{tuple(latent_map.shape)}, {tuple(count.shape)}")
        if self.context is not None:
            latent_map = self.context(latent_map, count > 0)
        if self.context2 is not None:
            latent_map = self.context2(latent_map, count > 0)
        table = latent_map.permute(1, 2, 0).reshape(Hm * Wm, D)
        return PreparedMap(table, (count > 0).reshape(-1), Hm, self.map_cfg.cell_size,
                           image=latent_map.unsqueeze(0))  # already the image layout: no second copy

    def field(self, pm: PreparedMap, p: Float[torch.Tensor, "M 3"], bf16: bool = False) -> tuple[torch.Tensor, torch.Tensor]:
        """Density (M,) per metre and feature (M, acc_dim) at map-frame points in observed cells (the MLP feature,
        followed by the interpolated latent with ``latent_to_head``).

        ``bf16`` runs the MLP under CPU bfloat16 autocast (AMX; inference only), outputs back in float32. After a
        successful :meth:`compile_field`, calls without gradient (and without ``bf16``) run the compiled field."""
        fn = self._compiled_field
        if fn is not None and not bf16 and not torch.is_grad_enabled():
            try:
                return fn(pm, p)
            except Exception as e:  # noqa: BLE001 - a compiler failure must not break rendering
                log.warning("compiled field failed (%s: %s); rendering with the eager field", type(e).__name__, e)
                self._compiled_field = None
        return self._field_eager(pm, p, bf16)

    def compile_field(self) -> bool:
        """Compile the per-sample field (latent lookup, encoding, MLP, head) with ``torch.compile`` (dynamic
        shapes) for gradient-free calls, warm it up on a small map, and use it from then on; True when it worked.

        The compiled field fuses the MLP's element-wise work (modulation, demodulation, activations); gradient
        calls (training, tracking) stay eager. Compiling takes seconds to a minute and needs a C++ compiler: on
        any failure the eager field stays and a warning is logged. Safe to call from a background thread (callers
        keep the eager field until the warm-up has finished)."""
        if self._compiled_field is not None:
            return True
        try:
            fn = torch.compile(self._field_for_compile, dynamic=True)
            g = torch.Generator().manual_seed(0)
            cells = self.map_cfg.cells
            table = torch.randn(cells * cells, self.cfg.latent_dim, generator=g)
            pm = PreparedMap(table, torch.ones(cells * cells, dtype=torch.bool), cells, self.map_cfg.cell_size)
            with torch.no_grad():
                for m in (257, 1031):  # two sizes: the dynamic-shape graph is the one reused
                    pts = torch.rand(m, 3, generator=g) * 2.0 - 1.0
                    got, want = fn(pm, pts), self._field_for_compile(pm, pts)
                    if not all(torch.allclose(a, b, rtol=1e-3, atol=1e-4) for a, b in zip(got, want)):
                        raise RuntimeError("compiled field disagrees with the eager one")
        except Exception as e:  # noqa: BLE001 - no compiler, unsupported platform, ...
            log.warning("torch.compile of the decoder field failed (%s: %s); keeping the eager field",
                        type(e).__name__, str(e).splitlines()[0] if str(e) else "")
            return False
        self._compiled_field = fn
        return True

    def _field_eager(self, pm: PreparedMap, p: Float[torch.Tensor, "M 3"], bf16: bool = False
                     ) -> tuple[torch.Tensor, torch.Tensor]:
        return self._field_impl(pm, p, bf16, gather=False)

    def _field_for_compile(self, pm: PreparedMap, p: Float[torch.Tensor, "M 3"]) -> tuple[torch.Tensor, torch.Tensor]:
        """What :meth:`compile_field` compiles: the lookup as gathers, which inductor fuses with the arithmetic
        around them (eagerly ``grid_sample`` is faster; compiled, the gathers were 11 % faster than a compiled
        ``grid_sample``, full render, interleaved A/B)."""
        return self._field_impl(pm, p, False, gather=True)

    def _field_impl(self, pm: PreparedMap, p: Float[torch.Tensor, "M 3"], bf16: bool, gather: bool
                    ) -> tuple[torch.Tensor, torch.Tensor]:
        x, y, z = p.unbind(1)
        if gather:
            q = bilinear_lookup(pm.table, pm.cells, pm.cell_size, x, z)
        else:
            q = grid_lookup(pm.image, pm.cell_size, x, z)
        cf, rf = x / pm.cell_size, z / pm.cell_size
        lx = 2.0 * (cf - torch.floor(cf + 0.5).detach())
        lz = 2.0 * (rf - torch.floor(rf + 0.5).detach())
        hy = y * (2.0 / self.cfg.height_scale) - 1.0
        enc = positional_encoding(torch.stack([lx, lz, hy], 1), self.cfg.pos_freqs)
        if self.cfg.latent_to_mlp:
            enc = torch.cat([enc, q], 1)
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
            h = self.out(self.mlp(enc, q))
        h = h.to(enc.dtype)
        sigma = F.softplus(h[:, 0] + self.cfg.density_bias)
        return sigma, (torch.cat([h[:, 1:], q], 1) if self.cfg.latent_to_head else h[:, 1:])

    def sample_depths(self, n: int, generator: torch.Generator | None, like: torch.Tensor) -> torch.Tensor:
        """(n, S) sample parameters: bin midpoints, or stratified jitter when a generator is given (training)."""
        S, near, far = self.cfg.samples, self.cfg.near, self.cfg.far
        step = (far - near) / S
        base = near + step * torch.arange(S, dtype=like.dtype, device=like.device)
        if generator is None:
            return (base + 0.5 * step).expand(n, S)
        u = torch.rand(n, S, generator=generator, device=like.device).to(like.dtype)
        return base + u * step

    def render_prepared(
        self,
        pm: PreparedMap,
        origins: Float[torch.Tensor, "N 3"],
        dirs: Float[torch.Tensor, "N 3"],
        generator: torch.Generator | None = None,
        group_size: int | None = None,
        bf16: bool = False,
    ) -> RenderOutput:
        """Volume-render rays against a prepared map (see :meth:`render_rays`)."""
        cfg = self.cfg
        N = origins.shape[0]
        t = self.sample_depths(N, generator, origins)
        S = cfg.samples
        G = group_size or (cfg.group_size if N >= 1024 else cfg.small_group_size)
        norm = dirs.norm(dim=1)
        delta = norm * ((cfg.far - cfg.near) / S)
        trans = origins.new_ones(N)
        acc_f = origins.new_zeros(N, self.acc_dim)
        acc_d = origins.new_zeros(N)
        for g0 in range(0, S, G):
            alive = (trans.detach() > cfg.stop_transmittance).nonzero().squeeze(1) if g0 else None
            if alive is not None and alive.numel() == 0:
                break
            sub = (lambda v: v) if alive is None else (lambda v: v.index_select(0, alive))
            tg = sub(t[:, g0 : g0 + G])
            o, d, tr = sub(origins), sub(dirs), sub(trans)
            pts = o.unsqueeze(1) + tg.unsqueeze(-1) * d.unsqueeze(1)  # (Na, G, 3)
            col_row = torch.floor(pts[..., ::2].detach() / pm.cell_size + 0.5).long() + pm.cells // 2  # (Na, G, 2)
            col, row = col_row[..., 0], col_row[..., 1]
            inb = (row >= 0) & (row < pm.cells) & (col >= 0) & (col < pm.cells)
            obs = inb & pm.observed[(row.clamp(0, pm.cells - 1) * pm.cells + col.clamp(0, pm.cells - 1))]
            ri, gi = obs.nonzero(as_tuple=True)
            if ri.numel() == 0:
                continue
            sigma, feat = self.field(pm, pts[ri, gi], bf16)
            Na, Gc = tg.shape
            tau = tg.new_zeros(Na, Gc).index_put((ri, gi), sigma * sub(delta)[ri])
            csum = torch.cumsum(tau, 1)
            w = tr.unsqueeze(1) * (torch.exp(tau - csum) - torch.exp(-csum))  # T_i * (1 - exp(-tau_i))
            # features of the evaluated samples only (no dense (Na, G, F) tensor: unevaluated samples weigh 0)
            df = tg.new_zeros(Na, self.acc_dim).index_add(0, ri, feat * w[ri, gi].unsqueeze(1))
            dd = (w * tg).sum(1)
            tr_new = tr * torch.exp(-csum[:, -1])
            if alive is None:
                acc_f, acc_d, trans = acc_f + df, acc_d + dd, tr_new
            else:
                acc_f = acc_f.index_add(0, alive, df)
                acc_d = acc_d.index_add(0, alive, dd)
                trans = trans.index_copy(0, alive, tr_new)
        opacity = 1.0 - trans
        dpe = positional_encoding(dirs / norm.unsqueeze(1), cfg.dir_freqs)
        rgb_fg = torch.sigmoid(self.head(torch.cat([acc_f, dpe], 1)))
        rgb = opacity.unsqueeze(1) * rgb_fg + (1.0 - opacity.unsqueeze(1)) * cfg.background
        return RenderOutput(rgb, acc_d, opacity)

    def render_rays(
        self,
        latent_map: Float[torch.Tensor, "D Hm Wm"],
        count: Float[torch.Tensor, "Hm Wm"],
        origins: Float[torch.Tensor, "N 3"],
        dirs: Float[torch.Tensor, "N 3"],
        generator: torch.Generator | None = None,
    ) -> RenderOutput:
        """Render rays given in the map frame (heights above the floor).

        ``dirs`` should have camera-frame z = 1 (``R_map_cam @ (x, y, 1)``, what :func:`camera_rays_map` gives): the
        ray parameter, the sample range [near, far] and the returned depth are then z-depths. With unit ``dirs`` they
        are distances along the ray. ``generator`` switches on stratified jitter (training).
        """
        return self.render_prepared(self.prepare(latent_map, count), origins, dirs, generator)

    def render_pixels(
        self,
        latent_map: Float[torch.Tensor, "D Hm Wm"],
        count: Float[torch.Tensor, "Hm Wm"],
        T_map_cam: Float[torch.Tensor, "4 4"],
        K: Intrinsics,
        pixel_idx: torch.Tensor,
        generator: torch.Generator | None = None,
    ) -> RenderOutput:
        """Render pixels (flat indices ``v * W + u``) of a camera; differentiable w.r.t. ``T_map_cam`` (tracking)."""
        o, d = camera_rays_map(T_map_cam, K, pixel_idx)
        return self.render_rays(latent_map, count, o, d, generator)

    def render_image(
        self,
        latent_map: Float[torch.Tensor, "D Hm Wm"],
        count: Float[torch.Tensor, "Hm Wm"],
        T_map_cam: Float[torch.Tensor, "4 4"],
        K: Intrinsics,
        chunk: int | None = None,
        bf16: bool = False,
    ) -> tuple[Float[torch.Tensor, "H W 3"], Float[torch.Tensor, "H W"], Float[torch.Tensor, "H W"]]:
        """Render a whole image: ``(rgb (H,W,3), z-depth (H,W), opacity (H,W))`` (wrap in no_grad for speed;
        ``bf16``: the field MLP in bfloat16, for display). ``chunk``: rays marched together (default
        :data:`EAGER_CHUNK`, or :data:`COMPILED_CHUNK` once :meth:`compile_field` succeeded)."""
        if chunk is None:
            compiled = self._compiled_field is not None and not bf16 and not torch.is_grad_enabled()
            chunk = COMPILED_CHUNK if compiled else EAGER_CHUNK
        pm = self.prepare(latent_map, count)
        o, d = camera_rays_map(T_map_cam, K)
        outs = [self.render_prepared(pm, o[i : i + chunk], d[i : i + chunk], bf16=bf16) for i in range(0, o.shape[0], chunk)]
        H, W = K.hw
        rgb = torch.cat([r.rgb for r in outs]).view(H, W, 3)
        return rgb, torch.cat([r.depth for r in outs]).view(H, W), torch.cat([r.opacity for r in outs]).view(H, W)


def camera_rays_map(
    T_map_cam: Float[torch.Tensor, "4 4"], K: Intrinsics, pixel_idx: torch.Tensor | None = None
) -> tuple[Float[torch.Tensor, "N 3"], Float[torch.Tensor, "N 3"]]:
    """Map-frame origins and directions (camera-frame z = 1) of all pixels, or of flat ``pixel_idx`` (row-major)."""
    rays = camera_rays_torch(K, T_map_cam.device).to(T_map_cam.dtype).reshape(-1, 3)
    if pixel_idx is not None:
        rays = rays.index_select(0, pixel_idx.reshape(-1).long())
    dirs = rays @ T_map_cam[:3, :3].t()
    return T_map_cam[:3, 3].expand_as(dirs), dirs
