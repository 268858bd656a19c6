"""Whole-episode training maps for the nav F_loc: long trajectories embedded once, snapshots of the growing map.

The navigation agent asks its nav F_loc where the goal is in a map of *its whole episode so far* (tens to hundreds of
frames, origin at the start pose), while :mod:`rnr_viz.training.loc_data` trains it on 10-20-frame maps; on the
agent's own maps the heatmap peak lay within 1 m of its target in 3 % of 688 re-scorings
(``benchmarks/diagnostics/latent_accuracy.py``). This module makes training pairs of the agent's kind:

* :func:`precompute_trajectory` encodes every frame of a long cached trajectory (``python -m rnr_viz.training.data
  --steps 300 ...``) once with the frozen encoder, registers it in the frame of the trajectory's first pose and keeps
  the map after each of ``snapshots`` frames (the prefix's F_map, equal to sequential ``RNRMap.integrate``: the
  running per-cell sums over the running counts), plus the query latents (m_trg) of every ``query_stride``-th frame.
* :func:`cache_episode_maps` writes them per scene as ``<root>/<split>/apt_<seed>/episode_maps.npz``.
* :class:`EpisodeMapSampler` draws a snapshot and queries: with ``future_prob`` a frame recorded after the snapshot
  at least ``min_unseen_dist`` m from every pose of the prefix (a goal the agent has not reached: often outside the
  observed area), else any stored frame; target = the observed cell nearest to the query's true position (the nav
  rule of ``loc_data``). It returns :class:`rnr_viz.training.loc_data.LocBatch` es, so it drops into the F_loc
  trainer (``--episode-maps``).

CLI: ``python -m rnr_viz.training.episode_maps --split train --data-root cache/trajectories_long``.
"""

import argparse
import json
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
from jaxtyping import Float

from rnr_viz.geometry.camera import Intrinsics
from rnr_viz.geometry.transforms import Pose2D
from rnr_viz.model.localizer import gaussian_heatmap
from rnr_viz.model.query import QUERY_CELLS, embed_query
from rnr_viz.model.rnr_map import RNRMap
from rnr_viz.training.data import Trajectories, load_trajectories
from rnr_viz.training.loc_data import LocBatch, concat_batches, nearest_observed_cell

FILE_NAME = "episode_maps.npz"


@dataclass(frozen=True)
class EpisodeMapConfig:
    """What :func:`precompute_trajectory` keeps."""

    snapshots: tuple[int, ...] = (20, 40, 70, 100, 140, 180, 230, 300)
    """Prefix lengths (frames) after which the map is kept; longer than the trajectory = skipped."""
    query_stride: int = 2
    """The query latents of every this-many-th frame are kept."""
    query_cells: int = QUERY_CELLS
    """Side of m_trg, cells."""
    chunk: int = 50
    """Frames encoded per batch."""


@dataclass
class EpisodeMaps:
    """S map snapshots of one trajectory and the query latents of Q of its frames, all in the first pose's frame."""

    lat: Float[np.ndarray, "S D Hm Wm"]
    """Snapshot latents (float16)."""
    cnt: Float[np.ndarray, "S Hm Wm"]
    """Snapshot counts."""
    frames: np.ndarray
    """(S,) int: frames in each snapshot's prefix."""
    pose: Float[np.ndarray, "L 3"]
    """Every frame's pose (x_m, z_m, yaw) in the map frame."""
    q_frame: np.ndarray
    """(Q,) int: the frame of each stored query."""
    q_lat: Float[np.ndarray, "Q D n n"]
    """Query latents (float16)."""
    q_cnt: Float[np.ndarray, "Q n n"]
    """Query counts."""


@torch.no_grad()
def precompute_trajectory(model: RNRMap, traj: Trajectories, t: int, cfg: EpisodeMapConfig = EpisodeMapConfig()
                          ) -> EpisodeMaps:
    """Snapshots and query latents of trajectory ``t`` of ``traj`` (module docstring)."""
    L = traj.pose.shape[1]
    world = [Pose2D(*map(float, p)) for p in traj.pose[t]]
    pose = np.stack([p.relative_to(world[0]).as_array() for p in world]).astype(np.float32)
    m = model.cfg.map
    D = model.cfg.encoder.out_channels
    sums = torch.zeros(D, m.cells, m.cells)  # running per-cell latent sums
    counts = torch.zeros(m.cells, m.cells)
    want = sorted(s for s in set(cfg.snapshots) if 0 < s <= L)
    lat, cnt, q_frame, q_lat, q_cnt = [], [], [], [], []
    for lo in range(0, L, cfg.chunk):
        ids = np.arange(lo, min(L, lo + cfg.chunk))
        rgb = torch.from_numpy(np.asarray(traj.rgb[t, ids])).permute(0, 3, 1, 2).float() / 255.0
        depth = torch.from_numpy(np.asarray(traj.depth[t, ids], dtype=np.float32))
        K = Intrinsics.from_hfov(*rgb.shape[-2:])
        feat = model.encode(rgb, depth)
        n = len(ids)
        local, local_cnt = model.register(feat, depth, torch.from_numpy(pose[ids]), K, torch.arange(n), n)
        for j, f in enumerate(ids):
            sums += local[j] * local_cnt[j]
            counts += local_cnt[j]
            if f + 1 in want:
                lat.append((sums / counts.clamp(min=1.0)).half().numpy())
                cnt.append(counts.numpy().copy())
        sel = np.nonzero(ids % cfg.query_stride == 0)[0]
        if len(sel):
            ql, qc = embed_query(feat[sel], depth[sel], K, cfg.query_cells, m.cell_size, m.max_depth)
            q_frame.append(ids[sel])
            q_lat.append(ql.half().numpy())
            q_cnt.append(qc.numpy())
    return EpisodeMaps(np.stack(lat), np.stack(cnt), np.array(want), pose, np.concatenate(q_frame),
                       np.concatenate(q_lat), np.concatenate(q_cnt))


def save_episode_maps(maps: list[EpisodeMaps], path: Path) -> None:
    """One scene's trajectories' maps in one ``.npz`` (arrays stacked over trajectories)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.stem + ".tmp.npz")
    np.savez(tmp, **{f: np.stack([getattr(e, f) for e in maps]) for f in EpisodeMaps.__dataclass_fields__})
    tmp.replace(path)


def load_episode_maps(path: Path) -> list[EpisodeMaps]:
    """Inverse of :func:`save_episode_maps`; FileNotFoundError with the command that makes them."""
    if not Path(path).is_file():
        raise FileNotFoundError(f"no episode maps at {path} (run python -m rnr_viz.training.episode_maps)")
    with np.load(path) as z:
        arrays = {f: z[f] for f in EpisodeMaps.__dataclass_fields__}
    T = arrays["lat"].shape[0]
    return [EpisodeMaps(**{f: a[t] for f, a in arrays.items()}) for t in range(T)]


def cache_episode_maps(model: RNRMap, split: str, data_root: Path, cfg: EpisodeMapConfig = EpisodeMapConfig(),
                       limit: int | None = None, shard: tuple[int, int] = (0, 1)) -> list[Path]:
    """Precompute (or keep) ``episode_maps.npz`` beside every cached trajectory folder of a split (``shard`` = (i, n):
    only every n-th scene from the i-th, so n processes share the work)."""
    from tqdm import tqdm

    from rnr_viz.scene.splits import split_seeds

    out = []
    i, n = shard
    for seed in tqdm(split_seeds(split)[:limit][i::n], desc=f"episode maps {split} {i}/{n}"):
        folder = Path(data_root) / split / f"apt_{seed}"
        path = folder / FILE_NAME
        if not path.is_file():
            traj = load_trajectories(folder)
            save_episode_maps([precompute_trajectory(model, traj, t, cfg) for t in range(traj.pose.shape[0])], path)
        out.append(path)
    return out


@dataclass(frozen=True)
class EpisodeSampleConfig:
    """How :class:`EpisodeMapSampler` draws queries."""

    queries_per_map: int = 6
    """Queries per snapshot."""
    future_prob: float = 0.6
    """Probability of a query recorded after the snapshot, ``min_unseen_dist`` m or more from the prefix's poses."""
    min_unseen_dist: float = 1.0
    """Metres from the nearest pose of the prefix for a 'future' query."""
    only_future: bool = False
    """Every query a 'future' one: snapshots without such a frame are redrawn (diagnostics; ``future_prob`` unused)."""
    sigma: float = 1.0
    """E_gt standard deviation, cells."""
    support_dilation: int = 0
    """E_gt's support (must equal the trained F_loc's ``support_dilation``)."""


class EpisodeMapSampler:
    """(snapshot, query) pairs from precomputed episode maps, as :class:`LocBatch` es (the nav target rule).

    Args:
        scenes: per scene, its trajectories' :class:`EpisodeMaps`.
        model: the frozen autoencoder (kept for the trainer, which reads ``model.cfg.map``).
        cfg: query rules.
    """

    def __init__(self, scenes: list[list[EpisodeMaps]], model: RNRMap,
                 cfg: EpisodeSampleConfig = EpisodeSampleConfig()) -> None:
        self.eps = [e for s in scenes for e in s]
        if not self.eps:
            raise ValueError("EpisodeMapSampler needs at least one precomputed trajectory")
        self.model, self.cfg = model, cfg

    def draw(self, rng: np.random.Generator) -> LocBatch:
        """One snapshot and its ``queries_per_map`` queries."""
        cfg, m = self.cfg, self.model.cfg.map
        for _ in range(1000):
            ep = self.eps[int(rng.integers(len(self.eps)))]
            s = int(rng.integers(len(ep.frames)))
            k = int(ep.frames[s])
            q_xz = ep.pose[ep.q_frame, :2]
            dist = np.sqrt(((q_xz[:, None] - ep.pose[None, :k, :2]) ** 2).sum(-1)).min(1)
            future = np.nonzero((ep.q_frame >= k) & (dist >= cfg.min_unseen_dist))[0]
            if len(future) or not cfg.only_future:
                break
        else:
            raise ValueError(f"no snapshot has a query {cfg.min_unseen_dist} m from its prefix (only_future)")
        p_future = 1.0 if cfg.only_future else cfg.future_prob
        pick = [int(rng.choice(future)) if len(future) and rng.random() < p_future
                else int(rng.integers(len(ep.q_frame))) for _ in range(cfg.queries_per_map)]
        cnt = torch.from_numpy(ep.cnt[s].astype(np.float32))[None]
        true_xz = q_xz[pick].astype(np.float64)
        rc = true_xz[:, ::-1] / m.cell_size + m.cells // 2
        target = torch.tensor(np.stack([nearest_observed_cell(cnt[0], r) for r in rc]), dtype=torch.float32)
        Q = len(pick)
        return LocBatch(
            map_lat=torch.from_numpy(ep.lat[s].astype(np.float32))[None], map_cnt=cnt,
            map_idx=torch.zeros(Q, dtype=torch.long), q_lat=torch.from_numpy(ep.q_lat[pick].astype(np.float32)),
            q_cnt=torch.from_numpy(ep.q_cnt[pick].astype(np.float32)),
            e_gt=gaussian_heatmap(target, cnt.expand(Q, -1, -1), cfg.sigma, cfg.support_dilation), target_rc=target,
            true_xz=torch.tensor(true_xz, dtype=torch.float32),
            yaw=torch.tensor(ep.pose[ep.q_frame[pick], 2], dtype=torch.float32),
        )

    def sample(self, maps: int, rng: np.random.Generator) -> LocBatch:
        """``maps`` draws concatenated."""
        return concat_batches([self.draw(rng) for _ in range(maps)])


class MixedSampler:
    """Draws each map from ``a`` with probability ``p_a``, else from ``b`` (both yield :class:`LocBatch`)."""

    def __init__(self, a, b, p_a: float) -> None:
        if not 0.0 <= p_a <= 1.0:
            raise ValueError(f"p_a must be in [0, 1], got {p_a}")
        self.a, self.b, self.p_a, self.model = a, b, p_a, a.model

    def draw(self, rng: np.random.Generator) -> LocBatch:
        return (self.a if rng.random() < self.p_a else self.b).draw(rng)

    def sample(self, maps: int, rng: np.random.Generator) -> LocBatch:
        return concat_batches([self.draw(rng) for _ in range(maps)])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="Precompute whole-episode F_loc training maps from long trajectories.")
    ap.add_argument("--split", default="train", choices=["train", "val", "test"])
    ap.add_argument("--data-root", type=Path, default=Path("cache/trajectories_long"))
    ap.add_argument("--autoencoder", default="", help="frozen autoencoder ('' = the shipped weights)")
    ap.add_argument("--limit", type=int, default=None, help="only the first N scenes of the split")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--shard", type=int, nargs=2, default=(0, 1), metavar=("I", "N"),
                    help="only every N-th scene from the I-th (run N processes with I = 0 .. N-1)")
    a = ap.parse_args(argv)
    from rnr_viz.training.train_localizer import load_frozen_autoencoder

    torch.set_num_threads(a.threads)
    t0 = time.perf_counter()
    paths = cache_episode_maps(load_frozen_autoencoder(a.autoencoder), a.split, a.data_root, limit=a.limit,
                               shard=tuple(a.shard))
    (a.data_root / a.split / "episode_maps_config.json").write_text(json.dumps(asdict(EpisodeMapConfig()), indent=1))
    print(f"{a.split}: {len(paths)} scenes' episode maps in {a.data_root / a.split} ({time.perf_counter() - t0:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
