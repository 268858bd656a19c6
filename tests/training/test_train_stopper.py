"""F_stop training: the sampler's labels, the encoded sample cache (built once, reused), and the CLI end to end
(checkpoint, log, curve, resume) on box-room trajectories."""

import json

import numpy as np
import pytest
import torch

from rnr_viz.model.configs import DecoderConfig, RNRMapConfig
from rnr_viz.model.rnr_map import RNRMap, save_checkpoint
from rnr_viz.model.stopper import StopperConfig, load_stopper
from rnr_viz.train import main as train_main
from rnr_viz.training.data import save_trajectories
from rnr_viz.training.train_stopper import StopperSampler, StopperTrainConfig, build_cache, gate_threshold, roc_auc


@pytest.fixture(scope="module")
def tiny_model() -> RNRMap:
    torch.manual_seed(0)
    return RNRMap(RNRMapConfig(decoder=DecoderConfig(width=16, layers=2, samples=8))).eval()


def _cfg(**kw) -> StopperTrainConfig:
    return StopperTrainConfig(map_frames=4, window=8, neg_radius=0.6, hard_neg_max=1.0,
                              model=StopperConfig(cells=9, radius=0.3), **kw)


def test_sampler_labels_by_distance(box_room, make_trajectories):
    traj = make_trajectories(3, 24)
    cfg = _cfg()
    s = StopperSampler([traj], cfg)
    groups = s.groups(6, np.random.default_rng(0), n_pos=2, n_neg=2)
    for g in groups:
        assert g["rgb"].shape[0] == 4 and g["q_rgb"].shape[0] == 4
        assert (g["dist"][g["label"] > 0.5] < 0.3).all() and (g["dist"][g["label"] < 0.5] > 0.6).all()
        assert np.allclose(g["pose"][0], 0.0, atol=1e-6)  # the map is anchored at the window's first frame


def test_cache_built_once_and_reused(tmp_path, box_room, tiny_model, make_trajectories):
    traj = make_trajectories(3, 24)
    cfg = _cfg()
    s = StopperSampler([traj], cfg)
    path = tmp_path / "cache.pt"
    a = build_cache(tiny_model, s, 3, np.random.default_rng(0), cfg, path)
    assert a["c_lat"].shape == (12, 32, 9, 9) and a["c_lat"].dtype == torch.float16 and a["y"].sum() == 6
    mtime = path.stat().st_mtime_ns
    b = build_cache(tiny_model, s, 3, np.random.default_rng(99), cfg, path)  # same key: loaded, not rebuilt
    assert path.stat().st_mtime_ns == mtime and torch.equal(a["q_lat"], b["q_lat"])


def test_cli_end_to_end_and_resume(tmp_path, box_room, tiny_model, make_trajectories):
    traj = make_trajectories(3, 24)
    for split, seed in (("train", 1000), ("val", 2000)):
        save_trajectories(traj, tmp_path / "data" / split / f"apt_{seed}", {})
    ae = save_checkpoint(tiny_model, tmp_path / "ae.pt")
    out = tmp_path / "run"
    args = ["stopper", "--steps", "2", "--batch", "4", "--train-maps", "2", "--val-maps", "1", "--val-every", "2",
            "--ckpt-every", "1", "--map-frames", "4", "--window", "8", "--neg-radius", "0.6", "--hard-neg-max", "1.0",
            "--model.cells", "9", "--model.radius", "0.3", "--model.embed-dim", "16", "--model.conv-channels", "8",
            "--weights", str(ae), "--data-root", str(tmp_path / "data"), "--out-dir", str(out), "--threads", "1"]
    assert train_main(args) == 0
    for name in ("ckpt_latest.pt", "stopper.pt", "log.jsonl", "loss_curve.png", "config.json", "cache_train.pt"):
        assert (out / name).is_file(), name
    loaded = load_stopper(out / "stopper.pt")
    assert loaded.cfg.cells == 9 and 0.0 <= loaded.gate_threshold <= 1.0  # the calibrated gate travels with it
    recs = [json.loads(l) for l in (out / "log.jsonl").read_text().splitlines()]
    assert any("val_acc" in r for r in recs)
    args[args.index("--steps") + 1] = "3"
    assert train_main(args) == 0
    recs = [json.loads(l) for l in (out / "log.jsonl").read_text().splitlines()]
    assert [r["step"] for r in recs if "val_acc" not in r] == [1, 2, 3]  # resumed from step 2


def test_sampler_draws_own_trajectory_queries_but_never_the_agents_view(box_room, make_trajectories):
    """The paper's rule: queries come from the map's own trajectory (embedded frames included) with
    ``in_trajectory_prob``; the agent's own frame +- ``self_exclude`` is never a query."""
    traj = make_trajectories(3, 24)
    counts = {}
    for prob in (1.0, 0.0):
        s = StopperSampler([traj], _cfg(in_trajectory_prob=prob, self_exclude=1))
        groups = s.groups(16, np.random.default_rng(1), n_pos=2, n_neg=2)
        counts[prob] = sum(int(g["own"].sum()) for g in groups)
        for g in groups:
            assert (np.abs(g["q_index"] - g["agent_index"]) > 1).all()  # never the agent's view (+- 1 step)
            traj_of = g["q_index"] // traj.pose.shape[1]
            assert ((traj_of == g["agent_index"] // traj.pose.shape[1]) >= (g["own"] > 0.5)).all()
        if prob == 1.0:  # embedded frames are among the queries (the map's own views)
            assert any(np.isin(g["q_index"], g["map_index"]).any() for g in groups)
    assert counts[1.0] > counts[0.0]  # with 0, own queries only where the scene offers no other frame


def test_gate_threshold_keeps_the_asked_recall_and_auc_is_exact():
    prob = torch.tensor([0.9, 0.8, 0.7, 0.6, 0.75, 0.2, 0.1])
    y = torch.tensor([1.0, 1, 1, 1, 0, 0, 0])
    assert gate_threshold(prob, y, 0.75) == pytest.approx(0.7)  # keeps 3 of 4 positives
    assert gate_threshold(prob, y, 1.0) == pytest.approx(0.6)
    assert gate_threshold(prob, torch.zeros(7), 0.9) == 0.5  # no positives: the neutral threshold
    # AUC: 12 positive-negative pairs, the 0.75 negative beats 0.7 and 0.6 -> 10 / 12
    assert roc_auc(prob, y > 0.5) == pytest.approx(10 / 12)
