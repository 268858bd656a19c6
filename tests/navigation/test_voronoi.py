"""Exploration graph on synthetic free-space images."""

import numpy as np

from rnr_viz.navigation.voronoi import GraphConfig, build_graph


def _plus() -> np.ndarray:
    free = np.zeros((100, 100), bool)
    free[40:60, 5:95] = True
    free[5:95, 40:60] = True
    return free


def test_plus_corridor_has_one_junction_four_endpoints():
    free = _plus()
    g = build_graph(free, ~free, 0.05)
    assert sorted(g.kinds) == ["endpoint"] * 4 + ["junction"]
    j = g.kinds.index("junction")
    assert np.abs(g.nodes[j] - 49.5).max() <= 2.0  # at the crossing
    assert sorted(g.graph.degree(n) for n in g.graph.nodes) == [1, 1, 1, 1, 4]
    assert all(g.graph.has_edge(j, k) for k in range(5) if k != j)
    # edge lengths ~ arm lengths (the skeleton ends about half a corridor width before the arm end)
    lengths = [d["length"] for _, _, d in g.graph.edges(data=True)]
    assert all(1.3 < L < 2.4 for L in lengths)


def test_straight_corridor_two_endpoints_and_merging():
    free = np.zeros((40, 120), bool)
    free[10:30, 5:115] = True
    g = build_graph(free, ~free, 0.05)
    assert g.kinds == ["endpoint", "endpoint"] and g.edges() == [(0, 1)]
    # a huge merge radius fuses the two endpoints into one node
    g2 = build_graph(free, ~free, 0.05, GraphConfig(merge_radius=10.0))
    assert len(g2.nodes) == 1


def test_clearance_removes_narrow_passages():
    free = np.zeros((60, 60), bool)
    free[28:32, 5:55] = True  # 20 cm wide corridor: no cell is 15 cm from both walls
    g = build_graph(free, ~free, 0.05, GraphConfig(clearance=0.15))
    assert len(g.nodes) == 0 and not g.skeleton.any()


def test_empty():
    free = np.zeros((10, 10), bool)
    assert len(build_graph(free, free, 0.05).nodes) == 0
