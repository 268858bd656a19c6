"""Node scores of the exploration module (RNR-Map Sec. 5.3 "Exploration", supp. "Exploration Score"):

* **exploration score**: rays drawn from the node; the unseen cells along each ray, every ray stopped at the first
  occupied cell, counted and normalised by the number of samples of all rays (so it lies in [0, 1] and grows with the
  unseen area around the node); plus the inverse geodesic distance from the agent ``1 / max(d, d_min)`` (greedy:
  near nodes first);
* **latent score**: the ``nav`` F_loc heatmap (probabilities over RNR-Map cells) smoothed with a Gaussian of
  ``latent_sigma`` and read at the node, divided by its maximum over the nodes (so in [0, 1]);
* visitation priority = ``w_explore * exploration + w_distance * inverse distance + w_latent * latent``; the ablations
  switch terms off (``mode``: "both", "exploration" (latent off), "latent" (latent score only, distance as tie-break)).
"""

from dataclasses import dataclass
from typing import Literal

import numpy as np
from jaxtyping import Float, UInt8
from scipy import ndimage

from rnr_viz.conventions import MAP_CELL_SIZE
from rnr_viz.geometry.grid import map_xz_to_cell
from rnr_viz.navigation.occupancy import OCCUPIED, UNSEEN

ExploreMode = Literal["both", "exploration", "latent"]


@dataclass(frozen=True)
class ExplorationConfig:
    """Scoring and selection parameters."""

    n_rays: int = 36
    """Rays per node (10 deg apart)."""
    ray_length: float = 3.0
    """Ray length, metres."""
    w_explore: float = 1.0
    """Weight of the unseen-cell score."""
    w_distance: float = 1.0
    """Weight of the inverse-distance term."""
    w_latent: float = 1.0
    """Weight of the latent score."""
    min_distance: float = 1.0
    """d_min of the inverse distance (metres): nodes within it all get 1."""
    latent_sigma: float = 0.5
    """Gaussian smoothing of the heatmap before reading it at a node, metres."""
    reach_radius: float = 0.5
    """Nodes closer than this to the agent or to a visited target are not candidates, metres."""
    mode: ExploreMode = "both"
    """Which scores count (the ablations)."""
    latent_only_distance_weight: float = 0.05
    """Distance tie-break weight in mode "latent"."""
    latent_inhibit_radius: float = 0.0
    """Our optional addition (0 = off): inhibition of return for the latent score. A node within this distance
    (metres) of an exploration target the agent has reached or given up (``RNRNavAgent.visited``) gets latent score 0,
    after the normalisation (so the other nodes keep their share of the maximum). Why: the scores are recomputed as
    the map grows and the graph's nodes move, so nodes a little off a reached latent peak kept the pull of the peak:
    a traced curved test timeout (apt_3001_2) went to a wrong peak 11.4 m from its goal by step 143 and spent its
    other 330 actions among nodes within 1 m of it (latent 0.4-1.0, exploration 0-0.05) while a node with
    exploration 0.45 lay 3 m from the goal; the frontier baseline found that goal in 124 actions."""
    frontier_nodes: bool = False
    """Our optional addition (off by default): besides the graph's junctions and endpoints, each frontier cluster's
    nearest reachable cell (``frontier.frontier_targets``) is a candidate node, scored the same way. The skeleton's
    nodes lie inside the seen free space, often short of its boundary with the unseen; the frontier baseline,
    which goes to that boundary, matched the graph explorer with the latent score (NAVIGATION.md)."""


@dataclass
class NodeScores:
    """Per-node scores (K,) and the chosen node (-1 if none)."""

    exploration: Float[np.ndarray, "K"]
    inv_distance: Float[np.ndarray, "K"]
    latent: Float[np.ndarray, "K"]
    total: Float[np.ndarray, "K"]
    candidate: np.ndarray
    """(K,) bool: reachable, not too close, not visited."""
    chosen: int


def exploration_scores(state: UInt8[np.ndarray, "R C"], nodes_rc: Float[np.ndarray, "K 2"], cell_size: float,
                       n_rays: int = 36, ray_length: float = 3.0) -> Float[np.ndarray, "K"]:
    """Fraction of ray samples that are unseen, each ray cut at its first occupied cell (outside the grid = unseen).

    Args:
        state: UNSEEN / FREE / OCCUPIED grid.
        nodes_rc: node (row, col) in that grid.
        cell_size: metres per cell.
        n_rays: rays per node.
        ray_length: metres.
    """
    K = len(nodes_rc)
    if K == 0:
        return np.zeros(0)
    steps = max(1, int(round(ray_length / cell_size)))
    a = np.arange(n_rays) * (2 * np.pi / n_rays)
    t = np.arange(1, steps + 1, dtype=np.float64)
    dr = np.sin(a)[:, None] * t  # (n_rays, S)
    dc = np.cos(a)[:, None] * t
    rr = np.rint(nodes_rc[:, 0, None, None] + dr[None]).astype(np.int64)
    cc = np.rint(nodes_rc[:, 1, None, None] + dc[None]).astype(np.int64)
    R, C = state.shape
    inside = (rr >= 0) & (rr < R) & (cc >= 0) & (cc < C)
    val = np.full(rr.shape, UNSEEN, np.uint8)
    val[inside] = state[rr[inside], cc[inside]]
    blocked = np.maximum.accumulate(val == OCCUPIED, axis=-1)
    unseen = (val == UNSEEN) & ~blocked
    return unseen.sum((1, 2)) / float(n_rays * steps)


def latent_scores(heatmap: Float[np.ndarray, "Hm Wm"], nodes_xz: Float[np.ndarray, "K 2"],
                  sigma: float = 0.5, cell_size: float = MAP_CELL_SIZE) -> Float[np.ndarray, "K"]:
    """Smoothed heatmap mass at each node's RNR-Map cell, divided by the maximum over nodes (zeros if all zero).

    Args:
        heatmap: F_loc probabilities over the RNR-Map cells (NaN / -inf treated as 0).
        nodes_xz: node positions in the map frame, metres.
        sigma: Gaussian smoothing, metres.
        cell_size: RNR-Map cell size, metres.
    """
    if len(nodes_xz) == 0:
        return np.zeros(0)
    h = np.nan_to_num(np.asarray(heatmap, np.float64), nan=0.0, neginf=0.0, posinf=0.0)
    if sigma > 0:
        h = ndimage.gaussian_filter(h, sigma / cell_size, mode="constant")
    rc = map_xz_to_cell(nodes_xz, heatmap.shape[0], cell_size)
    ok = (rc[:, 0] >= 0) & (rc[:, 0] < h.shape[0]) & (rc[:, 1] >= 0) & (rc[:, 1] < h.shape[1])
    out = np.zeros(len(nodes_xz))
    out[ok] = h[rc[ok, 0], rc[ok, 1]]
    m = out.max()
    return out / m if m > 0 else out


def inhibit_visited(latent: Float[np.ndarray, "K"], nodes_xz: Float[np.ndarray, "K 2"],
                    visited_xz: Float[np.ndarray, "V 2"], radius: float) -> Float[np.ndarray, "K"]:
    """Latent scores with the nodes within ``radius`` (metres) of any visited target set to 0 (unchanged when
    ``radius`` <= 0 or nothing is visited).

    Args:
        latent: latent scores in [0, 1].
        nodes_xz: node positions, map frame, metres.
        visited_xz: reached or abandoned exploration targets, map frame, metres.
        radius: inhibition radius, metres.
    """
    visited_xz = np.asarray(visited_xz, np.float64).reshape(-1, 2)
    if radius <= 0 or len(visited_xz) == 0 or len(latent) == 0:
        return latent
    near = (np.linalg.norm(np.asarray(nodes_xz)[:, None] - visited_xz[None], axis=-1) < radius).any(axis=1)
    return np.where(near, 0.0, latent)


def select_node(exploration: Float[np.ndarray, "K"], distance: Float[np.ndarray, "K"], latent: Float[np.ndarray, "K"],
                candidate: np.ndarray, cfg: ExplorationConfig) -> NodeScores:
    """Combine the scores by ``cfg.mode`` and pick the best candidate (``chosen = -1`` when there is none).

    Args:
        exploration: unseen-ray scores in [0, 1].
        distance: geodesic distances from the agent, metres (inf = unreachable, never a candidate).
        latent: latent scores in [0, 1].
        candidate: extra eligibility mask.
        cfg: weights and mode.
    """
    inv = 1.0 / np.maximum(np.where(np.isfinite(distance), distance, np.inf), cfg.min_distance)
    if cfg.mode == "both":
        total = cfg.w_explore * exploration + cfg.w_distance * inv + cfg.w_latent * latent
    elif cfg.mode == "exploration":
        total = cfg.w_explore * exploration + cfg.w_distance * inv
    elif cfg.mode == "latent":
        total = cfg.w_latent * latent + cfg.latent_only_distance_weight * inv
    else:
        raise ValueError(f"unknown exploration mode {cfg.mode!r}; choose both, exploration or latent")
    cand = candidate & np.isfinite(distance)
    chosen = int(np.argmax(np.where(cand, total, -np.inf))) if cand.any() else -1
    return NodeScores(exploration, inv, latent, total, cand, chosen)


def keeps_target(scores: NodeScores, nodes_xz: Float[np.ndarray, "K 2"], target_xz: Float[np.ndarray, "2"],
                 radius: float, margin: float) -> bool:
    """Hysteresis of the target choice: True when a candidate node within ``radius`` (metres) of the current target
    ``target_xz`` scores at least the best candidate's total minus ``margin`` (so the target is kept); False when
    there is no candidate, no candidate near the target, or ``margin`` <= 0."""
    if margin <= 0 or scores.chosen < 0 or len(nodes_xz) == 0:
        return False
    near = scores.candidate & (np.linalg.norm(np.asarray(nodes_xz) - np.asarray(target_xz)[None], axis=1) < radius)
    return bool(near.any() and scores.total[near].max() >= scores.total[scores.chosen] - margin)
