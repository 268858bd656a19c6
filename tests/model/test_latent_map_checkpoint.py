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


def test_encoder_fingerprint_guards_networks_trained_on_another_encoder(tmp_path):
    from rnr_viz.model.localizer import Localizer, LocalizerConfig, load_localizer, save_localizer
    from rnr_viz.model.stopper import Stopper, StopperConfig, load_stopper, save_stopper

    torch.manual_seed(0)
    a, b = RNRMap(RNRMapConfig()), RNRMap(RNRMapConfig())
    fa, fb = a.encoder_fingerprint(), b.encoder_fingerprint()
    assert fa != fb and len(fa) == 16 and fa == a.encoder_fingerprint()  # deterministic, weight-dependent
    b.encoder.load_state_dict(a.encoder.state_dict())
    assert b.encoder_fingerprint() == fa  # the encoder's weights alone decide it (decoders differ)
    with torch.no_grad():
        b.encoder.out.bias[0] += 1e-3
    fb = b.encoder_fingerprint()
    assert fb != fa
    lp = save_localizer(Localizer(LocalizerConfig()), tmp_path / "loc.pt", {"encoder_fingerprint": fa})
    sp = save_stopper(Stopper(StopperConfig()), tmp_path / "stop.pt", {"encoder_fingerprint": fa})
    load_localizer(lp, fa), load_stopper(sp, fa), load_localizer(lp), load_stopper(sp)  # match / unchecked: fine
    with pytest.raises(ValueError, match="trained on the latents of encoder"):
        load_localizer(lp, fb)
    with pytest.raises(ValueError, match="F_stop .* trained on"):
        load_stopper(sp, fb)


def test_shipped_localizers_and_stopper_were_trained_on_the_shipped_encoder():
    """Swapping the autoencoder without retraining F_loc / F_stop would feed them another encoder's latents."""
    from rnr_viz.model.localizer import default_localizer_path, load_localizer
    from rnr_viz.model.stopper import default_stopper_path, load_stopper

    fp = load_checkpoint(default_weights_path()).encoder_fingerprint()
    for variant in ("loc", "nav"):
        load_localizer(default_localizer_path(variant), fp)
        meta = torch.load(default_localizer_path(variant), map_location="cpu", weights_only=True)["meta"]
        assert meta["encoder_fingerprint"] == fp
    load_stopper(default_stopper_path(), fp)
    assert torch.load(default_stopper_path(), map_location="cpu", weights_only=True)["meta"]["encoder_fingerprint"] == fp
