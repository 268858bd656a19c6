"""Fast-marching point navigation: shortest path around an obstacle, unreachable goals, steering."""

import math

import numpy as np
import pytest

from rnr_viz.geometry.transforms import Pose2D
from rnr_viz.navigation.occupancy import FREE, OCCUPIED, UNSEEN
from rnr_viz.navigation.planner import (PlannerConfig, descend, heading_to, line_free, path_length, plan_path, steer,
                                        turn_towards)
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


def test_turn_towards_does_not_undo_the_last_turn():
    d = math.radians
    assert turn_towards(d(3.0)) is None
    assert turn_towards(d(6.0)) == Action.TURN_LEFT
    assert turn_towards(d(-6.0)) == Action.TURN_RIGHT
    assert turn_towards(d(6.0), Action.TURN_LEFT) == Action.TURN_LEFT  # the same way on: no reversal
    assert turn_towards(d(-6.0), Action.TURN_LEFT) is None  # just crossed the heading: do not turn back
    assert turn_towards(d(6.0), Action.TURN_RIGHT) is None
    assert turn_towards(d(-12.0), Action.TURN_LEFT) == Action.TURN_RIGHT  # more than a turn off: turn back
    assert turn_towards(d(-6.0), Action.MOVE_FORWARD) == Action.TURN_RIGHT
    p = Pose2D.identity()  # looks along -Z; the target 6 deg to the right, right after a left turn: step forward
    target = np.array([math.sin(d(6.0)), -math.cos(d(6.0))])
    assert steer(p.xz, p.yaw, target, True, last_action=Action.TURN_LEFT) == Action.MOVE_FORWARD
    assert steer(p.xz, p.yaw, target, True) == Action.TURN_RIGHT


def test_turning_to_a_heading_with_noisy_11_degree_turns_settles():
    """The ANS actuation noise turns ~11.2 deg per action: from a 5.5 deg error the plain 5 deg tolerance flips the
    error's sign with every turn (a left-right cycle on the spot); not turning back ends it after one turn."""
    turn = {Action.TURN_LEFT: math.radians(11.2), Action.TURN_RIGHT: -math.radians(11.2)}

    def turns_to_settle(use_last: bool, err: float = math.radians(5.5), limit: int = 50) -> int:
        last = None
        for n in range(limit):
            a = turn_towards(err, last if use_last else None)
            if a is None:
                return n
            err -= turn[a]
            last = a
        return limit

    assert turns_to_settle(use_last=False) == 50  # the cycle
    assert turns_to_settle(use_last=True) == 1


def test_descend_escapes_from_inside_an_inflated_obstacle():
    """An agent standing inside the inflation of a wall (a noisy pose, a narrow passage) has no arrival time at its
    own cell: without an escape radius there is no path; with one the path starts there, steps to the nearest
    reachable cell and then descends to the source."""
    st = np.full((40, 40), FREE, np.uint8)
    st[:, 20] = OCCUPIED  # a wall; inflation 0.15 m = 3 cells either side
    cfg = PlannerConfig(wall_margin=0.0)
    plan = plan_path(st, (20, 5), (20, 5), 0.05, cfg)
    start = (20, 19)  # next to the wall: inside its inflation (reachable from column 17 on)
    assert not np.isfinite(plan.field[start])
    assert len(descend(plan.field, start)) == 0
    assert len(descend(plan.field, start, escape_cells=1)) == 0  # the nearest reachable cell is 2 cells away
    path = descend(plan.field, start, escape_cells=5)
    assert tuple(path[0]) == start and tuple(path[1]) == (20, 17)  # the nearest reachable cell, on the free side
    assert tuple(path[-1]) == (20, 5) and np.isfinite(plan.field[tuple(path[1:].astype(int).T)]).all()
    # a reachable start is unchanged by the radius
    assert np.array_equal(descend(plan.field, (20, 12), escape_cells=5), descend(plan.field, (20, 12)))
