"""Autoencoder trainer: tiny overfit run, CLI end-to-end with checkpoint / log / curve / resume."""

import json

import numpy as np
import pytest
import torch

from rnr_viz.model.configs import DecoderConfig, RNRMapConfig
from rnr_viz.model.rnr_map import load_checkpoint
from rnr_viz.train import main as train_main
from rnr_viz.training.common import Batch, FixedBatchSource, SyntheticBatchSource
from rnr_viz.training.train_autoencoder import AutoencoderTrainConfig, train


def test_synthetic_batch_format():
    b = SyntheticBatchSource((16, 16), frames=3).sample(2, np.random.default_rng(0))
    assert isinstance(b, Batch)
    assert b.rgb.shape == (2, 3, 3, 16, 16) and b.depth.shape == (2, 3, 16, 16) and b.pose.shape == (2, 3, 3)
    assert torch.all(b.pose[:, 0] == 0) and (b.depth > 0).float().mean() > 0.9


def test_tiny_overfit_loss_falls(tmp_path):
    batch = SyntheticBatchSource((32, 32), frames=4).sample(1, np.random.default_rng(3))
    src = FixedBatchSource(batch)
    cfg = AutoencoderTrainConfig(steps=40, warmup_steps=0, lr_final_fraction=1.0, batch_sequences=1, frames=4, image_hw=(32, 32), rays_per_sequence=256,
                                 lr=3e-3, val_every=40, val_sequences=1, val_rays=256, ckpt_every=40, log_every=1,
                                 out_dir=str(tmp_path / "run"), resume=False,
                                 model=RNRMapConfig(decoder=DecoderConfig(width=32, layers=3, samples=16)))
    train(cfg, (src, src))
    recs = [json.loads(l) for l in (tmp_path / "run" / "log.jsonl").read_text().splitlines()]
    losses = [r["loss"] for r in recs if "loss" in r]
    assert np.mean(losses[-5:]) < 0.75 * np.mean(losses[:5])


def test_cli_end_to_end_and_resume(tmp_path):
    out = tmp_path / "cli"
    args = ["autoencoder", "--steps", "2", "--batch-sequences", "1", "--frames", "2", "--image-hw", "16", "16",
            "--rays-per-sequence", "64", "--val-every", "2", "--val-sequences", "1", "--val-rays", "32",
            "--ckpt-every", "1", "--log-every", "1", "--out-dir", str(out), "--model.decoder.samples", "8",
            "--model.decoder.width", "16"]
    assert train_main(args) == 0
    for name in ("ckpt_latest.pt", "autoencoder.pt", "log.jsonl", "loss_curve.png", "config.json"):
        assert (out / name).is_file(), name
    model = load_checkpoint(out / "autoencoder.pt")
    assert model.cfg.decoder.width == 16
    args[args.index("--steps") + 1] = "3"
    assert train_main(args) == 0
    steps = [json.loads(l)["step"] for l in (out / "log.jsonl").read_text().splitlines() if "loss" in l]
    assert steps == [1, 2, 3]  # resumed from step 2, not restarted


def test_decoder_only_training_from_a_checkpoint(tmp_path):
    """--init-from copies the encoder (and matching decoder tensors); --freeze-encoder leaves the encoder unchanged."""
    batch = SyntheticBatchSource((16, 16), frames=2).sample(1, np.random.default_rng(5))
    src = FixedBatchSource(batch)
    small = dict(batch_sequences=1, frames=2, image_hw=(16, 16), rays_per_sequence=64, val_every=0, ckpt_every=3,
                 log_every=1, resume=False, warmup_steps=0)
    base_model = RNRMapConfig(decoder=DecoderConfig(width=16, layers=2, samples=8))
    train(AutoencoderTrainConfig(steps=3, out_dir=str(tmp_path / "base"), model=base_model, **small), (src, src))
    base = load_checkpoint(tmp_path / "base" / "autoencoder.pt")
    wide = RNRMapConfig(decoder=DecoderConfig(width=24, layers=2, samples=8))
    train(AutoencoderTrainConfig(steps=3, out_dir=str(tmp_path / "wide"), model=wide, lr=1e-2,
                                 init_from=str(tmp_path / "base" / "autoencoder.pt"), freeze_encoder=True, **small),
          (src, src))
    out = load_checkpoint(tmp_path / "wide" / "autoencoder.pt")
    assert out.cfg.decoder.width == 24
    for (k, a), b in zip(base.encoder.state_dict().items(), out.encoder.state_dict().values()):
        assert torch.equal(a, b), k
    # the colour head's last layer has the same shape in both decoders: copied, then trained away from the copy
    assert not torch.equal(base.renderer.head[-1].weight, out.renderer.head[-1].weight)


def test_init_from_rejects_another_encoder(tmp_path):
    from rnr_viz.model.configs import EncoderConfig
    from rnr_viz.model.rnr_map import RNRMap, save_checkpoint
    from rnr_viz.training.train_autoencoder import initialise_from

    path = save_checkpoint(RNRMap(RNRMapConfig(encoder=EncoderConfig(block_channels=32))), tmp_path / "a.pt")
    with pytest.raises(ValueError, match="encoder"):
        initialise_from(RNRMap(RNRMapConfig()), str(path))
