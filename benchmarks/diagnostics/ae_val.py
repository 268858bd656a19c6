"""Validation PSNR and depth MAE of autoencoder checkpoints on the autoencoder training's fixed validation batches
(the same 8 val-split sequences x 4,096 rays that ``python -m rnr_viz.train autoencoder`` validates on, drawn from
the current ``cache/trajectories/val``), so checkpoints trained at different times compare on one set.

python benchmarks/diagnostics/ae_val.py WEIGHTS.pt [WEIGHTS.pt ...]"""
import sys

import torch

from rnr_viz.model.rnr_map import load_checkpoint
from rnr_viz.training.train_autoencoder import (AutoencoderTrainConfig, make_sources, validate,
                                                 validation_batches)

torch.set_num_threads(2)
cfg = AutoencoderTrainConfig(source="scenes")
val_batches = validation_batches(cfg, make_sources(cfg)[1])  # the batches train() validates on
for path in sys.argv[1:]:
    m = validate(load_checkpoint(path).eval(), val_batches, cfg)
    print(f"{path}: val PSNR {m['val_psnr']:.3f} dB, depth MAE {m['val_depth_mae']:.4f} m")
