"""Frontier detection, clustering, nearest-reachable selection, and the frontier agent's loop."""

import numpy as np

from rnr_viz.navigation.frontier import (FrontierConfig, frontier_clusters, frontier_mask, frontier_targets,
                                        select_frontier)
from rnr_viz.navigation.occupancy import FREE, OCCUPIED, UNSEEN


def _grid():
    st = np.full((60, 60), OCCUPIED, np.uint8)
    st[10:50, 10:50] = FREE
    st[25:35, 50:60] = UNSEEN  # an opening to the east
    st[10:20, 0:10] = UNSEEN  # a far opening to the west (touching the free area's corner)
    return st


def test_mask_and_clusters():
    st = _grid()
    m = frontier_mask(st)
    assert m[30, 49] and not m[30, 30] and not m[5, 5]
    cl = frontier_clusters(m, 3)
    assert len(cl) == 2


def test_nearest_reachable():
    st = _grid()
    yy, xx = np.mgrid[:60, :60]
    dist = np.hypot(yy - 30, xx - 40) * 0.05  # agent near the east opening
    t = select_frontier(st, dist, FrontierConfig(min_cluster=3, min_distance=0.1))
    assert t is not None and t[1] == 49
    dist_blocked = dist.copy()
    dist_blocked[:, 45:] = np.inf  # east side unreachable: the west cluster is chosen
    t2 = select_frontier(st, dist_blocked, FrontierConfig(min_cluster=3, min_distance=0.1))
    assert t2 is not None and t2[1] < 20
    assert select_frontier(st, np.full(st.shape, np.inf)) is None


def test_frontier_targets_one_per_reachable_cluster_nearest_first():
    st = _grid()
    yy, xx = np.mgrid[:60, :60]
    dist = np.hypot(yy - 30, xx - 40) * 0.05
    cfg = FrontierConfig(min_cluster=3, min_distance=0.1)
    t = frontier_targets(st, dist, cfg)
    assert t.shape == (2, 2)
    assert t[0][1] == 49 and t[1][1] < 20  # the east opening (0.45 m) before the west one
    np.testing.assert_array_equal(t[0], select_frontier(st, dist, cfg))
    assert dist[int(t[0][0]), int(t[0][1])] == dist[frontier_mask(st) & (xx >= 45)].min()
    dist_blocked = dist.copy()
    dist_blocked[:, 45:] = np.inf
    t2 = frontier_targets(st, dist_blocked, cfg)
    assert t2.shape == (1, 2) and t2[0][1] < 20
    near = np.where(dist < 0.6, dist, np.inf)  # only cells within 0.6 m reachable: the east cluster
    assert frontier_targets(st, near, FrontierConfig(min_cluster=3, min_distance=0.5)).shape == (1, 2)
    assert frontier_targets(st, near, FrontierConfig(min_cluster=3, min_distance=0.7)).shape == (0, 2)


def test_frontier_agent_explores(box_room):
    import torch

    from rnr_viz.geometry.transforms import Pose2D
    from rnr_viz.model.rnr_map import RNRMap
    from rnr_viz.navigation.agent import NavAgentConfig
    from rnr_viz.navigation.frontier import frontier_agent
    from rnr_viz.scene.simulator import Simulator
    from rnr_viz.tasks.episodes import make_episode
    from rnr_viz.tasks.measures import default_measures
    from rnr_viz.tasks.runner import step_episode

    torch.set_num_threads(1)
    sim = Simulator(box_room)
    start, goal = Pose2D(3.2, 4.3, 0.0), Pose2D(0.5, 0.5, 2.0)
    ep = make_episode("f0", "box", start, goal, 0.0, sim.geodesic_distance(start.xz, goal.xz))
    agent = frontier_agent(RNRMap().eval(), NavAgentConfig(spin_steps=0, direct_align=False),  # exploring only
                           stop_prob_fn=lambda m, p, q: 0.0)
    recs = list(step_episode(sim, agent, ep, default_measures(max_steps=25), max_steps=25))
    assert agent.cfg.explorer == "frontier" and agent.view.mode == "explore"
    assert recs[-1].measures["path_length"] > 0.2  # it drives towards frontiers
