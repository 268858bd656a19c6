"""Training of the stopper F_stop (RNR-Map supp. "Stopper F_stop" / "Training": trained on the random navigation
trajectories with the encoder frozen).

A sample: in one scene, ``map_frames`` frames of a trajectory window (the last one is the agent's current frame) are
embedded into a map anchored at the window's first frame (F_map); the egocentric crop around the agent's pose is the
map input; the target is m_trg of one query frame. Label 1 when the query camera is within ``radius`` (1 m, the
success radius) of the agent, 0 when it is farther than ``neg_radius``; positives and negatives are balanced.

Queries follow the paper's rule ("a query frame from the trajectory", embedded or not, and F_stop decides whether it
lies near the map's anchor): with ``in_trajectory_prob`` a query is a frame of the map's own trajectory around the
window (embedded frames included, the agent's own frame +- ``self_exclude`` steps excluded), else a frame of any
other trajectory of the scene (a revisit). Same-trajectory negatives are far parts of the map itself, so the net
must tell *where* the target is in the map, not only whether it is. Half of the other negatives are "hard" (within
``hard_neg_max``). A first version drew every query from other trajectories (never an embedded frame): the crop and
m_trg then shared 7 % of their cells and the net stayed at chance (val BCE 0.693). Loss: binary cross-entropy.
CLI: ``python -m rnr_viz.train stopper --steps N --out-dir runs/stopper``.

Encoding the map frames is ~95 % of a sample's cost, so the samples are encoded once into a cache
(``train_maps`` maps x ``queries_per_map`` queries, half precision, ``out_dir/cache_{train,val}.pt``: 2,000 maps =
8,000 samples in ~9 min on one core) and training draws minibatches from it (0.16 s per step of 16 on one core,
instead of 3.3 s when every step encoded its own frames).
"""

import json
import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from tqdm import tqdm

from rnr_viz.geometry.camera import Intrinsics
from rnr_viz.geometry.transforms import Pose2D
from rnr_viz.model.rnr_map import RNRMap, default_weights_path, load_checkpoint
from rnr_viz.model.stopper import Stopper, StopperConfig, egocentric_crop, save_stopper
from rnr_viz.training.common import plot_curves, read_jsonl, seed_everything
from rnr_viz.training.data import DEFAULT_ROOT, Trajectories, load_trajectories


@dataclass(frozen=True)
class StopperTrainConfig:
    """F_stop training run."""

    seed: int = 0
    """Seeds torch and the sampler."""
    steps: int = 3000
    """Optimiser steps over the cached samples (the network alone: ~0.1 s/step at batch 32, 1 thread)."""
    batch: int = 32
    """Samples per step."""
    train_maps: int = 1200
    """Training maps encoded once into the sample cache (``queries_per_map`` samples each)."""
    val_maps: int = 64
    """Validation maps (val split scenes), encoded once."""
    queries_per_map: int = 4
    """Queries per map, half positive (a map's encoding is the expensive part)."""
    warmup: int = 100
    """Linear learning-rate warm-up, steps (then cosine decay to 0)."""
    map_frames: int = 10
    """Frames embedded per map (the last is the agent's frame)."""
    window: int = 32
    """The map frames are drawn from this many consecutive steps."""
    in_trajectory_prob: float = 0.5
    """Probability that a query is a frame of the map's own trajectory (near the window), else of another."""
    traj_margin: int = 16
    """Own-trajectory queries come from the window extended by this many steps on either side."""
    self_exclude: int = 2
    """Own-trajectory queries are at least this many steps from the agent's frame (never its current view)."""
    neg_radius: float = 1.5
    """Negatives are farther than this from the agent, metres."""
    hard_neg_max: float = 4.0
    """Half the negatives are within this, metres."""
    lr: float = 3e-4
    """Adam learning rate."""
    gate_recall: float = 0.95
    """The saved ``gate_threshold``: the probability that keeps this fraction of the validation positives (the agent
    opens the last mile at it; a recall-calibrated gate, since a missed near-goal step costs more than a wasted
    match)."""
    val_every: int = 100
    """Validation period, steps."""
    ckpt_every: int = 100
    """Checkpoint period, steps."""
    out_dir: str = "runs/stopper"
    """Run directory (cache_{train,val}.pt, ckpt_latest.pt, stopper.pt, log.jsonl, loss_curve.png)."""
    resume: bool = True
    """Continue from ``out_dir/ckpt_latest.pt`` when it exists."""
    threads: int = 2
    """torch intra-op threads."""
    weights: str = ""
    """Frozen autoencoder checkpoint ("" = rnr_viz/weights/autoencoder.pt)."""
    data_root: str = str(DEFAULT_ROOT)
    """Cached trajectories root (``<root>/{train,val}/apt_<seed>``)."""
    max_scenes: int = 0
    """Use only the first N scenes per split (0 = all)."""
    model: StopperConfig = field(default_factory=StopperConfig)
    """Architecture."""


class StopperSampler:
    """Draws labelled (map frames, agent pose, query frames) groups from one split's cached trajectories."""

    def __init__(self, scenes: list[Trajectories], cfg: StopperTrainConfig) -> None:
        if not scenes:
            raise ValueError("StopperSampler needs at least one scene")
        self.scenes, self.cfg = scenes, cfg
        self.flat_xz = [s.pose[..., :2].reshape(-1, 2).astype(np.float64) for s in scenes]

    def draw_group(self, rng: np.random.Generator, n_pos: int, n_neg: int) -> dict | None:
        """One map (``map_frames`` frames of a trajectory window) with ``n_pos`` positive and ``n_neg`` negative
        query frames, or None when the drawn window has too few queries of a class."""
        c = self.cfg
        k = int(rng.integers(len(self.scenes)))
        sc = self.scenes[k]
        T, L = sc.pose.shape[:2]
        t = int(rng.integers(T))
        e = int(rng.integers(c.window - 1, L))
        idx = np.sort(np.append(rng.choice(np.arange(e - c.window + 1, e), c.map_frames - 1, replace=False), e))
        agent = sc.pose[t, e, :2].astype(np.float64)
        d = np.linalg.norm(self.flat_xz[k] - agent, axis=1)
        own = t * L + np.arange(max(0, e - c.window - c.traj_margin), min(L, e + c.traj_margin + 1))
        d_own = d[own]
        d_own[np.abs(own - (t * L + e)) <= c.self_exclude] = np.nan  # never the agent's current view
        d_other = d.copy()
        d_other[own] = np.nan
        pools = {"own_pos": own[d_own < c.model.radius], "own_neg": own[d_own > c.neg_radius],
                 "pos": np.flatnonzero(d_other < c.model.radius),
                 "hard": np.flatnonzero((d_other > c.neg_radius) & (d_other < c.hard_neg_max)),
                 "far": np.flatnonzero(d_other > c.neg_radius)}
        if len(pools["own_pos"]) + len(pools["pos"]) == 0 or len(pools["own_neg"]) + len(pools["far"]) == 0:
            return None

        def pick(own_pool: str, other_pool: str) -> int:
            a, b = pools[own_pool], pools[other_pool]
            use_own = len(a) > 0 and (len(b) == 0 or rng.random() < c.in_trajectory_prob)
            return int(rng.choice(a if use_own else b))

        qs = [pick("own_pos", "pos") for _ in range(n_pos)]
        for j in range(n_neg):  # of the other-trajectory negatives, half hard (when there are any)
            qs.append(pick("own_neg", "hard" if (j % 2 == 0 and len(pools["hard"])) else "far"))
        qs = np.asarray(qs, dtype=np.int64)
        origin = Pose2D(*map(float, sc.pose[t, idx[0]]))
        rel = np.stack([Pose2D(*map(float, sc.pose[t, i])).relative_to(origin).as_array() for i in idx])
        flat_rgb = sc.rgb.reshape(-1, *sc.rgb.shape[2:])
        flat_depth = sc.depth.reshape(-1, *sc.depth.shape[2:])
        return {"rgb": np.asarray(sc.rgb[t, idx]), "depth": np.asarray(sc.depth[t, idx], np.float32), "pose": rel,
                "q_rgb": np.stack([np.asarray(flat_rgb[q]) for q in qs]),
                "q_depth": np.stack([np.asarray(flat_depth[q], np.float32) for q in qs]),
                "label": np.array([1.0] * n_pos + [0.0] * n_neg, np.float32), "dist": d[qs].astype(np.float32),
                "own": np.isin(qs, own).astype(np.float32), "q_index": qs, "agent_index": t * L + e,
                "map_index": t * L + idx}

    def groups(self, n: int, rng: np.random.Generator, n_pos: int, n_neg: int) -> list[dict]:
        out: list[dict] = []
        while len(out) < n:
            g = self.draw_group(rng, n_pos, n_neg)
            if g is not None:
                out.append(g)
        return out


def encode_groups(ae: RNRMap, groups: list[dict], cells: int) -> dict[str, torch.Tensor]:
    """Frozen encoder + F_map: per query, the egocentric crop of its group's map, its m_trg, label and distance."""
    from rnr_viz.model.query import embed_query

    rgb = torch.from_numpy(np.stack([g["rgb"] for g in groups])).permute(0, 1, 4, 2, 3).float() / 255.0
    depth = torch.from_numpy(np.stack([g["depth"] for g in groups]))
    pose = torch.from_numpy(np.stack([g["pose"] for g in groups]).astype(np.float32))
    K = Intrinsics.from_hfov(*rgb.shape[-2:])
    m = ae.cfg.map
    nq = torch.tensor([len(g["label"]) for g in groups])
    with torch.no_grad():
        lat, cnt = ae.build_maps(rgb, depth, pose, K)
        c_lat, c_cnt = egocentric_crop(lat, cnt, pose[:, -1], cells, m.cell_size)
        q_rgb = torch.from_numpy(np.concatenate([g["q_rgb"] for g in groups])).permute(0, 3, 1, 2).float() / 255.0
        q_depth = torch.from_numpy(np.concatenate([g["q_depth"] for g in groups]))
        q_lat, q_cnt = embed_query(ae.encode(q_rgb, q_depth), q_depth, K, cells, m.cell_size, m.max_depth)
    return {"c_lat": c_lat.repeat_interleave(nq, 0), "c_cnt": c_cnt.repeat_interleave(nq, 0),
            "q_lat": q_lat, "q_cnt": q_cnt,
            "y": torch.from_numpy(np.concatenate([g["label"] for g in groups])),
            "dist": torch.from_numpy(np.concatenate([g["dist"] for g in groups])),
            "own": torch.from_numpy(np.concatenate([g["own"] for g in groups]))}


def build_cache(ae: RNRMap, sampler: StopperSampler, n_maps: int, rng: np.random.Generator, cfg: StopperTrainConfig,
                path: Path | None = None, desc: str = "cache") -> dict[str, torch.Tensor]:
    """``n_maps`` encoded groups (``queries_per_map`` queries each, half positive), concatenated; half precision
    latents. Loaded from ``path`` when it exists with the same settings, else built and saved there."""
    key = {"n_maps": n_maps, "queries_per_map": cfg.queries_per_map, "map_frames": cfg.map_frames,
           "window": cfg.window, "seed": cfg.seed, "in_trajectory_prob": cfg.in_trajectory_prob,
           "traj_margin": cfg.traj_margin, "self_exclude": cfg.self_exclude, "cells": cfg.model.cells, "radius": cfg.model.radius,
           "neg_radius": cfg.neg_radius, "hard_neg_max": cfg.hard_neg_max}
    if path is not None and path.is_file():
        saved = torch.load(path, map_location="cpu", weights_only=False)
        if saved.get("key") == key:
            return saved["data"]
    n_pos = cfg.queries_per_map // 2
    parts: list[dict[str, torch.Tensor]] = []
    chunk = 8
    with tqdm(total=n_maps, desc=desc) as bar:
        for i in range(0, n_maps, chunk):
            k = min(chunk, n_maps - i)
            enc = encode_groups(ae, sampler.groups(k, rng, n_pos, cfg.queries_per_map - n_pos), cfg.model.cells)
            parts.append({n: (v.half() if n.endswith("lat") else v) for n, v in enc.items()})
            bar.update(k)
    data = {n: torch.cat([p[n] for p in parts]) for n in parts[0]}
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        torch.save({"key": key, "data": data}, path.with_suffix(".tmp"))
        path.with_suffix(".tmp").replace(path)
    return data


def _take(data: dict[str, torch.Tensor], idx: torch.Tensor) -> tuple[torch.Tensor, ...]:
    """(crop_lat, crop_cnt, q_lat, q_cnt, corr or None, y) of the samples ``idx``."""
    corr = data["corr"][idx] if "corr" in data else None
    return (data["c_lat"][idx].float(), data["c_cnt"][idx].float(), data["q_lat"][idx].float(),
            data["q_cnt"][idx].float(), corr, data["y"][idx])


def add_correlation(model: Stopper, data: dict[str, torch.Tensor], chunk: int = 256) -> dict[str, torch.Tensor]:
    """The model's parameter-free pose correlation for every cached sample, computed once (``data["corr"]``)."""
    if not model.n_corr or "corr" in data:
        return data
    n = len(data["y"])
    parts = []
    for i in tqdm(range(0, n, chunk), desc="pose correlation", leave=False):
        c_lat, c_cnt, q_lat, q_cnt, _, _ = _take(data, torch.arange(i, min(i + chunk, n)))
        parts.append(model.correlation(c_lat, c_cnt, q_lat, q_cnt))
    return {**data, "corr": torch.cat(parts)}


def _scenes(root: Path, split: str, limit: int) -> list[Trajectories]:
    folders = sorted(p for p in (root / split).glob("apt_*") if (p / "meta.json").exists())
    if limit:
        folders = folders[:limit]
    if not folders:
        raise FileNotFoundError(f"no cached trajectories under {root / split} (run python -m rnr_viz.training.data)")
    return [load_trajectories(f) for f in folders]


def load_autoencoder(path: str) -> RNRMap:
    p = Path(path) if path else default_weights_path()
    return load_checkpoint(p)  # raises FileNotFoundError naming the path


def roc_auc(score: torch.Tensor, y: torch.Tensor) -> float:
    """Area under the ROC curve: the probability that a random positive scores above a random negative (ties 1/2)."""
    pos, neg = score[y], score[~y]
    if len(pos) == 0 or len(neg) == 0:
        return float("nan")
    gt = (pos[:, None] > neg[None, :]).float().mean()
    eq = (pos[:, None] == neg[None, :]).float().mean()
    return float(gt + 0.5 * eq)


@torch.no_grad()
def predict(model: Stopper, data: dict[str, torch.Tensor], batch: int = 64) -> torch.Tensor:
    """Logits for every cached sample (eval mode)."""
    was = model.training
    model.eval()
    out = torch.cat([model(*_take(data, torch.arange(i, min(i + batch, len(data["y"]))))[:5])
                     for i in range(0, len(data["y"]), batch)])
    model.train(was)
    return out


def gate_threshold(prob: torch.Tensor, y: torch.Tensor, recall: float) -> float:
    """The largest probability threshold that keeps at least ``recall`` of the positives."""
    pos = prob[y > 0.5]
    if len(pos) == 0:
        return 0.5
    k = max(1, int(math.ceil(recall * len(pos))))
    return float(pos.sort(descending=True).values[k - 1])


@torch.no_grad()
def validate(model: Stopper, val: dict[str, torch.Tensor], batch: int = 64) -> dict[str, float]:
    """BCE, AUC, accuracy, precision and recall at 0.5 on the cached validation samples; accuracy separately for
    own-trajectory and other-trajectory queries."""
    logits = predict(model, val, batch)
    y = val["y"] > 0.5
    pred = logits > 0
    tp, fp, fn = int((pred & y).sum()), int((pred & ~y).sum()), int((~pred & y).sum())
    out = {"val_bce": float(F.binary_cross_entropy_with_logits(logits, y.float())), "val_auc": roc_auc(logits, y),
           "val_acc": float((pred == y).float().mean()), "val_precision": tp / max(1, tp + fp),
           "val_recall": tp / max(1, tp + fn)}
    if "own" in val:
        for name, m in (("own", val["own"] > 0.5), ("other", val["own"] < 0.5)):
            if m.any():
                out[f"val_acc_{name}"] = float((pred[m] == y[m]).float().mean())
    return out


def train(cfg: StopperTrainConfig, ae: RNRMap | None = None, train_sampler: StopperSampler | None = None,
          val_sampler: StopperSampler | None = None) -> dict[str, float]:
    """Run (or resume) training; returns the last metrics. Writes ``out_dir/stopper.pt`` at every checkpoint."""
    torch.set_num_threads(cfg.threads)
    out = Path(cfg.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rng = seed_everything(cfg.seed)
    ae = (ae or load_autoencoder(cfg.weights)).eval()
    enc_fp = ae.encoder_fingerprint()  # recorded: F_stop only works on this encoder's latents
    root = Path(cfg.data_root)
    train_sampler = train_sampler or StopperSampler(_scenes(root, "train", cfg.max_scenes), cfg)
    val_sampler = val_sampler or StopperSampler(_scenes(root, "val", cfg.max_scenes), cfg)
    data = build_cache(ae, train_sampler, cfg.train_maps, np.random.default_rng(cfg.seed), cfg,
                       out / "cache_train.pt", "encode train maps")
    val = build_cache(ae, val_sampler, cfg.val_maps, np.random.default_rng(cfg.seed + 1_000_003), cfg,
                      out / "cache_val.pt", "encode val maps") if cfg.val_every else None
    model = Stopper(cfg.model)
    data = add_correlation(model, data)
    val = add_correlation(model, val) if val is not None else None
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    sched = torch.optim.lr_scheduler.LambdaLR(opt, lambda i: min(1.0, (i + 1) / max(1, cfg.warmup)) * 0.5 * (
        1 + math.cos(math.pi * min(1.0, i / max(1, cfg.steps)))))
    ckpt = out / "ckpt_latest.pt"
    step = 0
    if cfg.resume and ckpt.is_file():
        p = torch.load(ckpt, map_location="cpu", weights_only=True)
        model.load_state_dict(p["model"])
        opt.load_state_dict(p["optimizer"])
        sched.load_state_dict(p["scheduler"])
        rng.bit_generator.state = json.loads(p["np_rng"])
        step = int(p["step"])
    (out / "config.json").write_text(json.dumps(asdict(cfg), indent=2))
    metrics: dict[str, float] = {}
    t0, s0 = time.perf_counter(), step
    with open(out / "log.jsonl", "a") as log, tqdm(total=cfg.steps, initial=step, desc="stopper") as bar:
        while step < cfg.steps:
            idx = torch.from_numpy(rng.choice(len(data["y"]), cfg.batch, replace=False))
            c_lat, c_cnt, q_lat, q_cnt, corr, y = _take(data, idx)
            logit = model(c_lat, c_cnt, q_lat, q_cnt, corr)
            loss = F.binary_cross_entropy_with_logits(logit, y)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            sched.step()
            step += 1
            bar.update(1)
            acc = float(((logit > 0) == (y > 0.5)).float().mean())
            sec = (time.perf_counter() - t0) / (step - s0)
            metrics = {"loss": float(loss.detach()), "acc": acc}
            log.write(json.dumps({"step": step, **metrics, "s_per_step": sec, "time": time.time()}) + "\n")
            bar.set_postfix(loss=f"{float(loss.detach()):.3f}", s_step=f"{sec:.2f}")
            if val is not None and (step % cfg.val_every == 0 or step == cfg.steps):
                metrics = {**metrics, **validate(model, val)}
                log.write(json.dumps({"step": step, **metrics}) + "\n")
                bar.write(f"step {step}: " + ", ".join(f"{k} {v:.3f}" for k, v in metrics.items()))
            if step % cfg.ckpt_every == 0 or step == cfg.steps:
                log.flush()
                torch.save({"model": model.state_dict(), "optimizer": opt.state_dict(),
                            "scheduler": sched.state_dict(), "step": step,
                            "np_rng": json.dumps(rng.bit_generator.state)}, ckpt.with_suffix(".tmp"))
                ckpt.with_suffix(".tmp").replace(ckpt)
                save_stopper(model, out / "stopper.pt", {"step": step, "train_config": asdict(cfg),
                                                       "encoder_fingerprint": enc_fp, **metrics})
                plot_curves(read_jsonl(out / "log.jsonl"), ["loss", "acc", "val_bce", "val_acc", "val_auc"],
                            out / "loss_curve.png")
    if val is not None:  # the final weights with their validation metrics and the calibrated gate
        metrics = {**metrics, **validate(model, val)}
        prob = torch.sigmoid(predict(model, val))
        thr = gate_threshold(prob, val["y"], cfg.gate_recall)
        passing = float((prob[val["y"] < 0.5] >= thr).float().mean())
        metrics = {**metrics, "gate_threshold": thr, "gate_recall": cfg.gate_recall, "gate_negatives_passing": passing}
        save_stopper(model, out / "stopper.pt", {"step": step, "train_config": asdict(cfg),
                                               "encoder_fingerprint": enc_fp, **metrics})
        print("final: " + ", ".join(f"{k} {v:.3f}" for k, v in metrics.items()))
    return metrics


def main(argv: list[str] | None = None) -> dict[str, float]:
    """CLI: ``python -m rnr_viz.train stopper [--steps N ...]`` (every config field is a flag)."""
    import tyro

    cfg = tyro.cli(StopperTrainConfig, args=argv, prog="python -m rnr_viz.train stopper")
    return train(cfg)
