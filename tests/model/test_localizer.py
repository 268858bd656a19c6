"""F_loc: query rotation direction and exactness, FFT correlation, planted-patch search, heatmap masking, I/O."""

import math

import numpy as np
import pytest
import torch

from rnr_viz.geometry.grid import map_xz_to_cell
from rnr_viz.geometry.transforms import Pose2D
from rnr_viz.model.localizer import (Localizer, LocalizerConfig, correlate_direct, correlate_fft, decode,
                                     subcell_peak,
                                     gaussian_heatmap, heatmap_support, heading_bin, key_spectrum, load_localizer, localization_loss,
                                     observed_window, save_localizer)
from rnr_viz.model.query import rotate_all, rotate_grid

N = 33


def _planted(yaw: float, pts_local: np.ndarray, feats: torch.Tensor) -> torch.Tensor:
    """A (D, N, N) map with feature i at the cell of agent-frame point i seen from a camera at (0, 0, yaw)."""
    m = torch.zeros(feats.shape[1], N, N)
    cells = map_xz_to_cell(Pose2D(0.0, 0.0, yaw).apply(pts_local), cells=N)
    for (r, c), f in zip(cells, feats):
        m[:, r, c] = f
    return m


@pytest.mark.parametrize("k", [1, 2, 3])
def test_rotation_matches_registration_convention_exactly(k):
    rng = np.random.default_rng(0)
    pts = np.stack([rng.uniform(-3, 3, 12), rng.uniform(-3.5, -0.5, 12)], 1)  # (x, z): in front of the camera
    feats = torch.randn(12, 4)
    q = _planted(0.0, pts, feats)
    yaw = k * math.pi / 2
    seen = _planted(yaw, pts, feats)  # the same points observed by a camera turned left by yaw
    assert torch.equal(rotate_grid(q[None], yaw)[0], seen)
    assert torch.equal(rotate_grid(q[None], yaw)[0], torch.rot90(q, k, dims=(-2, -1)))
    assert torch.equal(rotate_all(q[None], 36)[0, 9 * k], seen)


def test_rotation_direction_for_non_right_angles():
    pts = np.array([[0.0, -3.0]])  # one point 3 m straight ahead
    q = _planted(0.0, pts, torch.ones(1, 1))
    for deg in (30, 60, 130, -40):
        yaw = math.radians(deg)
        rot = rotate_grid(q[None], yaw)[0, 0]
        r, c = np.unravel_index(int(rot.argmax()), rot.shape)
        want = map_xz_to_cell(Pose2D(0, 0, yaw).apply(pts), cells=N)[0]
        assert abs(r - want[0]) <= 1 and abs(c - want[1]) <= 1, deg
    assert torch.allclose(rotate_all(q[None], 36)[0, 3], rotate_grid(q[None], math.radians(30)), atol=1e-5)


def test_fft_correlation_equals_direct_conv():
    g = torch.Generator().manual_seed(0)
    key = torch.randn(2, 3, 20, 27, generator=g)
    filt = torch.randn(2, 5, 3, 7, 7, generator=g)
    a = correlate_fft(key_spectrum(key, 7), filt, 20, 27)
    b = correlate_direct(key, filt)
    assert torch.allclose(a, b, atol=1e-4)


def _patch_problem(yaw_idx: int, r0: int = 40, c0: int = 27):
    g = torch.Generator().manual_seed(yaw_idx)
    m = torch.nn.functional.normalize(torch.randn(32, 64, 64, generator=g), dim=0)
    crop = m[:, r0 - 16 : r0 + 17, c0 - 16 : c0 + 17]
    q = rotate_grid(crop[None], -yaw_idx * math.radians(10))[0]  # the query as its own camera saw it
    return m, q, r0, c0


@pytest.mark.parametrize("yaw_idx", [0, 9, 27, 18])
def test_raw_correlation_finds_planted_patch(yaw_idx):
    m, q, r0, c0 = _patch_problem(yaw_idx)
    corr = correlate_fft(key_spectrum(m[None], N), rotate_all(q[None], 36), 64, 64)[0]
    r, y, x = np.unravel_index(int(corr.argmax()), corr.shape)
    assert (r, y, x) == (yaw_idx, r0, c0)


@pytest.mark.parametrize("cfg,yaw_idx", [(LocalizerConfig(), 18), (LocalizerConfig(), 4),
                                         (LocalizerConfig(rotations=36, feat_dim=16), 9)])
def test_untrained_localizer_is_raw_correlation_and_finds_patch(cfg, yaw_idx):
    torch.manual_seed(0)
    m, q, r0, c0 = _patch_problem(yaw_idx)
    loc = Localizer(cfg).eval()
    counts = torch.ones(1, 64, 64)
    with torch.no_grad():
        out = loc(m[None], counts, q[None], torch.ones(1, N, N))
    d = decode(out, peak_radius=0)
    assert tuple(d["cell"][0]) == (r0, c0)
    want = math.radians(10 * yaw_idx)
    assert abs((d["yaw_corr"][0] - want + math.pi) % (2 * math.pi) - math.pi) < 1e-5
    assert d["xz"][0].tolist() == [(c0 - 32) * 0.25, (r0 - 32) * 0.25]


def test_bf16_unets_find_the_same_patch_with_float32_outputs():
    """The opt-in bfloat16 U-Nets (``bf16=True``) keep float32 outputs, close to the float32 run, same peak."""
    torch.manual_seed(0)
    m, q, r0, c0 = _patch_problem(4)
    loc = Localizer(LocalizerConfig()).eval()
    counts = torch.ones(1, 64, 64)
    with torch.no_grad():
        ref = loc(m[None], counts, q[None], torch.ones(1, N, N))
        out = loc(m[None], counts, q[None], torch.ones(1, N, N), bf16=True)
    assert out.log_heatmap.dtype == torch.float32 and out.heading_logits.dtype == torch.float32
    assert tuple(decode(out, peak_radius=0)["cell"][0]) == tuple(decode(ref, peak_radius=0)["cell"][0]) == (r0, c0)
    assert float((out.corr - ref.corr).abs().max()) < 0.05 * float(ref.corr.abs().max())


def test_channels_last_layout_gives_the_nchw_outputs():
    """The localizer's convolutions run channels-last (speed); a copy in the default layout gives the same outputs."""
    import copy

    torch.manual_seed(3)
    loc = Localizer(LocalizerConfig()).eval()
    for m in loc.modules():  # a trained-like model: non-zero heads so every layer matters
        if isinstance(m, torch.nn.Conv2d):
            torch.nn.init.normal_(m.weight, std=0.1)
    assert loc.f_k.inc[0].weight.is_contiguous(memory_format=torch.channels_last)
    nchw = copy.deepcopy(loc).to(memory_format=torch.contiguous_format)
    lat, counts = torch.randn(1, 32, 64, 64), torch.ones(1, 64, 64)
    q, qc = torch.randn(1, 32, N, N), torch.ones(1, N, N)
    with torch.no_grad():
        a, b = loc(lat, counts, q, qc), nchw(lat, counts, q, qc)
    assert torch.allclose(a.log_heatmap, b.log_heatmap, atol=1e-4)
    assert torch.allclose(a.heading_logits, b.heading_logits, atol=1e-4)


@pytest.mark.parametrize("dilation", [0, 2])
def test_heatmap_masked_to_its_support_and_normalised(dilation):
    torch.manual_seed(1)
    lat = torch.randn(2, 32, 128, 128)
    counts = torch.zeros(2, 128, 128)
    counts[0, 50:80, 60:70] = 3
    counts[1, 30:45, 20:90] = 1
    lat = lat * (counts > 0).unsqueeze(1)
    loc = Localizer(LocalizerConfig(support_dilation=dilation)).eval()
    with torch.no_grad():
        out = loc(lat, counts, torch.randn(3, 32, N, N), torch.ones(3, N, N), torch.tensor([0, 1, 1]))
    e = out.log_heatmap.exp()
    assert torch.allclose(e.sum((1, 2)), torch.ones(3), atol=1e-5)
    support = heatmap_support(counts[[0, 1, 1]], dilation)
    assert float(e[~support].abs().max()) == 0.0 and bool((e[support] > 0).all())
    r0, r1, c0, c1 = observed_window(counts, N, 4)
    assert r0 <= 26 and r1 >= 84 and c0 <= 16 and c1 >= 94 and (r1 - r0 + N - 1) % 16 == 0


def test_heatmap_support():
    counts = torch.zeros(1, 9, 9)
    counts[0, 4, 4] = 2
    assert torch.equal(heatmap_support(counts, 0), counts > 0)
    grown = heatmap_support(counts, 1)
    assert int(grown.sum()) == 9 and bool(grown[0, 3:6, 3:6].all())
    counts[0, 0, 0] = 1  # at the map edge the window is clipped
    assert int(heatmap_support(counts, 2).sum()) == 25 + 9 - 1  # 5x5 around (4, 4), 3x3 clipped at (0, 0), (2, 2) shared


def test_gaussian_heatmap_and_loss():
    counts = torch.zeros(1, 16, 16)
    counts[0, 4:12, 4:12] = 1
    e = gaussian_heatmap(torch.tensor([[6.0, 7.0]]), counts)
    assert abs(float(e.sum()) - 1) < 1e-6 and e[0].argmax().item() == 6 * 16 + 7 and float(e[counts == 0].sum()) == 0
    far = gaussian_heatmap(torch.tensor([[0.0, 100.0]]), counts)  # no mass on observed cells: nearest observed cell
    assert far[0, 4, 11] == 1.0
    out = type("O", (), {})()
    out.log_heatmap = torch.log(e.clamp(min=1e-30)).masked_fill(counts == 0, float("-inf"))
    out.heading_logits = torch.tensor([[0.0, 50.0] + [0.0] * 16])
    loss, parts = localization_loss(out, e, torch.tensor([math.radians(21.0)]))
    assert abs(parts["kl"]) < 1e-4 and parts["heading_ce"] < 1e-3
    assert heading_bin(torch.tensor([0.0, math.radians(-9.0), math.radians(31.0), math.pi]), 18).tolist() == [0, 0, 2, 9]


def test_localizer_checkpoint_roundtrip(tmp_path):
    loc = Localizer(LocalizerConfig(widths=(8, 8, 8), feat_dim=8))
    p = save_localizer(loc, tmp_path / "l.pt", {"step": 3})
    back = load_localizer(p)
    assert back.cfg == loc.cfg
    assert all(torch.equal(a, b) for a, b in zip(loc.state_dict().values(), back.state_dict().values()))
    with pytest.raises(FileNotFoundError):
        load_localizer(tmp_path / "missing.pt")


def test_subcell_peak_is_the_weighted_mean_of_the_window():
    heat = torch.zeros(2, 9, 9)
    heat[0, 4, 4], heat[0, 4, 5] = 0.5, 0.5  # mass split between two cells: half-way
    heat[1, 0, 0], heat[1, 1, 0], heat[1, 8, 8] = 0.6, 0.2, 0.2  # at the border; a far mode carries no weight
    row, col = torch.tensor([4, 0]), torch.tensor([4, 0])
    got = subcell_peak(heat, row, col, 2)
    assert torch.allclose(got, torch.tensor([[4.0, 4.5], [0.25, 0.0]]))
    assert torch.equal(subcell_peak(heat, row, col, 0), torch.tensor([[4.0, 4.0], [0.0, 0.0]]))


def test_decode_position_uses_the_subcell_peak():
    logits = torch.full((1, 9, 9), -1e4)
    logits[0, 4, 4], logits[0, 5, 4] = 0.0, math.log(1 / 3)  # probabilities 3/4 and 1/4
    from rnr_viz.model.localizer import LocalizerOutput

    out = LocalizerOutput(torch.log_softmax(logits.flatten(1), 1).view(1, 9, 9), torch.zeros(1, 18),
                          torch.zeros(1, 18, 9, 9))
    d = decode(out, cell_size=0.25, peak_radius=2)
    assert tuple(d["cell"][0]) == (4, 4)
    np.testing.assert_allclose(d["xz"][0], [0.0, 0.25 * 0.25], atol=1e-6)
    np.testing.assert_allclose(decode(out, peak_radius=0)["xz"][0], [0.0, 0.0])
