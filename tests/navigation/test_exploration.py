"""Exploration and latent scores, and node selection under the ablation modes."""

import numpy as np
import pytest

from rnr_viz.navigation.exploration import (ExplorationConfig, exploration_scores, inhibit_visited, keeps_target,
                                           latent_scores, select_node)
from rnr_viz.navigation.occupancy import FREE, OCCUPIED, UNSEEN


def test_monotonic_in_unseen_area():
    nodes = np.array([[50.0, 50.0]])
    scores = []
    for half in (0, 10, 20, 30, 40):
        st = np.full((101, 101), UNSEEN, np.uint8)
        st[50 - half: 51 + half, 50 - half: 51 + half] = FREE  # growing known square
        scores.append(float(exploration_scores(st, nodes, 0.05, 36, 2.0)[0]))
    assert all(a > b for a, b in zip(scores, scores[1:]))
    assert scores[0] <= 1.0 and scores[-1] >= 0.0


def test_rays_stop_at_walls():
    st = np.full((101, 101), UNSEEN, np.uint8)
    st[40:61, 40:61] = FREE
    open_score = exploration_scores(st, np.array([[50.0, 50.0]]), 0.05, 36, 2.0)[0]
    walled = st.copy()
    walled[39:62, 39] = walled[39:62, 61] = OCCUPIED
    walled[39, 39:62] = walled[61, 39:62] = OCCUPIED
    closed = exploration_scores(walled, np.array([[50.0, 50.0]]), 0.05, 36, 2.0)[0]
    assert open_score > 0.3 and closed == 0.0  # all unseen cells are behind the walls


def test_latent_scores_normalised():
    heat = np.zeros((128, 128))
    heat[64, 70] = 1.0  # 1.5 m along +X from the origin
    nodes = np.array([[1.5, 0.0], [0.0, 0.0], [-3.0, 0.0]])
    s = latent_scores(heat, nodes, sigma=0.5)
    assert s[0] == pytest.approx(1.0) and s[0] > s[1] > s[2] >= 0.0


def test_inhibit_visited_zeroes_latent_near_visited_targets_only():
    """Inhibition of return: nodes within the radius of a visited target lose their latent score, the others keep
    theirs (no re-normalisation); radius 0 or no visited target leaves the scores as they are."""
    lat = np.array([1.0, 0.8, 0.5, 0.3])
    nodes = np.array([[0.0, 0.0], [0.9, 0.0], [1.1, 0.0], [5.0, 5.0]])
    visited = np.array([[0.0, 0.0]])
    np.testing.assert_array_equal(inhibit_visited(lat, nodes, visited, 1.0), [0.0, 0.0, 0.5, 0.3])
    np.testing.assert_array_equal(inhibit_visited(lat, nodes, np.array([[0.0, 0.0], [5.0, 4.5]]), 1.0),
                                  [0.0, 0.0, 0.5, 0.0])
    np.testing.assert_array_equal(inhibit_visited(lat, nodes, visited, 0.0), lat)
    np.testing.assert_array_equal(inhibit_visited(lat, nodes, np.zeros((0, 2)), 1.0), lat)
    np.testing.assert_array_equal(inhibit_visited(lat, nodes, np.asarray([]), 1.0), lat)  # agent.visited == []


def test_select_modes():
    expl = np.array([0.9, 0.1, 0.5])
    dist = np.array([5.0, 1.0, np.inf])
    lat = np.array([0.0, 1.0, 1.0])
    cand = np.ones(3, bool)
    both = select_node(expl, dist, lat, cand, ExplorationConfig(mode="both"))
    assert both.chosen == 1 and not both.candidate[2]  # unreachable never chosen
    assert select_node(expl, dist, lat, cand, ExplorationConfig(mode="exploration", w_distance=0.0)).chosen == 0
    assert select_node(expl, dist, lat, cand, ExplorationConfig(mode="latent")).chosen == 1
    assert select_node(expl, dist, lat, np.zeros(3, bool), ExplorationConfig()).chosen == -1
    with pytest.raises(ValueError):
        select_node(expl, dist, lat, cand, ExplorationConfig(mode="nope"))  # type: ignore[arg-type]


def test_keeps_target_hysteresis():
    nodes = np.array([[0.0, 0.0], [3.0, 0.0], [0.0, 3.0]])
    expl = np.array([0.5, 0.6, 0.1])
    dist = np.array([2.0, 2.0, np.inf])  # node 2 unreachable: never a candidate
    sc = select_node(expl, dist, np.zeros(3), np.ones(3, bool), ExplorationConfig(mode="exploration"))
    assert sc.chosen == 1
    gap = sc.total[1] - sc.total[0]
    assert gap == pytest.approx(0.1 * ExplorationConfig().w_explore)
    # the current target sits 0.2 m from node 0, which is within the margin of the best: kept
    assert keeps_target(sc, nodes, np.array([0.2, 0.0]), radius=0.5, margin=gap + 1e-9)
    assert not keeps_target(sc, nodes, np.array([0.2, 0.0]), radius=0.5, margin=gap - 1e-6)
    assert not keeps_target(sc, nodes, np.array([0.2, 0.0]), radius=0.5, margin=0.0)  # off
    assert not keeps_target(sc, nodes, np.array([1.5, 0.0]), radius=0.5, margin=10.0)  # no node near the target
    assert not keeps_target(sc, nodes, np.array([0.0, 2.9]), radius=0.5, margin=10.0)  # near one, not a candidate
