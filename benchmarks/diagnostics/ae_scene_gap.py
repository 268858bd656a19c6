"""Does the shipped autoencoder render the apartments it was trained on better than unseen ones? The training
measure (PSNR / depth MAE of 4,096 fixed rays of the embedded frames, ``validate``) on 16 sequences of trajectories
in 6 train-split apartments against 16 of the val split. ``--seed 0`` is the training recording's seed (its first
trajectories), any other seed records trajectories the training never saw in the same apartments.

python -m rnr_viz.training.data --split train --trajectories 4 --steps 60 --limit 6 --root TRAIN_ROOT --seed S
python benchmarks/diagnostics/ae_scene_gap.py TRAIN_ROOT"""
import sys
from pathlib import Path

import numpy as np
import torch

from rnr_viz.model.rnr_map import default_weights_path, load_checkpoint
from rnr_viz.scene.splits import split_seeds
from rnr_viz.training.data import DEFAULT_ROOT, TrajectoryBatchSource
from rnr_viz.training.train_autoencoder import AutoencoderTrainConfig, validate

if len(sys.argv) != 2 or not (Path(sys.argv[1]) / "train").is_dir():
    sys.exit(__doc__.splitlines()[-1] + "   (TRAIN_ROOT/train/apt_* recorded as above)")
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
