"""F_loc on whole-episode maps of the val split: how near its heatmap's argmax lies to the nav target, for goals the
episode has not reached yet ('future') and for frames it has seen ('seen').

    python benchmarks/diagnostics/episode_map_val.py OUT.json WEIGHTS.pt [WEIGHTS.pt ...]
    SPLIT=test FAR=1 python benchmarks/diagnostics/episode_map_val.py ...

Maps: the precomputed snapshots under cache/trajectories_long/<SPLIT> (default val; python -m
rnr_viz.training.episode_maps --split SPLIT); 96 snapshots per kind, 6 queries each, one fixed seed, so every weights
file sees the same pairs. FAR=1 adds kinds 'future>=2.5m' / 'future>=4m' (unreached goals at least that far from
every pose of the prefix, like an episode goal the agent has not come near). Target: the
observed cell nearest to the query's true position (the nav rule). Also prints the error against the true position
and a 'nearest observed cell' oracle-free reference: the error of always answering the snapshot's mean observed cell.
"""
import json
import os
import sys
from pathlib import Path

import numpy as np
import torch

from rnr_viz.model.localizer import decode, load_localizer
from rnr_viz.scene.splits import split_seeds
from rnr_viz.training.episode_maps import FILE_NAME, EpisodeMapSampler, EpisodeSampleConfig, load_episode_maps
from rnr_viz.training.train_localizer import load_frozen_autoencoder

torch.set_num_threads(2)
out, weights = sys.argv[1], sys.argv[2:]
model = load_frozen_autoencoder("")
split = os.environ.get("SPLIT", "val")
root = Path("cache/trajectories_long") / split
scenes = [load_episode_maps(root / f"apt_{s}" / FILE_NAME) for s in split_seeds(split)]
batches = {}
kinds = [("future", 1.0, 1.0, False), ("seen", 0.0, 1.0, False)]  # as before only_future existed (same pairs)
if os.environ.get("FAR"):
    kinds += [("future>=2.5m", 1.0, 2.5, True), ("future>=4m", 1.0, 4.0, True)]
for kind, fp, dmin, only in kinds:
    s = EpisodeMapSampler(scenes, model, EpisodeSampleConfig(queries_per_map=6, future_prob=fp, min_unseen_dist=dmin,
                                                            only_future=only))
    rng = np.random.default_rng(7)
    batches[kind] = [s.draw(rng) for _ in range(96)]
cell = model.cfg.map.cell_size
res = {}
for w in weights:
    loc = load_localizer(w).eval()
    for kind, bs in batches.items():
        e_t, e_true, e_mean = [], [], []
        for b in bs:
            with torch.no_grad():
                o = loc(b.map_lat, b.map_cnt, b.q_lat, b.q_cnt, b.map_idx)
            d = decode(o, cell, peak_radius=0)
            tgt = (b.target_rc.numpy() - 64)[:, ::-1] * cell
            e_t.append(np.linalg.norm(d["xz"] - tgt, axis=1))
            e_true.append(np.linalg.norm(d["xz"] - b.true_xz.numpy(), axis=1))
            obs = (b.map_cnt[0] > 0).nonzero().float().mean(0).numpy()
            e_mean.append(np.linalg.norm((obs - 64)[::-1] * cell - tgt, axis=1))
        et, eu, em = map(np.concatenate, (e_t, e_true, e_mean))
        r = {"pairs": len(et), "target_r100": float((et < 1).mean()), "target_r200": float((et < 2).mean()),
             "target_median_m": float(np.median(et)), "true_median_m": float(np.median(eu)),
             "mean_cell_median_m": float(np.median(em))}
        res[f"{w}:{kind}"] = r
        print(w, kind, json.dumps({k: round(v, 3) for k, v in r.items()}), flush=True)
Path(out).write_text(json.dumps(res, indent=1))
