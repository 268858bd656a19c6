"""Resumable sharded runs over the localization benchmark's queries (shared by the ``loc_*`` diagnostics)."""
import gzip
import json
from collections.abc import Iterator
from pathlib import Path

import torch

from rnr_viz.benchmarks._locbench import TrajectoryCase
from rnr_viz.benchmarks.localization import make_cases
from rnr_viz.model.rnr_map import RNRMap


def pending_queries(model: RNRMap, split: str, queries: int, shard: int, nshards: int, out: str
                    ) -> Iterator[tuple[TrajectoryCase, list[tuple[int, torch.Tensor, torch.Tensor]]]]:
    """Per trajectory of shard ``shard`` of ``nshards`` (of the benchmark's ``split`` queries), the queries not yet
    in the JSON lines of ``out`` (keys scene, traj, qi): (case, [(qi, rgb (3, H, W) in [0, 1], depth (H, W))])."""
    done = set()
    if Path(out).exists():
        done = {(r["scene"], r["traj"], r["qi"]) for r in map(json.loads, Path(out).read_text().splitlines())}
    for case in make_cases(model, queries, "cache/trajectories", 0, split)[shard::nshards]:
        todo = [(int(qi), torch.from_numpy(case.rgb[qi]).permute(2, 0, 1).float() / 255.0,
                 torch.from_numpy(case.depth[qi])) for qi in case.q_idx if (case.scene, case.traj, int(qi)) not in done]
        if todo:
            yield case, todo


def read_jsonl(path: str | Path) -> list[dict]:
    """The records of a JSON-lines file, gzip-compressed when its name ends in ``.gz``."""
    p = Path(path)
    text = gzip.decompress(p.read_bytes()).decode() if p.name.endswith(".gz") else p.read_text()
    return [json.loads(line) for line in text.splitlines() if line.strip()]
