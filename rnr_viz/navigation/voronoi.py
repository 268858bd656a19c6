"""Voronoi-like exploration graph of the free space (RNR-Map supp. "Graph Generation", after the generalised Voronoi
graphs of robot exploration): the free area of the occupancy map away from obstacles is thinned to a skeleton
(``skimage.morphology.skeletonize``); skeleton pixels with more than two skeleton neighbours (junctions) or exactly
one (endpoints) become nodes, nodes closer than ``merge_radius`` are merged, and the skeleton pieces between nodes
become edges (networkx graph). Spurs shorter than ``min_branch`` that end in an endpoint are pruned once.
"""

from dataclasses import dataclass

import networkx as nx
import numpy as np
from jaxtyping import Bool, Float
from scipy import ndimage
from skimage.morphology import skeletonize

_NEIGH8 = np.array([[1, 1, 1], [1, 0, 1], [1, 1, 1]])


@dataclass(frozen=True)
class GraphConfig:
    """Graph construction parameters."""

    clearance: float = 0.15
    """Free cells closer than this to an occupied cell are not skeletonized, metres."""
    merge_radius: float = 0.3
    """Nodes closer than this are merged into one (their mean position), metres."""
    min_branch: float = 0.3
    """Endpoint spurs shorter than this are pruned, metres."""
    min_component: int = 4
    """Skeleton components with fewer pixels are dropped."""


@dataclass
class NavGraph:
    """Nodes (grid (row, col), possibly fractional) and the networkx graph over node indices (edge attr ``length``
    in metres)."""

    nodes: Float[np.ndarray, "K 2"]
    graph: nx.Graph
    skeleton: Bool[np.ndarray, "R C"]
    kinds: list[str]
    """"junction" or "endpoint" (or "isolated" for a lone skeleton piece) per node."""

    def edges(self) -> list[tuple[int, int]]:
        return [(int(a), int(b)) for a, b in self.graph.edges()]


def skeleton_of(free: Bool[np.ndarray, "R C"], occupied: Bool[np.ndarray, "R C"], cell_size: float,
                cfg: GraphConfig) -> Bool[np.ndarray, "R C"]:
    """Skeleton of the free cells at least ``cfg.clearance`` from occupied cells."""
    mask = free.copy()
    if occupied.any() and cfg.clearance > 0:
        dist = ndimage.distance_transform_edt(~occupied) * cell_size
        mask &= dist > cfg.clearance
    if not mask.any():
        return np.zeros_like(mask)
    sk = skeletonize(mask)
    if cfg.min_component > 1:
        lab, n = ndimage.label(sk, structure=np.ones((3, 3)))
        sizes = np.bincount(lab.ravel(), minlength=n + 1)
        sk &= sizes[lab] >= cfg.min_component
    return sk


def _neighbour_count(sk: np.ndarray) -> np.ndarray:
    return ndimage.convolve(sk.astype(np.int32), _NEIGH8, mode="constant") * sk


def _prune_spurs(sk: np.ndarray, max_len: int) -> np.ndarray:
    """Remove endpoint branches of at most ``max_len`` pixels that end at a junction (one pass)."""
    sk = sk.copy()
    nb = _neighbour_count(sk)
    junction = (nb > 2) & sk
    if not junction.any() or max_len < 1:
        return sk
    body = sk & ~ndimage.binary_dilation(junction, structure=np.ones((3, 3)))
    lab, n = ndimage.label(body, structure=np.ones((3, 3)))
    if n == 0:
        return sk
    sizes = np.bincount(lab.ravel(), minlength=n + 1)
    ends = (nb == 1) & sk
    has_end = np.zeros(n + 1, bool)
    has_end[np.unique(lab[ends])] = True
    # a spur: touches a junction region and has an endpoint, and is short
    touch = ndimage.binary_dilation(ndimage.binary_dilation(junction, structure=np.ones((3, 3))),
                                    structure=np.ones((3, 3)))
    touches = np.zeros(n + 1, bool)
    touches[np.unique(lab[touch & body])] = True
    spur = has_end & touches & (sizes <= max_len)
    spur[0] = False
    sk[spur[lab]] = False
    return skeletonize(sk)


def _cluster_nodes(pts: np.ndarray, radius_cells: float) -> list[np.ndarray]:
    """Greedy single-linkage clusters of points within ``radius_cells`` (index arrays)."""
    if len(pts) == 0:
        return []
    g = nx.Graph()
    g.add_nodes_from(range(len(pts)))
    d = np.linalg.norm(pts[:, None] - pts[None], axis=-1)
    ii, jj = np.nonzero(np.triu(d <= radius_cells, 1))
    g.add_edges_from(zip(ii.tolist(), jj.tolist()))
    return [np.array(sorted(c)) for c in nx.connected_components(g)]


def build_graph(free: Bool[np.ndarray, "R C"], occupied: Bool[np.ndarray, "R C"], cell_size: float,
                cfg: GraphConfig = GraphConfig()) -> NavGraph:
    """The exploration graph of a free-space image (see module docstring).

    Args:
        free: known-free cells.
        occupied: occupied cells (keeps the skeleton ``cfg.clearance`` away from them).
        cell_size: metres per cell.
        cfg: parameters.
    """
    if free.shape != occupied.shape:
        raise ValueError(f"free {free.shape} and occupied {occupied.shape} differ")
    sk = skeleton_of(free, occupied, cell_size, cfg)
    sk = _prune_spurs(sk, int(round(cfg.min_branch / cell_size)))
    nb = _neighbour_count(sk)
    cand = np.argwhere(sk & ((nb > 2) | (nb == 1)))
    kinds_px = np.where(nb[cand[:, 0], cand[:, 1]] > 2, "junction", "endpoint") if len(cand) else np.array([])
    clusters = _cluster_nodes(cand.astype(np.float64), cfg.merge_radius / cell_size)
    nodes, kinds = [], []
    node_px = np.full(sk.shape, -1, np.int64)
    for k, idx in enumerate(clusters):
        nodes.append(cand[idx].mean(0))
        kinds.append("junction" if (kinds_px[idx] == "junction").any() else "endpoint")
        node_px[cand[idx, 0], cand[idx, 1]] = k
    # lone loops / pieces without nodes get one node at their first pixel
    lab_all, n_all = ndimage.label(sk, structure=np.ones((3, 3)))
    has_node = np.zeros(n_all + 1, bool)
    has_node[np.unique(lab_all[node_px >= 0])] = True
    for lab_id in range(1, n_all + 1):
        if not has_node[lab_id]:
            px = np.argwhere(lab_all == lab_id)
            p = px[len(px) // 2]
            node_px[p[0], p[1]] = len(nodes)
            nodes.append(p.astype(np.float64))
            kinds.append("isolated")
    g = nx.Graph()
    g.add_nodes_from(range(len(nodes)))
    _add_edges(g, sk, node_px, cell_size)
    return NavGraph(np.array(nodes, np.float64).reshape(-1, 2), g, sk, kinds)


def _add_edges(g: nx.Graph, sk: np.ndarray, node_px: np.ndarray, cell_size: float) -> None:
    """Connect the nodes that touch the same skeleton segment (skeleton minus node pixels); edge length = segment
    pixels x cell size."""
    is_node = node_px >= 0
    lab, n = ndimage.label(sk & ~is_node, structure=np.ones((3, 3)))
    if n == 0:
        return
    sizes = np.bincount(lab.ravel(), minlength=n + 1)
    near_seg = ndimage.grey_dilation(lab, size=(3, 3))
    pairs: dict[int, set[int]] = {}
    for r, c in np.argwhere(is_node & (near_seg > 0)).tolist():
        for s in np.unique(lab[max(0, r - 1): r + 2, max(0, c - 1): c + 2]):
            if s > 0:
                pairs.setdefault(int(s), set()).add(int(node_px[r, c]))
    for s, ids in pairs.items():
        ids_l = sorted(ids)
        for i in range(len(ids_l)):
            for j in range(i + 1, len(ids_l)):
                g.add_edge(ids_l[i], ids_l[j], length=float(sizes[s]) * cell_size)
