"""F_dec: shapes, empty map renders empty, bilinear lookup, gradient w.r.t. the camera pose."""

import pytest
import torch
import torch.nn.functional as F

from rnr_viz.geometry.camera import Intrinsics
from rnr_viz.geometry.transforms import pose2d_to_cam_torch
from rnr_viz.model.configs import DecoderConfig, MapConfig
from rnr_viz.model.decoder import LatentRenderer, bilinear_lookup, camera_rays_map, grid_lookup

MAP = MapConfig(cells=32)


def _renderer(**kw) -> LatentRenderer:
    torch.manual_seed(0)
    return LatentRenderer(DecoderConfig(**kw), MAP)


def _room_map(D: int = 32, cells: int = 32) -> tuple[torch.Tensor, torch.Tensor]:
    g = torch.Generator().manual_seed(0)
    lat = F.normalize(torch.randn(D, cells, cells, generator=g), dim=0)
    cnt = torch.zeros(cells, cells)
    cnt[4:28, 4:28] = 3.0
    return lat * (cnt > 0), cnt


def test_bilinear_lookup_cell_centres_and_grid_sample():
    cells, s = 8, 0.25
    table = torch.arange(cells * cells * 2, dtype=torch.float32).view(cells * cells, 2)
    r, c = torch.tensor([0, 3, 7]), torch.tensor([0, 5, 2])
    x, z = (c - cells // 2) * s, (r - cells // 2) * s
    out = bilinear_lookup(table, cells, s, x.float(), z.float())
    assert torch.equal(out, table[r * cells + c])
    g = torch.Generator().manual_seed(0)
    xs, zs = torch.rand(50, generator=g) * 2.4 - 1.2, torch.rand(50, generator=g) * 2.4 - 1.2
    ours = bilinear_lookup(table, cells, s, xs, zs)
    img = table.view(cells, cells, 2).permute(2, 0, 1).unsqueeze(0)
    col, row = xs / s + cells // 2, zs / s + cells // 2
    grid = torch.stack([col / (cells - 1) * 2 - 1, row / (cells - 1) * 2 - 1], -1).view(1, 1, -1, 2)
    ref = F.grid_sample(img, grid, align_corners=True, padding_mode="zeros")[0, :, 0].t()
    assert torch.allclose(ours, ref, atol=1e-4)


def test_grid_lookup_equals_bilinear_lookup_with_gradients():
    cells, s, D = 16, 0.25, 5
    g = torch.Generator().manual_seed(1)
    table = torch.randn(cells * cells, D, generator=g, requires_grad=True)
    # points over the whole map and past its border (zero padding); none on a cell boundary, where the
    # position gradient is a kink
    xs = ((torch.rand(400, generator=g) * 2 - 1) * (cells // 2 + 2) * s).requires_grad_()
    zs = ((torch.rand(400, generator=g) * 2 - 1) * (cells // 2 + 2) * s).requires_grad_()
    w = torch.randn(400, D, generator=g)
    ref = bilinear_lookup(table, cells, s, xs, zs)
    g_ref = torch.autograd.grad((ref * w).sum(), (table, xs, zs))
    image = table.t().reshape(1, D, cells, cells)
    ours = grid_lookup(image, s, xs, zs)
    g_ours = torch.autograd.grad((ours * w).sum(), (table, xs, zs))
    assert torch.allclose(ours, ref, atol=1e-5)
    for a, b in zip(g_ours, g_ref):
        assert torch.allclose(a, b, rtol=1e-3, atol=1e-3)


def test_render_shapes_and_image():
    r = _renderer()
    lat, cnt = _room_map()
    K = Intrinsics.from_hfov(8, 8)
    T = pose2d_to_cam_torch(torch.tensor([0.0, 0.0, 0.3]))
    with torch.no_grad():
        rgb, depth, op = r.render_image(lat, cnt, T, K, chunk=20)
        px = r.render_pixels(lat, cnt, T, K, torch.tensor([0, 9, 63]))
    assert rgb.shape == (8, 8, 3) and depth.shape == (8, 8) and op.shape == (8, 8)
    assert px.rgb.shape == (3, 3) and px.depth.shape == (3,) and px.opacity.shape == (3,)
    assert ((rgb >= 0) & (rgb <= 1)).all() and (op >= 0).all() and (op <= 1).all()
    assert torch.allclose(px.rgb, rgb.view(-1, 3)[[0, 9, 63]], atol=1e-5)
    assert op.mean() > 0.1  # observed cells produce density


def test_empty_map_renders_empty_grey():
    r = _renderer()
    lat, cnt = torch.randn(32, 32, 32), torch.zeros(32, 32)
    T = pose2d_to_cam_torch(torch.tensor([0.0, 0.0, 0.0]))
    rgb, depth, op = r.render_image(lat, cnt, T, Intrinsics.from_hfov(6, 6))
    assert torch.all(op == 0) and torch.all(depth == 0)
    assert torch.allclose(rgb, torch.full_like(rgb, 0.5))


def test_grouped_marching_matches_single_group():
    r = _renderer(stop_transmittance=0.0)
    lat, cnt = _room_map()
    o, d = camera_rays_map(pose2d_to_cam_torch(torch.tensor([0.1, 0.2, 0.5])), Intrinsics.from_hfov(6, 6))
    pm = r.prepare(lat, cnt)
    a = r.render_prepared(pm, o, d, group_size=24)
    b = r.render_prepared(pm, o, d, group_size=5)
    assert torch.allclose(a.rgb, b.rgb, atol=1e-5) and torch.allclose(a.depth, b.depth, atol=1e-4)


def test_pose_gradient_finite_nonzero_and_matches_finite_difference():
    r = _renderer().double()
    lat, cnt = _room_map()
    lat = lat.double()
    K = Intrinsics.from_hfov(16, 16)
    idx = torch.arange(0, 256, 7)

    def loss(p: torch.Tensor) -> torch.Tensor:
        out = r.render_pixels(lat, cnt, pose2d_to_cam_torch(p), K, idx)
        return out.rgb.sum() + 0.1 * out.depth.sum()

    pose = torch.tensor([0.03, -0.02, 0.2], dtype=torch.float64, requires_grad=True)
    loss(pose).backward()
    grad = pose.grad
    assert torch.isfinite(grad).all() and grad.abs().sum() > 0
    # central difference on yaw (smooth direction: tiny step so no sample crosses a cell boundary)
    eps = 1e-7
    e = torch.tensor([0.0, 0.0, eps], dtype=torch.float64)
    with torch.no_grad():
        fd = (loss(pose + e) - loss(pose - e)) / (2 * eps)
    assert abs(float(fd) - float(grad[2])) <= 0.05 * abs(float(fd)) + 1e-3


def _small_scene():
    """A renderer, the room map, a 16 x 16 camera and its pose, shared by the display-render tests."""
    return _renderer(), *_room_map(), Intrinsics.from_hfov(16, 16), pose2d_to_cam_torch(torch.tensor([0.1, 0.2, 0.5]))


def test_bf16_display_render_is_close_to_float32():
    r, lat, cnt, K, T = _small_scene()
    with torch.no_grad():
        rgb32, d32, _ = r.render_image(lat, cnt, T, K)
        rgb16, d16, _ = r.render_image(lat, cnt, T, K, bf16=True)
    assert rgb16.dtype == torch.float32
    assert (rgb32 - rgb16).abs().max() < 0.05 and (d32 - d16).abs().mean() < 0.05


@pytest.mark.filterwarnings("ignore::DeprecationWarning")  # torch's own, raised while compiling
def test_compiled_field_renders_like_the_eager_one():
    """torch.compile'd field: the same image without gradient; gradient calls (tracking) stay eager."""
    r, lat, cnt, K, T = _small_scene()
    with torch.no_grad():
        rgb0, d0, _ = r.render_image(lat, cnt, T, K)
    if not r.compile_field():
        pytest.skip("torch.compile does not work on this machine (no C++ compiler?); the eager field is used")
    assert r._compiled_field is not None
    with torch.no_grad():
        rgb1, d1, _ = r.render_image(lat, cnt, T, K)
    assert torch.allclose(rgb0, rgb1, atol=1e-4) and torch.allclose(d0, d1, atol=1e-4)
    p = torch.tensor([0.1, 0.2, 0.5], requires_grad=True)
    out = r.render_pixels(lat, cnt, pose2d_to_cam_torch(p), K, torch.arange(0, 256, 7))
    out.depth.sum().backward()
    assert p.grad is not None and torch.isfinite(p.grad).all()


def test_compile_failure_keeps_the_eager_field(monkeypatch, caplog):
    def broken(*a, **k):
        raise RuntimeError("no compiler")

    monkeypatch.setattr(torch, "compile", broken)
    r = _renderer()
    assert r.compile_field() is False and r._compiled_field is None
    assert "keeping the eager field" in caplog.text
    lat, cnt = _room_map()
    with torch.no_grad():
        rgb, _, _ = r.render_image(lat, cnt, pose2d_to_cam_torch(torch.tensor([0.1, 0.2, 0.5])),
                                   Intrinsics.from_hfov(8, 8))
    assert rgb.shape == (8, 8, 3)


def test_a_compiled_field_that_fails_later_falls_back(caplog):
    r = _renderer()

    def fails(pm, p):
        raise RuntimeError("recompile failed")

    r._compiled_field = fails
    lat, cnt = _room_map()
    with torch.no_grad():
        rgb, _, _ = r.render_image(lat, cnt, pose2d_to_cam_torch(torch.tensor([0.1, 0.2, 0.5])),
                                   Intrinsics.from_hfov(8, 8))
    assert rgb.shape == (8, 8, 3) and r._compiled_field is None and "eager field" in caplog.text


@pytest.mark.parametrize("kw", [dict(latent_to_head=True), dict(latent_to_mlp=True),
                                dict(latent_to_head=True, latent_to_mlp=True)])
def test_latent_paths_render_and_carry_the_latent_to_the_colour(kw):
    r = _renderer(**kw)
    lat, cnt = _room_map()
    K = Intrinsics.from_hfov(8, 8)
    T = pose2d_to_cam_torch(torch.tensor([0.0, 0.0, 0.3]))
    rgb, depth, op = r.render_image(lat, cnt, T, K)
    assert rgb.shape == (8, 8, 3) and ((rgb >= 0) & (rgb <= 1)).all() and op.mean() > 0.1
    if kw.get("latent_to_head"):
        assert r.head[0].in_features == 32 + 32 + 3 * (1 + 2 * r.cfg.dir_freqs)
        # the colour head reads the composited latent directly: its first-layer weights on the latent part get a
        # gradient from an RGB loss
        out = r.render_pixels(lat, cnt, T, K, torch.arange(64))
        out.rgb.sum().backward()
        assert r.head[0].weight.grad[:, 32:64].abs().sum() > 0
    if kw.get("latent_to_mlp"):
        assert r.mlp.weights[0].shape[1] == 3 * (1 + 2 * r.cfg.pos_freqs) + 32
    # empty space stays empty with the extra paths
    e_rgb, e_depth, e_op = r.render_image(torch.randn(32, 32, 32), torch.zeros(32, 32), T, K)
    assert torch.all(e_op == 0) and torch.allclose(e_rgb, torch.full_like(e_rgb, 0.5))


def test_context_convolutions_start_as_the_plain_lookup_and_learn():
    plain = _renderer()
    ctx = _renderer(context_layers=2, context_width=16)
    missing, unexpected = ctx.load_state_dict(plain.state_dict(), strict=False)
    assert not unexpected and all(k.startswith("context.") for k in missing)
    lat, cnt = _room_map()
    T = pose2d_to_cam_torch(torch.tensor([0.1, 0.0, 0.3]))
    K = Intrinsics.from_hfov(8, 8)
    with torch.no_grad():
        a = plain.render_image(lat, cnt, T, K)
        b = ctx.render_image(lat, cnt, T, K)
    assert all(torch.allclose(x, y, atol=1e-6) for x, y in zip(a, b))  # zero-initialised last layer: identity
    out = ctx.render_pixels(lat, cnt, T, K, torch.arange(64))
    out.rgb.sum().backward()
    assert ctx.context.convs[-1].weight.grad.abs().sum() > 0
    # unobserved cells stay zero and an empty map stays empty
    pm = ctx.prepare(lat, cnt)
    assert torch.all(pm.table[~pm.observed] == 0)
    e_rgb, _, e_op = ctx.render_image(torch.randn(32, 32, 32), torch.zeros(32, 32), T, K)
    assert torch.all(e_op == 0)


def test_second_context_stage_starts_as_the_first_and_sees_13_cells():
    one = _renderer(context_layers=2, context_width=16)
    two = _renderer(context_layers=2, context_width=16, context2_layers=2, context2_dilation=2)
    missing, unexpected = two.load_state_dict(one.state_dict(), strict=False)
    assert not unexpected and missing and all(k.startswith("context2.") for k in missing)
    with torch.no_grad():  # give the first stage some effect, identical in both
        for a, b in zip(one.context.convs, two.context.convs):
            a.weight.normal_(0.0, 0.1)
            b.weight.copy_(a.weight)
    lat, cnt = _room_map()
    with torch.no_grad():
        assert torch.allclose(one.prepare(lat, cnt).table, two.prepare(lat, cnt).table, atol=1e-6)
    assert two.context2.margin == 4
    with torch.no_grad():  # receptive field: 2 dilated layers reach 4 cells on top of the first stage's 2
        for c in two.context2.convs:
            c.weight.normal_(0.0, 0.1)
        base = two.prepare(lat, cnt).image[0]  # (D, Hm, Wm)
        lat2 = lat.clone()
        lat2[:, 10, 10] += 1.0
        moved = (two.prepare(lat2, cnt).image[0] - base).abs().sum(0) > 1e-6  # (Hm, Wm)
    rows, cols = moved.nonzero(as_tuple=True)
    assert int((rows - 10).abs().max()) == 6 and int((cols - 10).abs().max()) == 6
    # the bounding-box crop (observed cells + the margin) gives the same as convolving the whole map
    cnt = torch.zeros_like(cnt)
    cnt[13:19, 12:17] = 2.0
    lat = lat * (cnt > 0)
    with torch.no_grad():
        full = two.context2.convs
        m = (cnt > 0).float()
        x = torch.cat([two.context(lat, cnt > 0), m[None]], 0)[None]
        for i, conv in enumerate(full):
            x = conv(x)
            if i < len(full) - 1:
                x = F.leaky_relu(x, 0.2)
        want = (two.context(lat, cnt > 0) + x[0]) * m
        assert torch.allclose(two.prepare(lat, cnt).image[0], want, atol=1e-5)
    out = two.render_pixels(lat, cnt, pose2d_to_cam_torch(torch.tensor([0.1, 0.0, 0.3])), Intrinsics.from_hfov(8, 8),
                            torch.arange(64))
    out.rgb.sum().backward()
    assert two.context2.convs[0].weight.grad.abs().sum() > 0
