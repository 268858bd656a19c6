"""F_loc training: pair sampler rules and the CLI end to end (checkpoint, log, curve, resume) on box-room data."""

import json
import math

import numpy as np
import pytest
import torch

from rnr_viz.model.configs import DecoderConfig, RNRMapConfig
from rnr_viz.model.localizer import load_localizer
from rnr_viz.model.rnr_map import RNRMap, save_checkpoint
from rnr_viz.train import main as train_main
from rnr_viz.training.data import save_trajectories
from rnr_viz.training.loc_data import LocDataConfig, LocSampler


@pytest.fixture(scope="module")
def tiny_model() -> RNRMap:
    torch.manual_seed(0)
    return RNRMap(RNRMapConfig(decoder=DecoderConfig(width=16, layers=2, samples=8))).eval()


@pytest.mark.parametrize("variant,dilation", [("loc", 2), ("nav", 2), ("nav", 0), ("loc", 0)])
def test_sampler_targets(box_room, tiny_model, variant, dilation, make_trajectories):
    traj = make_trajectories()
    s = LocSampler([traj], tiny_model, LocDataConfig(variant=variant, queries_per_map=6, nav_min_dist=0.2,
                                                     support_dilation=dilation))
    b = s.sample(2, np.random.default_rng(1))
    assert b.map_lat.shape[0] == 2 and b.q_lat.shape[0] == 12 and b.map_idx.tolist() == [0] * 6 + [1] * 6
    assert torch.allclose(b.e_gt.sum((1, 2)), torch.ones(12), atol=1e-5)
    from rnr_viz.model.localizer import Localizer, LocalizerConfig, heatmap_support, localization_loss

    support = heatmap_support(b.map_cnt[b.map_idx], dilation)
    assert float(b.e_gt[~support].sum()) == 0.0  # the target lives on the heatmap's support
    # an F_loc with the same support gives a finite loss (a target outside it would make the KL infinite)
    loc = Localizer(LocalizerConfig(widths=(8, 8, 8), support_dilation=dilation))
    loss, _ = localization_loss(loc(b.map_lat, b.map_cnt, b.q_lat, b.q_cnt, b.map_idx), b.e_gt, b.yaw)
    assert torch.isfinite(loss)
    obs = b.map_cnt[b.map_idx] > 0
    rc = b.true_xz.flip(1) / 0.25 + 64
    if variant == "loc":
        assert torch.allclose(b.target_rc, rc)
    else:  # the target is an observed cell (the nearest one to the true position)
        t = b.target_rc.long()
        assert bool(obs[torch.arange(12), t[:, 0], t[:, 1]].all())
    assert float(b.yaw.abs().max()) <= math.pi + 1e-6


def test_cli_end_to_end_and_resume(tmp_path, box_room, tiny_model, make_trajectories):
    traj = make_trajectories()
    for split, seed in (("train", 1000), ("val", 2000)):
        save_trajectories(traj, tmp_path / "data" / split / f"apt_{seed}", {})
    ae = save_checkpoint(tiny_model, tmp_path / "ae.pt")
    out = tmp_path / "run"
    args = ["localizer", "--variant", "nav", "--steps", "2", "--maps-per-step", "1", "--queries-per-map", "2",
            "--val-every", "2", "--val-maps", "1", "--ckpt-every", "1", "--log-every", "1", "--out-dir", str(out),
            "--autoencoder", str(ae), "--data-root", str(tmp_path / "data"), "--scene-limit", "1",
            "--model.support-dilation", "0", "--model.widths", "8", "8", "8", "--model.feat-dim", "8", "--threads", "1"]
    assert train_main(args) == 0
    for name in ("ckpt_latest.pt", "localizer.pt", "log.jsonl", "loss_curve.png", "config.json"):
        assert (out / name).is_file(), name
    loc = load_localizer(out / "localizer.pt")
    assert loc.cfg.widths == (8, 8, 8)
    recs = [json.loads(l) for l in (out / "log.jsonl").read_text().splitlines()]
    assert any("val_r050" in r for r in recs)
    # the nav variant with support_dilation 0 (the shipped nav F_loc's): its targets are on that support
    assert all(math.isfinite(r["loss"]) for r in recs if "loss" in r)
    args[args.index("--steps") + 1] = "3"
    assert train_main(args) == 0
    steps = [json.loads(l)["step"] for l in (out / "log.jsonl").read_text().splitlines() if '"loss"' in l]
    assert steps == [1, 2, 3]  # resumed from step 2
    # a second run initialised from the first one's weights (lr 0: its parameters stay the first run's)
    src = load_localizer(out / "localizer.pt")
    args2 = list(args)
    args2[args2.index("--out-dir") + 1] = str(tmp_path / "run2")
    args2[args2.index("--steps") + 1] = "1"
    assert train_main(args2 + ["--init-from", str(out / "localizer.pt"), "--lr", "0"]) == 0
    got = load_localizer(tmp_path / "run2" / "localizer.pt")
    for (name, a), b in zip(src.named_parameters(), got.parameters()):
        assert torch.equal(a, b), name
    with pytest.raises(ValueError, match="layers differ"):  # another architecture cannot be the start
        train_main(args2[:args2.index("--model.widths")] + ["--model.widths", "8", "16", "8", "--model.feat-dim",
                   "8", "--threads", "1", "--out-dir", str(tmp_path / "run3"), "--init-from",
                   str(out / "localizer.pt")])
