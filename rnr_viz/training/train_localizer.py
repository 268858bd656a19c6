"""Training of the image-based localization network F_loc (paper Sec. 4.1 eq. loc, supp. C), variants ``loc``/``nav``.

Each step draws ``maps_per_step`` maps (10-20 frames of a cached train trajectory, embedded with the frozen shipped
encoder) with ``queries_per_map`` queries each (:mod:`rnr_viz.training.loc_data`), runs F_loc and minimises
``KL(E_gt || E) + w_heading * CE(heading bin)``. Validation: a fixed set of val-split pairs, recall of the argmax cell
within 0.5 m / 1 m of the target and heading accuracy (20 deg). Checkpoints hold model, optimiser, step and every RNG
state, so a resumed run continues exactly. Output: ``<out_dir>/localizer.pt`` (:func:`save_localizer`).

CLI: ``python -m rnr_viz.train localizer --variant loc|nav [--steps N --out-dir runs/localizer_loc ...]``.
"""

import json
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Literal

import numpy as np
import torch
from tqdm import tqdm

from rnr_viz.model.localizer import (Localizer, LocalizerConfig, decode, load_localizer, localization_loss,
                                     save_localizer)
from rnr_viz.model.rnr_map import RNRMap, default_weights_path, load_checkpoint
from rnr_viz.training.common import plot_curves, read_jsonl, seed_everything
from rnr_viz.training.episode_maps import FILE_NAME as EP_FILE
from rnr_viz.training.episode_maps import EpisodeMapSampler, EpisodeSampleConfig, MixedSampler, load_episode_maps
from rnr_viz.training.loc_data import LocBatch, LocDataConfig, LocSampler, concat_batches, yaw_error


@dataclass(frozen=True)
class LocalizerTrainConfig:
    """F_loc training run."""

    variant: Literal["loc", "nav"] = "loc"
    """Query rule of the training pairs (loc_data)."""
    seed: int = 0
    """Seeds torch and the pair sampler."""
    steps: int = 600
    """Optimiser steps (measured 3.4-6 s each at the defaults, data included, on the 2 cores shared with another
    training run; ~2-3 s expected on idle cores, i.e. 20-30 min)."""
    maps_per_step: int = 2
    """Maps per step."""
    queries_per_map: int = 6
    """Queries per map (pairs per step = maps_per_step * queries_per_map)."""
    lr: float = 1e-3
    """Adam learning rate."""
    w_heading: float = 1.0
    """Weight of the heading cross-entropy."""
    sigma: float = 1.0
    """Ground-truth heatmap sigma, cells."""
    val_every: int = 100
    """Validation period, steps (0 = never)."""
    val_maps: int = 24
    """Maps in the fixed validation set (val split)."""
    ckpt_every: int = 100
    """Checkpoint period, steps."""
    log_every: int = 10
    """Training-log period, steps."""
    out_dir: str = "runs/localizer_loc"
    """Run directory (ckpt_latest.pt, log.jsonl, loss_curve.png, config.json, localizer.pt)."""
    resume: bool = True
    """Continue from ``out_dir/ckpt_latest.pt`` when it exists."""
    threads: int = 2
    """torch intra-op threads."""
    autoencoder: str = ""
    """Frozen autoencoder checkpoint ('' = the shipped rnr_viz/weights/autoencoder.pt)."""
    data_root: str = "cache/trajectories"
    """Cached trajectories (train / val splits)."""
    scene_limit: int = 0
    """Use only the first N scenes of each split (0 = all)."""
    model: LocalizerConfig = field(default_factory=LocalizerConfig)
    """Architecture."""
    episode_maps: str = ""
    """Also train on whole-episode maps: the root whose ``<split>/apt_<seed>/episode_maps.npz`` were written by
    ``python -m rnr_viz.training.episode_maps`` ('' = off). Validation then also reports ``val_ep_*`` on the val
    split's episode maps."""
    episode_prob: float = 0.7
    """With ``episode_maps``: the share of maps drawn from them (the rest: the 10-20-frame maps of ``variant``)."""
    future_prob: float = 0.6
    """With ``episode_maps``: probability of a query the episode has not reached yet (``EpisodeSampleConfig``)."""
    init_from: str = ""
    """Start from these F_loc weights (``localizer_*.pt``; same layers required, ``support_dilation`` may differ):
    a longer second run continues a shipped model with a fresh optimiser (a resumed ``out_dir`` takes precedence)."""


def load_frozen_autoencoder(path: str) -> RNRMap:
    """The frozen encoder's model (eval mode, no gradients)."""
    model = load_checkpoint(path or default_weights_path())
    for p in model.parameters():
        p.requires_grad_(False)
    return model.eval()


def make_episode_samplers(cfg: LocalizerTrainConfig, model: RNRMap) -> tuple[EpisodeMapSampler, EpisodeMapSampler]:
    """(train, val) samplers over the precomputed whole-episode maps under ``cfg.episode_maps``."""
    from rnr_viz.scene.splits import split_seeds

    ecfg = EpisodeSampleConfig(queries_per_map=cfg.queries_per_map, future_prob=cfg.future_prob, sigma=cfg.sigma,
                               support_dilation=cfg.model.support_dilation)
    out = []
    for split in ("train", "val"):
        seeds = split_seeds(split)[: cfg.scene_limit or None]
        out.append(EpisodeMapSampler([load_episode_maps(Path(cfg.episode_maps) / split / f"apt_{s}" / EP_FILE)
                                      for s in seeds], model, ecfg))
    return out[0], out[1]


def make_samplers(cfg: LocalizerTrainConfig, model: RNRMap) -> tuple[LocSampler, LocSampler]:
    """(train, val) samplers over the cached train / val trajectories."""
    from rnr_viz.scene.splits import split_seeds
    from rnr_viz.training.data import load_trajectories

    data = LocDataConfig(variant=cfg.variant, queries_per_map=cfg.queries_per_map, sigma=cfg.sigma,
                         query_cells=cfg.model.query_cells, support_dilation=cfg.model.support_dilation)
    out = []
    for split in ("train", "val"):
        seeds = split_seeds(split)[: cfg.scene_limit or None]
        scenes = [load_trajectories(Path(cfg.data_root) / split / f"apt_{s}") for s in seeds]
        out.append(LocSampler(scenes, model, data))
    return out[0], out[1]


@torch.no_grad()
def validate(loc: Localizer, val: list[LocBatch], cell_size: float) -> dict[str, float]:
    """Recall of the argmax cell within 0.5 / 1 m of the target, heading accuracy (< 20 deg, head and corr)."""
    loc.eval()
    errs, hd, hc, kls = [], [], [], []
    for b in val:
        out = loc(b.map_lat, b.map_cnt, b.q_lat, b.q_cnt, b.map_idx)
        d = decode(out, cell_size, peak_radius=0)  # the argmax cell, as in every logged run
        tgt = (b.target_rc.numpy() - b.map_cnt.shape[-1] // 2)[:, ::-1] * cell_size
        errs.append(np.linalg.norm(d["xz"] - tgt, axis=1))
        hd.append(yaw_error(d["yaw"], b.yaw.numpy()))
        hc.append(yaw_error(d["yaw_corr"], b.yaw.numpy()))
        kls.append(localization_loss(out, b.e_gt, b.yaw)[1]["kl"])
    loc.train()
    e, h, c = np.concatenate(errs), np.concatenate(hd), np.concatenate(hc)
    lim = np.radians(20.0)
    return {"val_kl": float(np.mean(kls)), "val_r050": float((e < 0.5).mean()), "val_r100": float((e < 1.0).mean()),
            "val_heading_head": float((h < lim).mean()), "val_heading_corr": float((c < lim).mean())}


def save_state(path: Path, loc: Localizer, opt: torch.optim.Optimizer, step: int, rng: np.random.Generator,
               cfg: LocalizerTrainConfig) -> None:
    payload = {"model": loc.state_dict(), "optimizer": opt.state_dict(), "step": step,
               "np_rng": json.dumps(rng.bit_generator.state), "torch_rng": torch.get_rng_state(),
               "config": json.dumps(asdict(cfg))}
    tmp = path.with_suffix(".tmp")
    torch.save(payload, tmp)
    tmp.replace(path)


def init_weights_from(loc: Localizer, path: str | Path) -> None:
    """Copy another F_loc checkpoint's weights into ``loc``; ValueError when the layers differ."""
    src = load_localizer(path)
    if set(src.state_dict()) != set(loc.state_dict()) or any(
            v.shape != loc.state_dict()[k].shape for k, v in src.state_dict().items()):
        raise ValueError(f"{path}: its layers differ from the configured F_loc; cannot initialise from it")
    loc.load_state_dict(src.state_dict())


def load_state(path: Path, loc: Localizer, opt: torch.optim.Optimizer, rng: np.random.Generator,
               cfg: LocalizerTrainConfig) -> int:
    """Restore a training checkpoint in place; returns its step. ValueError when architecture or variant differ."""
    try:
        p = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # noqa: BLE001
        raise ValueError(f"corrupt training checkpoint {path}: {e}") from e
    old = json.loads(p["config"])
    if old["model"] != json.loads(json.dumps(asdict(cfg)))["model"] or old["variant"] != cfg.variant:
        raise ValueError(f"{path} was trained with another architecture/variant; use another out_dir or --no-resume")
    loc.load_state_dict(p["model"])
    opt.load_state_dict(p["optimizer"])
    rng.bit_generator.state = json.loads(p["np_rng"])
    torch.set_rng_state(p["torch_rng"])
    return int(p["step"])


def train(cfg: LocalizerTrainConfig, samplers: tuple[LocSampler, LocSampler] | None = None,
          episode_samplers: tuple[EpisodeMapSampler, EpisodeMapSampler] | None = None) -> dict[str, float]:
    """Run (or resume) training; returns the last validation metrics (or training metrics when never validated).

    ``samplers`` / ``episode_samplers``: given instead of the ones the config names (tests)."""
    torch.set_num_threads(cfg.threads)
    out = Path(cfg.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rng = seed_everything(cfg.seed)
    loc = Localizer(cfg.model)
    if cfg.init_from:
        init_weights_from(loc, cfg.init_from)
    opt = torch.optim.Adam(loc.parameters(), lr=cfg.lr)
    train_s, val_s = samplers or make_samplers(cfg, load_frozen_autoencoder(cfg.autoencoder))
    cell = train_s.model.cfg.map.cell_size
    val_rng = np.random.default_rng(cfg.seed + 1_000_003)
    val = [concat_batches([val_s.draw(val_rng)]) for _ in range(cfg.val_maps)] if cfg.val_every else []
    val_ep: list[LocBatch] = []
    if cfg.episode_maps or episode_samplers is not None:
        ep_train, ep_val = episode_samplers or make_episode_samplers(cfg, train_s.model)
        train_s = MixedSampler(ep_train, train_s, cfg.episode_prob)
        val_ep = [ep_val.draw(val_rng) for _ in range(cfg.val_maps)] if cfg.val_every else []
    ckpt = out / "ckpt_latest.pt"
    step = load_state(ckpt, loc, opt, rng, cfg) if cfg.resume and ckpt.is_file() else 0
    log_path = out / "log.jsonl"
    (out / "config.json").write_text(json.dumps(asdict(cfg), indent=2))
    metrics: dict[str, float] = {}
    enc_fp = train_s.model.encoder_fingerprint()  # recorded: F_loc only works on this encoder's latents
    t0, s0 = time.perf_counter(), step
    loc.train()
    with open(log_path, "a") as log, tqdm(total=cfg.steps, initial=step, desc=f"localizer-{cfg.variant}") as bar:
        while step < cfg.steps:
            b = train_s.sample(cfg.maps_per_step, rng)
            o = loc(b.map_lat, b.map_cnt, b.q_lat, b.q_cnt, b.map_idx)
            loss, parts = localization_loss(o, b.e_gt, b.yaw, cfg.w_heading)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            step += 1
            bar.update(1)
            bar.set_postfix(loss=f"{parts['loss']:.3f}")
            metrics = parts
            if step % cfg.log_every == 0 or step == cfg.steps:
                rate = (step - s0) / (time.perf_counter() - t0)
                log.write(json.dumps({"step": step, **parts, "steps_per_s": rate, "time": time.time()}) + "\n")
            if cfg.val_every and (step % cfg.val_every == 0 or step == cfg.steps):
                metrics = validate(loc, val, cell)
                if val_ep:
                    metrics |= {k.replace("val_", "val_ep_"): v for k, v in validate(loc, val_ep, cell).items()}
                log.write(json.dumps({"step": step, **metrics}) + "\n")
                bar.write(f"step {step}: " + ", ".join(f"{k} {v:.3f}" for k, v in metrics.items()))
            if step % cfg.ckpt_every == 0 or step == cfg.steps:
                log.flush()
                save_state(ckpt, loc, opt, step, rng, cfg)
                save_localizer(loc, out / "localizer.pt", {"step": step, "train_config": asdict(cfg),
                                                          "encoder_fingerprint": enc_fp, **metrics})
                plot_curves(read_jsonl(log_path), ["loss", "kl", "heading_ce", "val_r050", "val_heading_head", "val_ep_r100"],
                            out / "loss_curve.png")
    return metrics


def main(argv: list[str] | None = None) -> dict[str, float]:
    """CLI: ``python -m rnr_viz.train localizer --variant loc|nav [--steps N ...]`` (every config field is a flag)."""
    import tyro

    cfg = tyro.cli(LocalizerTrainConfig, args=argv, prog="python -m rnr_viz.train localizer")
    if cfg.out_dir == LocalizerTrainConfig.out_dir and cfg.variant != "loc":
        cfg = replace(cfg, out_dir=f"runs/localizer_{cfg.variant}")
    return train(cfg)
