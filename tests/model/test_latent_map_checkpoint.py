"""Saved-map format and checkpoint round trips, RNRMap.integrate."""

import numpy as np
import pytest
import torch

from rnr_viz.geometry.camera import Intrinsics
from rnr_viz.geometry.transforms import Pose2D
from rnr_viz.model.configs import DecoderConfig, RNRMapConfig
from rnr_viz.model.latent_map import LatentMap
from rnr_viz.model.rnr_map import RNRMap, default_weights_path, load_checkpoint, save_checkpoint


def _map() -> LatentMap:
    rng = np.random.default_rng(0)
    counts = np.zeros((16, 16), np.float32)
    counts[3:9, 4:12] = rng.integers(1, 5, (6, 8))
    lat = rng.normal(size=(32, 16, 16)).astype(np.float32) * (counts > 0)
    return LatentMap(lat, counts, Pose2D(1.5, -2.0, 0.3), 0.25, 0.1)


def test_latent_map_round_trip_and_pca(tmp_path):
    m = _map()
    p = m.save(tmp_path / "m.npz")
    m2 = LatentMap.load(p)
    assert np.array_equal(m2.latents, m.latents) and np.array_equal(m2.counts, m.counts)
    assert m2.T_world_map == m.T_world_map and m2.cell_size == 0.25 and m2.floor_y == 0.1
    img, basis = m.pca_rgb()
    assert img.shape == (16, 16, 3) and img.dtype == np.uint8
    assert (img[~m.observed_mask()] == 0).all() and img[m.observed_mask()].std() > 0
    img2, _ = m.pca_rgb(basis)
    assert np.array_equal(img, img2)


def test_latent_map_bad_files(tmp_path):
    with pytest.raises(FileNotFoundError, match="nope.npz"):
        LatentMap.load(tmp_path / "nope.npz")
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a zip")
    with pytest.raises(ValueError, match="bad.npz"):
        LatentMap.load(bad)
    np.savez(tmp_path / "other.npz", x=np.zeros(3))
    with pytest.raises(ValueError, match="missing"):
        LatentMap.load(tmp_path / "other.npz")


def test_checkpoint_round_trip(tmp_path):
    torch.manual_seed(0)
    cfg = RNRMapConfig(decoder=DecoderConfig(width=32, samples=8))
    model = RNRMap(cfg)
    p = save_checkpoint(model, tmp_path / "w.pt", {"note": "test"})
    loaded = load_checkpoint(p)
    assert loaded.cfg == cfg
    for (k, a), (_, b) in zip(model.state_dict().items(), loaded.state_dict().items()):
        assert torch.equal(a, b), k
    (tmp_path / "junk.pt").write_bytes(b"junk")
    with pytest.raises(ValueError, match="junk.pt"):
        load_checkpoint(tmp_path / "junk.pt")
    with pytest.raises(FileNotFoundError, match="missing.pt"):
        load_checkpoint(tmp_path / "missing.pt")
    assert default_weights_path().name == "autoencoder.pt"


def test_integrate_and_render_full_image():
    torch.manual_seed(0)
    model = RNRMap(RNRMapConfig()).eval()
    K = Intrinsics.from_hfov(16, 16)
    state = model.new_map()
    rgb, depth = torch.rand(3, 16, 16), torch.full((16, 16), 2.0)
    with torch.no_grad():
        state = model.integrate(state, rgb, depth, torch.zeros(3), K)
        n1 = state.counts.sum()
        state = model.integrate(state, rgb, depth, torch.tensor([0.0, 0.0, 3.14159]), K)
        img, d, op = model.render(state, torch.zeros(3), K)
    assert n1 == 64 and state.counts.sum() == 128  # 8x8 feature pixels per frame
    assert img.shape == (16, 16, 3) and d.shape == (16, 16) and op.max() > 0
