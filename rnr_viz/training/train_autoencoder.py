"""Training of the RNR-Map autoencoder (theta_enc + F_dec; paper Sec. 3 eq. recon, supp. B).

Each step: B sequences of N frames are encoded and fused into one map per sequence (F_map); random rays of the same
(embedded) frames are rendered from that map and compared with the observations (L1 RGB + weighted L1 depth).
Checkpoints hold model, optimiser, step and every RNG state, so a resumed run continues exactly.
"""

import json
import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np
import torch
from tqdm import tqdm

from rnr_viz.geometry.camera import Intrinsics, camera_rays_torch
from rnr_viz.geometry.transforms import pose2d_to_cam_torch
from rnr_viz.model.configs import RNRMapConfig
from rnr_viz.model.rnr_map import RNRMap, save_checkpoint
from rnr_viz.training.common import (Batch, BatchSource, SyntheticBatchSource, plot_curves, read_jsonl,
                                     seed_everything)
from rnr_viz.training.losses import psnr, reconstruction_loss


@dataclass(frozen=True)
class AutoencoderTrainConfig:
    """Autoencoder training run."""

    seed: int = 0
    """Seeds torch, the batch sampler and the ray sampler."""
    steps: int = 6000
    """Optimiser steps (~0.55 s each at the defaults on 2 idle cores, data excluded)."""
    batch_sequences: int = 2
    """Sequences (maps) per step B."""
    frames: int = 10
    """Frames per sequence N (all embedded, all queried)."""
    image_hw: tuple[int, int] = (128, 128)
    """Training image size (H, W)."""
    rays_per_sequence: int = 2048
    """Rays rendered per sequence per step (drawn uniformly over its N frames and their pixels)."""
    lr: float = 1e-3
    """Peak learning rate."""
    lr_final_fraction: float = 0.05
    """Cosine decay from ``lr`` to ``lr * lr_final_fraction`` over ``steps`` (after ``warmup_steps`` linear warm-up)."""
    warmup_steps: int = 100
    """Linear warm-up, steps."""
    optimizer: Literal["adam", "rmsprop"] = "adam"
    """Optimiser."""
    w_rgb: float = 1.0
    """Weight of the RGB L1 term."""
    w_depth: float = 0.2
    """Weight of the depth L1 term (metres)."""
    val_every: int = 250
    """Validation period, steps (0 = never)."""
    val_sequences: int = 8
    """Held-out sequences in the fixed validation set."""
    val_rays: int = 4096
    """Rays per validation sequence (fixed pixels)."""
    ckpt_every: int = 250
    """Checkpoint period, steps."""
    log_every: int = 10
    """Training-log period, steps."""
    out_dir: str = "runs/autoencoder"
    """Run directory (checkpoints, log.jsonl, loss_curve.png, autoencoder.pt)."""
    resume: bool = True
    """Continue from ``out_dir/ckpt_latest.pt`` when it exists."""
    threads: int = 2
    """torch intra-op threads."""
    source: Literal["synthetic", "scenes"] = "synthetic"
    """Batch source: random box rooms, or the simulator's train/val scenes (``rnr_viz.training.data``)."""
    model: RNRMapConfig = field(default_factory=RNRMapConfig)
    """Architecture."""
    init_from: str = ""
    """Start from this model checkpoint (``autoencoder.pt``): its encoder always (same encoder config required), its
    decoder tensors where their shapes match the new decoder (a wider decoder starts from scratch)."""
    freeze_encoder: bool = False
    """Train the decoder only (the encoder is not updated; F_loc / F_stop trained on it stay valid)."""


def make_sources(cfg: AutoencoderTrainConfig) -> tuple[BatchSource, BatchSource]:
    """(train, val) batch sources for ``cfg.source``."""
    if cfg.source == "synthetic":
        return SyntheticBatchSource(cfg.image_hw, cfg.frames), SyntheticBatchSource(cfg.image_hw, cfg.frames)
    from rnr_viz.training import data  # written by the data-pipeline task

    return data.make_sources(cfg)


def sample_rays(batch: Batch, b: int, n: int, K: Intrinsics, g: torch.Generator) -> tuple[torch.Tensor, ...]:
    """``n`` random rays of sequence ``b``: map-frame origins, dirs (camera z = 1), GT rgb (n,3) and depth (n,)."""
    N, _, H, W = batch.rgb.shape[1:]
    f = torch.randint(0, N, (n,), generator=g)
    pix = torch.randint(0, H * W, (n,), generator=g)
    T = pose2d_to_cam_torch(batch.pose[b])  # (N, 4, 4)
    rays = camera_rays_torch(K).reshape(-1, 3)[pix]
    dirs = torch.einsum("nij,nj->ni", T[f, :3, :3], rays)
    origins = T[f, :3, 3]
    gt_rgb = batch.rgb[b].permute(0, 2, 3, 1).reshape(N, H * W, 3)[f, pix]
    gt_depth = batch.depth[b].reshape(N, H * W)[f, pix]
    return origins, dirs, gt_rgb, gt_depth


def batch_loss(model: RNRMap, batch: Batch, cfg: AutoencoderTrainConfig, g: torch.Generator,
               jitter: bool = True) -> tuple[torch.Tensor, dict[str, float], list]:
    """Encode + fuse every sequence, render random rays of its frames, return the loss, its parts and the renders."""
    K = Intrinsics.from_hfov(*batch.rgb.shape[-2:])
    lat, cnt = model.build_maps(batch.rgb, batch.depth, batch.pose, K)
    total, parts, renders = 0.0, [], []
    n = cfg.rays_per_sequence if jitter else cfg.val_rays
    for b in range(batch.rgb.shape[0]):
        o, d, gt_rgb, gt_depth = sample_rays(batch, b, n, K, g)
        out = model.renderer.render_rays(lat[b], cnt[b], o, d, generator=g if jitter else None)
        loss, p = reconstruction_loss(out.rgb, out.depth, gt_rgb, gt_depth, cfg.w_rgb, cfg.w_depth)
        total = total + loss / batch.rgb.shape[0]
        parts.append(p)
        renders.append((out, gt_rgb, gt_depth))
    mean = {k: float(np.mean([p[k] for p in parts])) for k in parts[0]}
    return total, mean, renders


@torch.no_grad()
def validate(model: RNRMap, val_batches: list[Batch], cfg: AutoencoderTrainConfig) -> dict[str, float]:
    """PSNR and depth MAE (valid GT pixels, metres) on fixed rays of the embedded validation frames."""
    model.eval()
    g = torch.Generator().manual_seed(cfg.seed + 12345)
    ps, maes = [], []
    for vb in val_batches:
        _, _, renders = batch_loss(model, vb, cfg, g, jitter=False)
        for out, gt_rgb, gt_depth in renders:
            ps.append(psnr(out.rgb, gt_rgb))
            valid = gt_depth > 0
            maes.append(float((out.depth - gt_depth).abs()[valid].mean()) if valid.any() else 0.0)
    model.train()
    return {"val_psnr": float(np.mean(ps)), "val_depth_mae": float(np.mean(maes))}


def learning_rate(cfg: AutoencoderTrainConfig, step: int) -> float:
    """Warm-up then cosine decay; a pure function of the step, so resumed runs follow the same schedule."""
    if step < cfg.warmup_steps:
        return cfg.lr * (step + 1) / cfg.warmup_steps
    t = min(1.0, (step - cfg.warmup_steps) / max(1, cfg.steps - cfg.warmup_steps))
    return cfg.lr * (cfg.lr_final_fraction + (1 - cfg.lr_final_fraction) * 0.5 * (1 + math.cos(math.pi * t)))


def trainable_parameters(model: RNRMap, cfg: AutoencoderTrainConfig) -> list[torch.nn.Parameter]:
    """The decoder's parameters when ``freeze_encoder``, else all (frozen ones get ``requires_grad=False``)."""
    if cfg.freeze_encoder:
        model.encoder.requires_grad_(False)
        return list(model.renderer.parameters())
    return list(model.parameters())


def make_optimizer(model: RNRMap, cfg: AutoencoderTrainConfig) -> torch.optim.Optimizer:
    params = trainable_parameters(model, cfg)
    if cfg.optimizer == "adam":
        return torch.optim.Adam(params, lr=cfg.lr)
    return torch.optim.RMSprop(params, lr=cfg.lr)


def initialise_from(model: RNRMap, path: str) -> dict[str, list[str]]:
    """Copy a checkpoint's encoder (must match) and its shape-matching decoder tensors into ``model``.

    Returns the names of the decoder tensors that were copied and of those left at their initialisation."""
    from rnr_viz.model.rnr_map import read_checkpoint

    payload = read_checkpoint(path)
    src_cfg = RNRMapConfig.from_dict(payload["config"])
    if src_cfg.encoder != model.cfg.encoder or src_cfg.map != model.cfg.map:
        raise ValueError(f"{path}: its encoder / map config differs from the model's; cannot initialise from it")
    state = payload["state_dict"]
    own = model.state_dict()
    copied, fresh = [], []
    for k, v in own.items():
        if k in state and state[k].shape == v.shape:
            own[k] = state[k]
            if k.startswith("renderer."):
                copied.append(k)
        elif k.startswith("encoder."):
            raise ValueError(f"{path}: encoder tensor {k} is missing or has another shape")
        else:
            fresh.append(k)
    model.load_state_dict(own)
    return {"copied_decoder": copied, "fresh": fresh}


def save_state(path: Path, model: RNRMap, opt: torch.optim.Optimizer, step: int, rng: np.random.Generator,
               g: torch.Generator, cfg: AutoencoderTrainConfig) -> None:
    payload = {"model": model.state_dict(), "optimizer": opt.state_dict(), "step": step,
               "np_rng": json.dumps(rng.bit_generator.state), "torch_gen": g.get_state(),
               "torch_rng": torch.get_rng_state(), "config": json.dumps(asdict(cfg))}
    tmp = path.with_suffix(".tmp")
    torch.save(payload, tmp)
    tmp.replace(path)


def load_state(path: Path, model: RNRMap, opt: torch.optim.Optimizer, rng: np.random.Generator,
               g: torch.Generator, cfg: AutoencoderTrainConfig) -> int:
    """Restore a training checkpoint in place; returns its step. ValueError when the architecture differs."""
    try:
        p = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # noqa: BLE001
        raise ValueError(f"corrupt training checkpoint {path}: {e}") from e
    if json.loads(p["config"])["model"] != asdict(cfg)["model"]:
        raise ValueError(f"{path} was trained with another architecture; use another out_dir or --no-resume")
    model.load_state_dict(p["model"])
    opt.load_state_dict(p["optimizer"])
    rng.bit_generator.state = json.loads(p["np_rng"])
    g.set_state(p["torch_gen"])
    torch.set_rng_state(p["torch_rng"])
    return int(p["step"])


def validation_batches(cfg: AutoencoderTrainConfig, val_src: BatchSource) -> list[Batch]:
    """The run's fixed validation set: ``cfg.val_sequences`` single-sequence batches drawn with a seed of their own."""
    val_rng = np.random.default_rng(cfg.seed + 1_000_003)
    return [val_src.sample(1, val_rng) for _ in range(cfg.val_sequences)]


def train(cfg: AutoencoderTrainConfig, sources: tuple[BatchSource, BatchSource] | None = None) -> dict[str, float]:
    """Run (or resume) training; returns the last validation metrics (or training metrics when never validated)."""
    torch.set_num_threads(cfg.threads)
    out = Path(cfg.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rng = seed_everything(cfg.seed)
    g = torch.Generator().manual_seed(cfg.seed)
    model = RNRMap(cfg.model)
    if cfg.init_from:
        init = initialise_from(model, cfg.init_from)
        tqdm.write(f"initialised from {cfg.init_from}: {len(init['copied_decoder'])} decoder tensors copied, "
                   f"{len(init['fresh'])} fresh")
    opt = make_optimizer(model, cfg)
    train_src, val_src = sources or make_sources(cfg)
    val_batches = validation_batches(cfg, val_src) if cfg.val_every else []
    ckpt = out / "ckpt_latest.pt"
    step = load_state(ckpt, model, opt, rng, g, cfg) if cfg.resume and ckpt.is_file() else 0
    log_path = out / "log.jsonl"
    (out / "config.json").write_text(json.dumps(asdict(cfg), indent=2))
    metrics: dict[str, float] = {}
    t0, s0 = time.perf_counter(), step
    model.train()
    with open(log_path, "a") as log, tqdm(total=cfg.steps, initial=step, desc="autoencoder") as bar:
        while step < cfg.steps:
            batch = train_src.sample(cfg.batch_sequences, rng)
            for group in opt.param_groups:
                group["lr"] = learning_rate(cfg, step)
            loss, parts, _ = batch_loss(model, batch, cfg, g)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            step += 1
            bar.update(1)
            bar.set_postfix(loss=f"{parts['loss']:.4f}")
            metrics = parts
            if step % cfg.log_every == 0 or step == cfg.steps:
                rate = (step - s0) / (time.perf_counter() - t0)
                log.write(json.dumps({"step": step, **parts, "lr": learning_rate(cfg, step - 1), "steps_per_s": rate,
                                     "time": time.time()}) + "\n")
            if cfg.val_every and (step % cfg.val_every == 0 or step == cfg.steps):
                metrics = validate(model, val_batches, cfg)
                log.write(json.dumps({"step": step, **metrics}) + "\n")
                bar.write(f"step {step}: " + ", ".join(f"{k} {v:.3f}" for k, v in metrics.items()))
            if step % cfg.ckpt_every == 0 or step == cfg.steps:
                log.flush()
                save_state(ckpt, model, opt, step, rng, g, cfg)
                save_checkpoint(model, out / "autoencoder.pt", {"step": step, "train_config": asdict(cfg), **metrics})
                plot_curves(read_jsonl(log_path), ["loss", "rgb_l1", "depth_l1", "val_psnr", "val_depth_mae"],
                            out / "loss_curve.png")
    return metrics


def main(argv: list[str] | None = None) -> dict[str, float]:
    """CLI: ``python -m rnr_viz.train autoencoder [--steps N ...]`` (every config field is a flag)."""
    import tyro

    cfg = tyro.cli(AutoencoderTrainConfig, args=argv, prog="python -m rnr_viz.train autoencoder")
    return train(cfg)
