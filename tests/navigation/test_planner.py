"""Fast-marching point navigation: shortest path around an obstacle, unreachable goals, steering."""

import math

import numpy as np
import pytest

from rnr_viz.geometry.transforms import Pose2D
from rnr_viz.navigation.occupancy import FREE, OCCUPIED, UNSEEN
from rnr_viz.navigation.planner import PlannerConfig, descend, heading_to, line_free, path_length, plan_path, steer
from rnr_viz.scene.types import Action


def test_shortest_path_around_wall():
    st = np.full((100, 100), FREE, np.uint8)
    st[20:81, 50] = OCCUPIED  # a 3 m wall between start and goal
    cfg = PlannerConfig(wall_margin=0.0)
    plan = plan_path(st, (50, 20), (50, 80), 0.05, cfg)
    assert plan.reachable
    # analytic: tangents to the inflated wall end (a 3-cell disc at (20, 50)) plus the arc around it
    r, d = 3.0, math.hypot(30, 30)
    expected = (2 * math.sqrt(d * d - r * r) + r * (math.radians(270) - 2 * math.acos(r / d))) * 0.05
    assert path_length(plan.path, 0.05) == pytest.approx(expected, rel=0.03)
    assert all(line_free(plan.traversable, a, b) for a, b in zip(plan.path[:-1], plan.path[1:]))
    assert np.allclose(plan.path[0], (50, 20)) and np.allclose(plan.path[-1], (50, 80), atol=1)


def test_straight_line_when_free_and_unseen_costlier():
    st = np.full((60, 60), FREE, np.uint8)
    plan = plan_path(st, (30, 5), (30, 55), 0.05, PlannerConfig())
    assert path_length(plan.path, 0.05) == pytest.approx(2.5, rel=0.01)
    st2 = st.copy()
    st2[20:40, 20:40] = UNSEEN  # unseen is traversable but slower: the path bends around it
    bent = plan_path(st2, (30, 5), (30, 55), 0.05, PlannerConfig(unseen_speed=0.2, wall_margin=0.0))
    raw = descend(bent.field, (30, 5))  # the cost-aware descent (string pulling only checks traversability)
    assert bent.reachable and path_length(raw, 0.05) > 2.6


def test_unreachable_goal():
    st = np.full((50, 50), FREE, np.uint8)
    st[:, 25] = OCCUPIED
    plan = plan_path(st, (25, 5), (25, 45), 0.05)
    assert not plan.reachable and len(plan.path) == 0


def test_steer():
    p = Pose2D.identity()  # looks along -Z
    assert heading_to(p.xz, p.yaw, np.array([0.0, -1.0])) == pytest.approx(0.0)
    assert steer(p.xz, p.yaw, np.array([0.0, -1.0]), True) == Action.MOVE_FORWARD
    assert steer(p.xz, p.yaw, np.array([-1.0, -1.0]), True) == Action.TURN_LEFT  # -X is to the left
    assert steer(p.xz, p.yaw, np.array([1.0, -1.0]), True) == Action.TURN_RIGHT
    assert steer(p.xz, p.yaw, np.array([0.0, -1.0]), False) != Action.MOVE_FORWARD
