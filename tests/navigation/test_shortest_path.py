"""The shortest-path follower on a synthetic L-shaped corridor with the sliding simulator."""

import math

import numpy as np
import pytest

from rnr_viz.geometry.transforms import Pose2D
from rnr_viz.navigation.shortest_path import (
    FollowerConfig,
    ShortestPathFollower,
    field_value,
    segment_is_free,
    yaw_towards,
)
from rnr_viz.scene.simulator import Simulator
from rnr_viz.scene.types import Action, SceneMesh


def _l_mesh() -> SceneMesh:
    """A 6 x 6 m room whose upper-right 4.8 x 4.8 m block is solid: an L-shaped corridor 1.2 m wide."""
    def quad(a, b, c, d):
        return [[a, b, c], [a, c, d]]

    x0, z0, x1, z1, h = 1.2, 0.0, 6.0, 4.8, 2.5  # the solid block: no floor under it, walls on its two inner sides
    tris = quad([0, 0, 0], [x0, 0, 0], [x0, 0, 6], [0, 0, 6]) + quad([x0, 0, z1], [6, 0, z1], [6, 0, 6], [x0, 0, 6])
    tris += quad([x0, 0, z1], [x1, 0, z1], [x1, h, z1], [x0, h, z1])
    tris += quad([x0, 0, z0], [x0, 0, z1], [x0, h, z1], [x0, h, z0])
    for a, b in (([0, 0, 0], [6, 0, 0]), ([6, 0, 0], [6, 0, 6]), ([6, 0, 6], [0, 0, 6]), ([0, 0, 6], [0, 0, 0])):
        tris += quad(a, b, [b[0], h, b[2]], [a[0], h, a[2]])
    tri = np.array(tris, np.float32)
    n = len(tri)
    return SceneMesh(vertices=tri.reshape(-1, 3), faces=np.arange(3 * n, dtype=np.int32).reshape(-1, 3),
                     face_uv=np.zeros((n, 3, 2), np.float32), face_texture=-np.ones(n, np.int32),
                     face_color=np.full((n, 3), 0.5, np.float32), textures=np.zeros((0, 4, 4, 3), np.uint8))


@pytest.fixture(scope="module")
def sim() -> Simulator:
    return Simulator(_l_mesh(), render=False)


def _follow(sim, follower, start, max_steps=300):
    sim.reset(start)
    actions = []
    for _ in range(max_steps):
        a = follower.next_action(sim.pose)
        actions.append(a)
        if a == Action.STOP:
            break
        sim.step(a)
    return actions


@pytest.mark.parametrize("yaw", [0.0, 1.5, math.pi, -2.0])
def test_follower_goes_round_the_corner(sim, yaw: float) -> None:
    start, goal = Pose2D(0.6, 0.5, yaw), np.array([5.5, 5.4])
    f = ShortestPathFollower(sim.nav_grid, goal, FollowerConfig(goal_radius=0.05))
    d0 = f.distance(start.xz)
    assert d0 > np.linalg.norm(goal - start.xz) + 0.5  # the corner makes it a detour
    actions = _follow(sim, f, start)
    assert actions[-1] == Action.STOP
    assert f.distance(sim.pose.xz) < 0.125 + 1e-6
    forward = actions.count(Action.MOVE_FORWARD)
    assert forward <= math.ceil(d0 / 0.25) + 3  # no wasted forward steps
    # one initial alignment (<= 18 turns), the corner (~9) and heading corrections (10-deg turns cannot hit every
    # heading, so the agent drifts up to 5 deg and corrects: at most one turn per forward step)
    assert len(actions) - forward - 1 <= 18 + 9 + forward


def test_stops_at_the_goal_and_faces_the_carrot(sim) -> None:
    f = ShortestPathFollower(sim.nav_grid, np.array([0.6, 3.0]), FollowerConfig(goal_radius=0.3))
    assert f.next_action(Pose2D(0.6, 2.9, 0.0)) == Action.STOP
    f.reset()
    # goal straight behind the agent (+Z): turn rather than walk away
    assert f.next_action(Pose2D(0.6, 1.0, 0.0)) in (Action.TURN_LEFT, Action.TURN_RIGHT)
    f.reset()
    assert f.next_action(Pose2D(0.6, 1.0, math.pi)) == Action.MOVE_FORWARD


def test_helpers(sim) -> None:
    grid = sim.nav_grid
    assert yaw_towards(np.zeros(2), np.array([0.0, -1.0])) == pytest.approx(0.0)
    assert yaw_towards(np.zeros(2), np.array([-1.0, 0.0])) == pytest.approx(math.pi / 2)
    assert segment_is_free(grid, np.array([0.6, 0.5]), np.array([0.6, 5.0]))
    assert not segment_is_free(grid, np.array([0.6, 0.5]), np.array([5.0, 0.5]))
    # a linear field is reproduced exactly between cell centres
    rr, cc = np.mgrid[: grid.shape[0], : grid.shape[1]]
    lin = (grid.origin_xz[0] + (cc + 0.5) * grid.res).astype(np.float64)
    assert field_value(grid, lin, np.array([2.013, 3.3])) == pytest.approx(2.013)
    with pytest.raises(ValueError, match="unreachable"):
        ShortestPathFollower(grid, np.zeros(2), field=np.full(grid.shape, np.inf))
