"""Training samples of F_loc (paper Sec. 4.1, supp. C): a map built from a subset of a trajectory window and queries.

A draw picks a cached trajectory (``rnr_viz.training.data``), a window of consecutive steps, and a sorted random
subset of 10-20 of its frames; poses are made relative to the subset's first frame (the map origin, as the
autoencoder's sampler does) and the subset is embedded with the frozen encoder into one RNR-Map. Queries per map:

* ``loc``: an embedded frame, or (``loc_novel_prob``) a non-embedded frame of the window (close to the trajectory);
  target = the query's true position.
* ``nav``: with ``nav_outside_prob`` a frame from outside the subset whose position is ``nav_min_dist``-
  ``nav_max_dist`` m from the nearest embedded pose (often outside the observed area), else as ``loc``; target = the
  observed cell nearest to the true position (what the paper's nav variant predicts).

E_gt = Gaussian (``sigma`` cells) at the target, masked to observed cells, renormalised
(:func:`rnr_viz.model.localizer.gaussian_heatmap`). The heading label is the query's yaw in the map frame.
"""

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
import torch
from jaxtyping import Float

from rnr_viz.geometry.camera import Intrinsics
from rnr_viz.geometry.transforms import Pose2D
from rnr_viz.model.localizer import LocalizerConfig, gaussian_heatmap
from rnr_viz.model.query import embed_query
from rnr_viz.model.rnr_map import RNRMap
from rnr_viz.training.data import Trajectories


@dataclass(frozen=True)
class LocDataConfig:
    """How (map, query) training pairs are drawn."""

    variant: Literal["loc", "nav"] = "loc"
    """Query rule (module docstring)."""
    min_frames: int = 10
    """Fewest embedded frames per map."""
    max_frames: int = 20
    """Most embedded frames per map."""
    window: int = 40
    """Consecutive trajectory steps the subset is drawn from."""
    queries_per_map: int = 4
    """Queries drawn per map (they share its encoding)."""
    loc_novel_prob: float = 0.3
    """``loc``: probability that a query is a non-embedded frame of the window."""
    nav_outside_prob: float = 0.7
    """``nav``: probability of a query from outside the subset, 1-6 m from it."""
    nav_min_dist: float = 1.0
    """``nav``: minimum distance of an outside query from the nearest embedded pose, metres."""
    nav_max_dist: float = 6.0
    """``nav``: maximum distance, metres."""
    sigma: float = 1.0
    """Ground-truth heatmap standard deviation, cells."""
    query_cells: int = 33
    """Side of m_trg, cells."""
    support_dilation: int = LocalizerConfig.support_dilation
    """E_gt's support: observed cells grown by this many cells; must equal the trained F_loc's
    ``support_dilation`` (else the target has mass where the heatmap is -inf and the KL is infinite)."""


@dataclass
class LocBatch:
    """N (map, query) pairs over M maps: query i belongs to map ``map_idx[i]``."""

    map_lat: Float[torch.Tensor, "M D Hm Wm"]
    map_cnt: Float[torch.Tensor, "M Hm Wm"]
    map_idx: torch.Tensor
    """(N,) long."""
    q_lat: Float[torch.Tensor, "N D n n"]
    q_cnt: Float[torch.Tensor, "N n n"]
    e_gt: Float[torch.Tensor, "N Hm Wm"]
    """Ground-truth heatmap (sums to 1 over observed cells)."""
    target_rc: Float[torch.Tensor, "N 2"]
    """Target cell (row, col), fractional for true positions."""
    true_xz: Float[torch.Tensor, "N 2"]
    """True query position (x_m, z_m) in the map frame, metres."""
    yaw: Float[torch.Tensor, "N"]
    """True query yaw in the map frame, radians."""


def nearest_observed_cell(counts: Float[torch.Tensor, "Hm Wm"], rc: Float[np.ndarray, "2"]) -> np.ndarray:
    """Centre (row, col) of the observed cell nearest to a fractional cell position."""
    obs = (counts > 0).nonzero().numpy().astype(np.float64)
    if len(obs) == 0:
        raise ValueError("map has no observed cell")
    return obs[np.argmin(((obs - rc) ** 2).sum(1))]


class LocSampler:
    """Draws :class:`LocBatch` es from cached trajectories with a frozen RNR-Map encoder.

    Args:
        scenes: cached trajectories per scene (``TrajectoryBatchSource(folders).scenes``).
        model: the autoencoder whose encoder (frozen) embeds maps and queries.
        cfg: sampling rules.
    """

    def __init__(self, scenes: list[Trajectories], model: RNRMap, cfg: LocDataConfig = LocDataConfig()) -> None:
        if not scenes:
            raise ValueError("LocSampler needs at least one scene")
        steps = min(s.pose.shape[1] for s in scenes)
        if steps < cfg.max_frames or cfg.min_frames < 1 or cfg.min_frames > cfg.max_frames:
            raise ValueError(f"need 1 <= min_frames <= max_frames <= trajectory length ({steps}), got {cfg}")
        self.scenes, self.model, self.cfg = scenes, model, cfg
        self.window = min(cfg.window, steps)

    def _pick_queries(self, rng: np.random.Generator, poses: list[Pose2D], idx: np.ndarray, lo: int, hi: int
                      ) -> tuple[list[int], list[bool]]:
        """Frame indices of the queries and whether each targets the nearest observed cell (nav rule)."""
        cfg = self.cfg
        inside = np.setdiff1d(np.arange(lo, hi), idx)
        emb = np.stack([poses[i].xz for i in idx])
        dist = np.array([np.min(np.linalg.norm(emb - p.xz, axis=1)) for p in poses])
        far = np.array([i for i in np.setdiff1d(np.arange(len(poses)), idx)
                        if cfg.nav_min_dist <= dist[i] <= cfg.nav_max_dist])
        out, nav = [], []
        for _ in range(cfg.queries_per_map):
            if cfg.variant == "nav" and len(far) and rng.random() < cfg.nav_outside_prob:
                out.append(int(rng.choice(far)))
                nav.append(True)
                continue
            novel = len(inside) > 0 and rng.random() < cfg.loc_novel_prob
            out.append(int(rng.choice(inside)) if novel else int(rng.choice(idx)))
            nav.append(cfg.variant == "nav")
        return out, nav

    @torch.no_grad()
    def draw(self, rng: np.random.Generator) -> LocBatch:
        """One map and its ``queries_per_map`` queries."""
        cfg, model = self.cfg, self.model
        sc = self.scenes[int(rng.integers(len(self.scenes)))]
        t = int(rng.integers(sc.pose.shape[0]))
        L = sc.pose.shape[1]
        lo = int(rng.integers(L - self.window + 1))
        k = int(rng.integers(cfg.min_frames, cfg.max_frames + 1))
        idx = np.sort(rng.choice(self.window, k, replace=False)) + lo
        world = [Pose2D(*map(float, p)) for p in sc.pose[t]]
        origin = world[idx[0]]
        poses = [p.relative_to(origin) for p in world]
        queries, nav = self._pick_queries(rng, poses, idx, lo, lo + self.window)
        frames = np.concatenate([idx, queries])
        rgb = torch.from_numpy(np.asarray(sc.rgb[t, frames])).permute(0, 3, 1, 2).float() / 255.0
        depth = torch.from_numpy(np.asarray(sc.depth[t, frames], dtype=np.float32))
        K = Intrinsics.from_hfov(*rgb.shape[-2:])
        feat = model.encode(rgb, depth)
        pose_t = torch.tensor(np.stack([poses[i].as_array() for i in idx]), dtype=torch.float32)
        lat, cnt = model.register(feat[:k], depth[:k], pose_t, K, torch.zeros(k, dtype=torch.long), 1)
        m = model.cfg.map
        q_lat, q_cnt = embed_query(feat[k:], depth[k:], K, cfg.query_cells, m.cell_size, m.max_depth)
        Q = len(queries)
        true_xz = np.stack([poses[i].xz for i in queries])
        rc = true_xz[:, ::-1] / m.cell_size + m.cells // 2  # (row, col) fractional
        target = np.stack([nearest_observed_cell(cnt[0], rc[j]) if nav[j] else rc[j] for j in range(Q)])
        target_t = torch.tensor(target, dtype=torch.float32)
        counts = cnt.expand(Q, -1, -1)
        return LocBatch(
            map_lat=lat, map_cnt=cnt, map_idx=torch.zeros(Q, dtype=torch.long), q_lat=q_lat, q_cnt=q_cnt,
            e_gt=gaussian_heatmap(target_t, counts, cfg.sigma, cfg.support_dilation), target_rc=target_t,
            true_xz=torch.tensor(true_xz, dtype=torch.float32),
            yaw=torch.tensor([poses[i].yaw for i in queries], dtype=torch.float32),
        )

    def sample(self, maps: int, rng: np.random.Generator) -> LocBatch:
        """``maps`` draws concatenated (N = maps * queries_per_map pairs)."""
        return concat_batches([self.draw(rng) for _ in range(maps)])


def concat_batches(batches: list[LocBatch]) -> LocBatch:
    """Concatenate :class:`LocBatch` es (maps along M, queries along N, map indices shifted)."""
    out = {f: torch.cat([getattr(b, f) for b in batches], 0) for f in LocBatch.__dataclass_fields__ if f != "map_idx"}
    offsets = np.cumsum([0] + [b.map_lat.shape[0] for b in batches[:-1]])
    out["map_idx"] = torch.cat([b.map_idx + int(o) for b, o in zip(batches, offsets)])
    return LocBatch(**out)


def yaw_error(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Absolute wrapped angle difference, radians."""
    d = np.asarray(a) - np.asarray(b)
    return np.abs((d + math.pi) % (2.0 * math.pi) - math.pi)
