"""Classical frontier exploration (Yamauchi, "A frontier-based approach for autonomous exploration", CIRA 1997), the
baseline beside RNR-Map's graph exploration: frontier cells are free cells 8-adjacent to unseen cells; they are
clustered (8-connected components, small clusters dropped) and the agent goes to the nearest reachable cluster by
geodesic distance on the occupancy map (its nearest cell). The baseline agent (:class:`FrontierAgent`) shares
mapping, point navigation, F_stop and the last mile with :class:`rnr_viz.navigation.agent.RNRNavAgent`
(:func:`frontier_agent`); only the exploration target differs.
"""

from dataclasses import dataclass, replace

import numpy as np
from jaxtyping import Bool, Float, UInt8
from scipy import ndimage

from rnr_viz.navigation.occupancy import FREE, UNSEEN


@dataclass(frozen=True)
class FrontierConfig:
    """Frontier detection parameters."""

    min_cluster: int = 5
    """Clusters with fewer cells are ignored."""
    min_distance: float = 0.5
    """Frontier cells closer than this (geodesic) to the agent are not targets, metres."""


def frontier_mask(state: UInt8[np.ndarray, "R C"]) -> Bool[np.ndarray, "R C"]:
    """Free cells with an unseen 8-neighbour."""
    unseen_near = ndimage.binary_dilation(state == UNSEEN, structure=np.ones((3, 3)))
    return (state == FREE) & unseen_near


def frontier_clusters(mask: Bool[np.ndarray, "R C"], min_cluster: int = 5) -> list[np.ndarray]:
    """8-connected frontier clusters with at least ``min_cluster`` cells, each an (N, 2) (row, col) array."""
    lab, n = ndimage.label(mask, structure=np.ones((3, 3)))
    if n == 0:
        return []
    sizes = np.bincount(lab.ravel(), minlength=n + 1)
    idx = np.argwhere(lab > 0)
    labels = lab[idx[:, 0], idx[:, 1]]
    return [idx[labels == k] for k in range(1, n + 1) if sizes[k] >= min_cluster]


def frontier_targets(state: UInt8[np.ndarray, "R C"], distance: Float[np.ndarray, "R C"],
                     cfg: FrontierConfig = FrontierConfig()) -> Float[np.ndarray, "F 2"]:
    """Per frontier cluster its nearest reachable cell at least ``cfg.min_distance`` from the agent (geodesic), as
    (row, col); clusters with no such cell give none. Sorted by distance, nearest first.

    Args:
        state: UNSEEN / FREE / OCCUPIED grid.
        distance: arrival field from the agent on the same grid, metres (inf = unreachable).
        cfg: parameters.
    """
    cells, dists = [], []
    for cl in frontier_clusters(frontier_mask(state), cfg.min_cluster):
        d = distance[cl[:, 0], cl[:, 1]]
        d = np.where(d >= cfg.min_distance, d, np.inf)
        k = int(np.argmin(d))
        if np.isfinite(d[k]):
            cells.append(cl[k])
            dists.append(float(d[k]))
    if not cells:
        return np.zeros((0, 2))
    order = np.argsort(np.asarray(dists), kind="stable")
    return np.asarray(cells, np.float64)[order]


def select_frontier(state: UInt8[np.ndarray, "R C"], distance: Float[np.ndarray, "R C"],
                    cfg: FrontierConfig = FrontierConfig(), cell_size: float = 0.05) -> np.ndarray | None:
    """The (row, col) of the nearest reachable frontier cell of any cluster (distance: geodesic field from the
    agent, metres, inf = unreachable); None when no frontier is reachable.

    Args:
        state: UNSEEN / FREE / OCCUPIED grid.
        distance: arrival field from the agent on the same grid.
        cfg: parameters.
        cell_size: unused placeholder for symmetry with the graph explorer (metres per cell).
    """
    targets = frontier_targets(state, distance, cfg)
    return targets[0] if len(targets) else None


def frontier_agent(model, cfg=None, tracker=None, stop_prob_fn=None):
    """The frontier baseline: an :class:`~rnr_viz.navigation.agent.RNRNavAgent` whose exploration target is the
    nearest frontier (no graph, no latent score); same mapping, planner, F_stop gate and last mile.

    Args:
        model: the RNR-Map (F_stop reads its map).
        cfg: a ``NavAgentConfig`` (its ``explorer`` is forced to "frontier").
        tracker: optional F_track pose tracker.
        stop_prob_fn: optional F_stop callable.
    """
    from rnr_viz.navigation.agent import NavAgentConfig, RNRNavAgent

    cfg = replace(cfg or NavAgentConfig(), explorer="frontier")
    return RNRNavAgent(model, cfg, latent_score_fn=None, tracker=tracker, stop_prob_fn=stop_prob_fn)
