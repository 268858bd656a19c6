"""Does the shipped autoencoder render the apartments it was trained on better than unseen ones? The training
measure (PSNR / depth MAE of 4,096 fixed rays of the embedded frames, ``validate``) on 16 sequences of trajectories
in 6 train-split apartments against 16 of the val split. ``--seed 0`` is the training recording's seed (its first
trajectories), any other seed records trajectories the training never saw in the same apartments.

python -m rnr_viz.training.data --split train --trajectories 4 --steps 60 --limit 6 --root TRAIN_ROOT --seed S
python benchmarks/diagnostics/ae_scene_gap.py TRAIN_ROOT"""
import sys

import numpy as np, torch
from pathlib import Path

from rnr_viz.model.rnr_map import default_weights_path, load_checkpoint
from rnr_viz.scene.splits import split_seeds
from rnr_viz.training.data import TrajectoryBatchSource, DEFAULT_ROOT
from rnr_viz.training.train_autoencoder import AutoencoderTrainConfig, validate
torch.set_num_threads(1)
cfg = AutoencoderTrainConfig(source="scenes")
m = load_checkpoint(default_weights_path()).eval()
for name, folders in (("train (6 scenes)", sorted((Path(sys.argv[1]) / "train").glob("apt_*"))),
                      ("val", [DEFAULT_ROOT / "val" / f"apt_{s}" for s in split_seeds("val")])):
    src = TrajectoryBatchSource(folders, frames=10, window=24)
    rng = np.random.default_rng(5)
    batches = [src.sample(1, rng) for _ in range(16)]
    r = validate(m, batches, cfg)
    print(name, r)
