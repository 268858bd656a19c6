"""Training of the stopper F_stop (RNR-Map supp. "Stopper F_stop" / "Training": trained on the random navigation
trajectories with the encoder frozen).

A sample: in one scene, ``map_frames`` frames of a trajectory window (the last one is the agent's current frame) are
embedded into a map anchored at the window's first frame (F_map); the egocentric crop around the agent's pose is the
map input; the target is m_trg of one query frame of the same scene (any trajectory; never one of the embedded
frames). Label 1 when the query camera is within ``radius`` (1 m, the success radius) of the agent, 0 when it is
farther than ``neg_radius``; positives and negatives are balanced (half of the negatives "hard", within
``hard_neg_max``). Loss: binary cross-entropy. CLI: ``python -m rnr_viz.train stopper --steps N --out-dir runs/stopper``.
"""

import json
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
    steps: int = 600
    """Optimiser steps (4.6 s/step measured with 1 thread on a loaded machine; see NAVIGATION.md)."""
    batch: int = 16
    """Samples per step."""
    map_frames: int = 8
    """Frames embedded per map (the last is the agent's frame)."""
    window: int = 24
    """The map frames are drawn from this many consecutive steps."""
    neg_radius: float = 1.5
    """Negatives are farther than this from the agent, metres."""
    hard_neg_max: float = 4.0
    """Half the negatives are within this, metres."""
    lr: float = 3e-4
    """Adam learning rate."""
    val_every: int = 100
    """Validation period, steps."""
    val_samples: int = 128
    """Fixed validation samples (val split scenes)."""
    ckpt_every: int = 100
    """Checkpoint period, steps."""
    out_dir: str = "runs/stopper"
    """Run directory (ckpt_latest.pt, stopper.pt, log.jsonl, loss_curve.png)."""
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
    """Draws labelled (map frames, agent pose, query frame) samples from one split's cached trajectories."""

    def __init__(self, scenes: list[Trajectories], cfg: StopperTrainConfig) -> None:
        if not scenes:
            raise ValueError("StopperSampler needs at least one scene")
        self.scenes, self.cfg = scenes, cfg
        self.flat_xz = [s.pose[..., :2].reshape(-1, 2).astype(np.float64) for s in scenes]

    def draw(self, rng: np.random.Generator, positive: bool) -> dict | None:
        """One sample, or None when the drawn window has no query of the wanted class."""
        c = self.cfg
        k = int(rng.integers(len(self.scenes)))
        sc = self.scenes[k]
        T, L = sc.pose.shape[:2]
        t = int(rng.integers(T))
        e = int(rng.integers(c.window - 1, L))
        idx = np.sort(np.append(rng.choice(np.arange(e - c.window + 1, e), c.map_frames - 1, replace=False), e))
        agent = sc.pose[t, e, :2].astype(np.float64)
        d = np.linalg.norm(self.flat_xz[k] - agent, axis=1)
        d[t * L + np.arange(max(0, e - c.window), min(L, e + c.window))] = np.nan  # no (near-)embedded frames
        if positive:
            ok = d < c.model.radius
        elif rng.random() < 0.5:
            ok = (d > c.neg_radius) & (d < c.hard_neg_max)
        else:
            ok = d > c.neg_radius
        cand = np.flatnonzero(ok)
        if len(cand) == 0:
            return None
        q = int(rng.choice(cand))
        origin = Pose2D(*map(float, sc.pose[t, idx[0]]))
        rel = np.stack([Pose2D(*map(float, sc.pose[t, i])).relative_to(origin).as_array() for i in idx])
        return {"rgb": np.asarray(sc.rgb[t, idx]), "depth": np.asarray(sc.depth[t, idx], np.float32), "pose": rel,
                "q_rgb": np.asarray(sc.rgb.reshape(-1, *sc.rgb.shape[2:])[q]),
                "q_depth": np.asarray(sc.depth.reshape(-1, *sc.depth.shape[2:])[q], np.float32),
                "label": float(positive)}

    def batch(self, n: int, rng: np.random.Generator) -> list[dict]:
        out: list[dict] = []
        while len(out) < n:
            s = self.draw(rng, positive=len(out) % 2 == 0)
            if s is not None:
                out.append(s)
        return out


def encode_batch(ae: RNRMap, samples: list[dict], cells: int) -> tuple[torch.Tensor, ...]:
    """Frozen encoder + F_map: egocentric crops, target maps and labels of a list of samples."""
    from rnr_viz.model.query import embed_query

    rgb = torch.from_numpy(np.stack([s["rgb"] for s in samples])).permute(0, 1, 4, 2, 3).float() / 255.0
    depth = torch.from_numpy(np.stack([s["depth"] for s in samples]))
    pose = torch.from_numpy(np.stack([s["pose"] for s in samples]).astype(np.float32))
    K = Intrinsics.from_hfov(*rgb.shape[-2:])
    m = ae.cfg.map
    with torch.no_grad():
        lat, cnt = ae.build_maps(rgb, depth, pose, K)
        c_lat, c_cnt = egocentric_crop(lat, cnt, pose[:, -1], cells, m.cell_size)
        q_rgb = torch.from_numpy(np.stack([s["q_rgb"] for s in samples])).permute(0, 3, 1, 2).float() / 255.0
        q_depth = torch.from_numpy(np.stack([s["q_depth"] for s in samples]))
        q_lat, q_cnt = embed_query(ae.encode(q_rgb, q_depth), q_depth, K, cells, m.cell_size, m.max_depth)
    y = torch.tensor([s["label"] for s in samples])
    return c_lat, c_cnt, q_lat, q_cnt, y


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


@torch.no_grad()
def validate(model: Stopper, val: list[tuple[torch.Tensor, ...]]) -> dict[str, float]:
    """BCE, accuracy, precision and recall at 0.5 on the fixed validation batches."""
    model.eval()
    losses, tp, fp, fn, correct, n = [], 0, 0, 0, 0, 0
    for c_lat, c_cnt, q_lat, q_cnt, y in val:
        logit = model(c_lat, c_cnt, q_lat, q_cnt)
        losses.append(float(F.binary_cross_entropy_with_logits(logit, y)))
        pred = logit > 0
        tp += int((pred & (y > 0.5)).sum())
        fp += int((pred & (y < 0.5)).sum())
        fn += int((~pred & (y > 0.5)).sum())
        correct += int((pred == (y > 0.5)).sum())
        n += len(y)
    model.train()
    return {"val_bce": float(np.mean(losses)), "val_acc": correct / n, "val_precision": tp / max(1, tp + fp),
            "val_recall": tp / max(1, tp + fn)}


def train(cfg: StopperTrainConfig, ae: RNRMap | None = None, train_sampler: StopperSampler | None = None,
          val_sampler: StopperSampler | None = None) -> dict[str, float]:
    """Run (or resume) training; returns the last metrics. Writes ``out_dir/stopper.pt`` at every checkpoint."""
    torch.set_num_threads(cfg.threads)
    out = Path(cfg.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rng = seed_everything(cfg.seed)
    ae = (ae or load_autoencoder(cfg.weights)).eval()
    root = Path(cfg.data_root)
    train_sampler = train_sampler or StopperSampler(_scenes(root, "train", cfg.max_scenes), cfg)
    val_sampler = val_sampler or StopperSampler(_scenes(root, "val", cfg.max_scenes), cfg)
    val_rng = np.random.default_rng(cfg.seed + 1_000_003)
    val = [encode_batch(ae, val_sampler.batch(min(cfg.batch, cfg.val_samples), val_rng), cfg.model.cells)
           for _ in range(max(1, cfg.val_samples // cfg.batch))] if cfg.val_every else []
    model = Stopper(cfg.model)
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    ckpt = out / "ckpt_latest.pt"
    step = 0
    if cfg.resume and ckpt.is_file():
        p = torch.load(ckpt, map_location="cpu", weights_only=True)
        model.load_state_dict(p["model"])
        opt.load_state_dict(p["optimizer"])
        rng.bit_generator.state = json.loads(p["np_rng"])
        step = int(p["step"])
    (out / "config.json").write_text(json.dumps(asdict(cfg), indent=2))
    metrics: dict[str, float] = {}
    t0, s0 = time.perf_counter(), step
    with open(out / "log.jsonl", "a") as log, tqdm(total=cfg.steps, initial=step, desc="stopper") as bar:
        while step < cfg.steps:
            c_lat, c_cnt, q_lat, q_cnt, y = encode_batch(ae, train_sampler.batch(cfg.batch, rng), cfg.model.cells)
            logit = model(c_lat, c_cnt, q_lat, q_cnt)
            loss = F.binary_cross_entropy_with_logits(logit, y)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            step += 1
            bar.update(1)
            acc = float(((logit > 0) == (y > 0.5)).float().mean())
            sec = (time.perf_counter() - t0) / (step - s0)
            metrics = {"loss": float(loss), "acc": acc}
            log.write(json.dumps({"step": step, **metrics, "s_per_step": sec, "time": time.time()}) + "\n")
            bar.set_postfix(loss=f"{float(loss):.3f}", s_step=f"{sec:.2f}")
            if cfg.val_every and (step % cfg.val_every == 0 or step == cfg.steps):
                metrics = {**metrics, **validate(model, val)}
                log.write(json.dumps({"step": step, **metrics}) + "\n")
                bar.write(f"step {step}: " + ", ".join(f"{k} {v:.3f}" for k, v in metrics.items()))
            if step % cfg.ckpt_every == 0 or step == cfg.steps:
                log.flush()
                torch.save({"model": model.state_dict(), "optimizer": opt.state_dict(), "step": step,
                            "np_rng": json.dumps(rng.bit_generator.state)}, ckpt.with_suffix(".tmp"))
                ckpt.with_suffix(".tmp").replace(ckpt)
                save_stopper(model, out / "stopper.pt", {"step": step, "train_config": asdict(cfg), **metrics})
                plot_curves(read_jsonl(out / "log.jsonl"), ["loss", "acc", "val_bce", "val_acc"],
                            out / "loss_curve.png")
    return metrics


def main(argv: list[str] | None = None) -> dict[str, float]:
    """CLI: ``python -m rnr_viz.train stopper [--steps N ...]`` (every config field is a flag)."""
    import tyro

    cfg = tyro.cli(StopperTrainConfig, args=argv, prog="python -m rnr_viz.train stopper")
    return train(cfg)
