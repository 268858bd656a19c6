"""Whole-episode F_loc training maps: snapshots equal sequential F_map, the sampler's query and target rules, and the
trainer with ``--episode-maps`` end to end."""

import json
import math

import numpy as np
import pytest
import torch

from rnr_viz.geometry.camera import Intrinsics
from rnr_viz.model.configs import DecoderConfig, RNRMapConfig
from rnr_viz.model.localizer import Localizer, LocalizerConfig, heatmap_support, localization_loss
from rnr_viz.model.query import embed_query
from rnr_viz.model.rnr_map import RNRMap, save_checkpoint
from rnr_viz.train import main as train_main
from rnr_viz.training.data import save_trajectories
from rnr_viz.training.episode_maps import (FILE_NAME, EpisodeMapConfig, EpisodeMapSampler, EpisodeSampleConfig,
                                           cache_episode_maps, load_episode_maps, precompute_trajectory)

CFG = EpisodeMapConfig(snapshots=(5, 11, 24, 99), query_stride=3, query_cells=9, chunk=7)


@pytest.fixture(scope="module")
def tiny_model() -> RNRMap:
    torch.manual_seed(0)
    return RNRMap(RNRMapConfig(decoder=DecoderConfig(width=16, layers=2, samples=8))).eval()


def _frame(traj, t, f):
    rgb = torch.from_numpy(np.asarray(traj.rgb[t, f])).permute(2, 0, 1).float() / 255.0
    return rgb, torch.from_numpy(np.asarray(traj.depth[t, f], dtype=np.float32))


def test_snapshots_equal_sequential_integration(tiny_model, make_trajectories):
    traj = make_trajectories(n=2, steps=24)
    ep = precompute_trajectory(tiny_model, traj, 1, CFG)
    assert ep.frames.tolist() == [5, 11, 24]  # 99 frames is longer than the trajectory: skipped
    assert ep.lat.dtype == np.float16 and ep.lat.shape[0] == 3
    assert np.allclose(ep.pose[0], 0.0, atol=1e-6)  # the map frame is the first pose's
    K = Intrinsics.from_hfov(32, 32)
    state = tiny_model.new_map()
    for f in range(24):
        rgb, depth = _frame(traj, 1, f)
        state = tiny_model.integrate(state, rgb, depth, torch.from_numpy(ep.pose[f]), K)
        if f + 1 in ep.frames:
            s = ep.frames.tolist().index(f + 1)
            assert torch.equal(state.counts, torch.from_numpy(ep.cnt[s]))
            assert torch.allclose(state.latents, torch.from_numpy(ep.lat[s].astype(np.float32)), atol=2e-3)
    assert ep.q_frame.tolist() == list(range(0, 24, 3))
    rgb, depth = _frame(traj, 1, 9)
    with torch.no_grad():
        ql, qc = embed_query(tiny_model.encode(rgb[None], depth[None]), depth[None], K, 9)
    j = ep.q_frame.tolist().index(9)
    assert torch.equal(qc[0], torch.from_numpy(ep.q_cnt[j]))
    assert torch.allclose(ql[0], torch.from_numpy(ep.q_lat[j].astype(np.float32)), atol=2e-3)


@pytest.mark.parametrize("future_prob", [0.0, 1.0])
def test_sampler_targets_and_future_queries(tmp_path, tiny_model, make_trajectories, future_prob):
    traj = make_trajectories(n=2, steps=24)
    save_trajectories(traj, tmp_path / "train" / "apt_1000", {})
    paths = cache_episode_maps(tiny_model, "train", tmp_path, CFG, limit=1)
    assert paths == [tmp_path / "train" / "apt_1000" / FILE_NAME]
    eps = load_episode_maps(paths[0])
    assert len(eps) == 2
    s = EpisodeMapSampler([eps], tiny_model, EpisodeSampleConfig(queries_per_map=5, future_prob=future_prob,
                                                                min_unseen_dist=0.3))
    rng = np.random.default_rng(3)
    for _ in range(6):
        b = s.draw(rng)
        assert b.map_lat.shape == (1, 32, 128, 128) and b.q_lat.shape == (5, 32, 9, 9)
        assert torch.allclose(b.e_gt.sum((1, 2)), torch.ones(5), atol=1e-5)
        assert float(b.e_gt[~heatmap_support(b.map_cnt.expand(5, -1, -1), 0)].sum()) == 0.0
        t = b.target_rc.long()
        assert bool((b.map_cnt[0][t[:, 0], t[:, 1]] > 0).all())  # targets are observed cells
        ep, k = next((e, int(f)) for e in eps for f, c in zip(e.frames, e.cnt)
                     if np.array_equal(c, b.map_cnt[0].numpy()))  # the snapshot drawn and its prefix length
        d = np.sqrt(((b.true_xz.numpy()[:, None] - ep.pose[None, :k, :2]) ** 2).sum(-1)).min(1)
        if future_prob == 1.0:  # every query is away from the prefix's poses (when such a frame exists)
            future = [(f >= k) and np.min(np.linalg.norm(ep.pose[:k, :2] - ep.pose[f, :2], axis=1)) >= 0.3
                      for f in ep.q_frame]
            if any(future):
                assert bool((d >= 0.3 - 1e-5).all())
        assert float(b.yaw.abs().max()) <= math.pi + 1e-6
    strict = EpisodeMapSampler([eps], tiny_model, EpisodeSampleConfig(queries_per_map=4, only_future=True,
                                                                      min_unseen_dist=0.3))
    for _ in range(4):  # every query is a later frame away from the prefix, whatever future_prob says
        b = strict.draw(rng)
        ep, k = next((e, int(f)) for e in eps for f, c in zip(e.frames, e.cnt)
                     if np.array_equal(c, b.map_cnt[0].numpy()))
        d = np.sqrt(((b.true_xz.numpy()[:, None] - ep.pose[None, :k, :2]) ** 2).sum(-1)).min(1)
        assert bool((d >= 0.3 - 1e-5).all())
    with pytest.raises(ValueError, match="only_future"):
        EpisodeMapSampler([eps], tiny_model, EpisodeSampleConfig(only_future=True, min_unseen_dist=99.0)).draw(rng)
    loc = Localizer(LocalizerConfig(widths=(8, 8, 8), feat_dim=8, query_cells=9, support_dilation=0))
    b = s.sample(2, rng)
    loss, _ = localization_loss(loc(b.map_lat, b.map_cnt, b.q_lat, b.q_cnt, b.map_idx), b.e_gt, b.yaw)
    assert torch.isfinite(loss)


def test_missing_episode_maps_say_how_to_make_them(tmp_path):
    with pytest.raises(FileNotFoundError, match="rnr_viz.training.episode_maps"):
        load_episode_maps(tmp_path / "nope.npz")


def test_trainer_with_episode_maps(tmp_path, tiny_model, make_trajectories):
    traj = make_trajectories(n=2, steps=24)
    for split, seed in (("train", 1000), ("val", 2000)):
        save_trajectories(traj, tmp_path / "data" / split / f"apt_{seed}", {})
        cache_episode_maps(tiny_model, split, tmp_path / "data", EpisodeMapConfig(snapshots=(12, 24)), limit=1)
    ae = save_checkpoint(tiny_model, tmp_path / "ae.pt")
    out = tmp_path / "run"
    args = ["localizer", "--variant", "nav", "--steps", "3", "--maps-per-step", "2", "--queries-per-map", "2",
            "--val-every", "3", "--val-maps", "2", "--ckpt-every", "3", "--log-every", "1", "--out-dir", str(out),
            "--autoencoder", str(ae), "--data-root", str(tmp_path / "data"), "--scene-limit", "1",
            "--episode-maps", str(tmp_path / "data"), "--episode-prob", "0.5",
            "--model.support-dilation", "0", "--model.widths", "8", "8", "8", "--model.feat-dim", "8", "--threads", "1"]
    assert train_main(args) == 0
    recs = [json.loads(line) for line in (out / "log.jsonl").read_text().splitlines()]
    val = [r for r in recs if "val_ep_r100" in r]
    assert len(val) == 1 and "val_r100" in val[0] and 0.0 <= val[0]["val_ep_r100"] <= 1.0
    assert all(math.isfinite(r["loss"]) for r in recs if "loss" in r)
