"""Measures computed by hand on a scripted 3-action path in an open room."""

import math

import pytest

from rnr_viz.geometry.transforms import Pose2D
from rnr_viz.scene.boxroom import make_box_room
from rnr_viz.scene.navigability import build_nav_grid
from rnr_viz.scene.types import Action
from rnr_viz.tasks.episodes import Episode
from rnr_viz.tasks.measures import (
    SPL,
    DistanceToGoal,
    MinDistanceToGoal,
    PathLength,
    SoftSPL,
    StepCount,
    SuccessHabitat,
    SuccessNRNS,
    default_measures,
)


class ScriptedSim:
    """Replays a fixed list of poses, one per action."""

    def __init__(self, poses: list[Pose2D]) -> None:
        self.nav_grid = build_nav_grid(make_box_room(obstacle=None))
        self.poses, self.i = poses, 0

    @property
    def pose(self) -> Pose2D:
        return self.poses[self.i]

    def advance(self) -> None:
        self.i += 1


START, GOAL = Pose2D(1.0, 1.0, 0.0), Pose2D(1.0, 2.0, 0.0)
# action 1 moves 1.0 m to (1.6, 1.8), action 2 moves 0.6 m to (1.0, 1.8), action 3 is STOP: p = 1.6 m, d_T = 0.2 m
POSES = [START, Pose2D(1.6, 1.8, 0.0), Pose2D(1.0, 1.8, 0.0), Pose2D(1.0, 1.8, 0.0)]
ACTIONS = [Action.MOVE_FORWARD, Action.MOVE_FORWARD, Action.STOP]
EPISODE = Episode("e", "room.glb", START, GOAL, 0.0, 1.0, 1.0, "straight", "easy")


def _run(actions=ACTIONS, max_steps: int = 500, poses=POSES):
    sim = ScriptedSim(poses)
    ms = default_measures(max_steps=max_steps)
    ms.reset(EPISODE, sim)
    history = [ms.values()]
    for a in actions:
        sim.advance()
        ms.update(sim, a)
        history.append(ms.values())
    return history


def test_spl_and_soft_spl_by_hand() -> None:
    h = _run()
    start, end = h[0], h[-1]
    assert start["distance_to_goal"] == pytest.approx(1.0, abs=0.01)  # open room: geodesic = Euclidean
    assert start["path_length"] == 0.0 and start["success_habitat"] == 0.0
    assert [v["path_length"] for v in h] == pytest.approx([0.0, 1.0, 1.6, 1.6])
    assert end["steps"] == 3
    assert end["euclidean_distance_to_goal"] == pytest.approx(0.2)
    assert end["success_nrns"] == 1.0 and end["success_habitat"] == 1.0
    assert end["spl_nrns"] == pytest.approx(1.0 / 1.6) and end["spl_habitat"] == pytest.approx(1.0 / 1.6)
    # soft-SPL = (1 - d_T / d_0) * l / max(l, p) = (1 - 0.2 / 1.0) / 1.6 = 0.5
    assert end["soft_spl"] == pytest.approx(0.5, abs=0.01)


def test_habitat_needs_stop_and_nrns_needs_step_limit() -> None:
    h = _run([Action.MOVE_FORWARD, Action.MOVE_FORWARD, Action.MOVE_FORWARD])
    assert h[-1]["success_habitat"] == 0.0 and h[-1]["success_nrns"] == 1.0
    assert h[0]["euclidean_distance_to_goal"] == 1.0 and h[0]["success_nrns"] == 1.0  # the 1.0 m radius is inclusive
    h = _run(max_steps=3)
    assert h[-1]["success_nrns"] == 0.0 and h[-1]["spl_nrns"] == 0.0 and h[-1]["success_habitat"] == 1.0


def test_call_order_and_dependency_checks() -> None:
    geo, euc = DistanceToGoal(True), DistanceToGoal(False)
    with pytest.raises(RuntimeError, match="before reset"):
        geo.update(ScriptedSim(POSES), Action.STOP)
    with pytest.raises(RuntimeError, match="before reset"):
        _ = PathLength().value
    with pytest.raises(ValueError, match="Euclidean"):
        SuccessNRNS(geo, StepCount())
    with pytest.raises(ValueError, match="geodesic"):
        SuccessHabitat(euc)
    assert SPL(SuccessHabitat(geo), PathLength()).name == "spl_habitat"
    assert SoftSPL(geo, PathLength()).name == "soft_spl"
    assert math.isnan(geo.initial)


def test_min_distance_keeps_the_closest_approach() -> None:
    # passes 0.2 m from the goal at (1.0, 2.0), then walks 0.8 m away from it
    poses = [START, Pose2D(1.0, 1.8, 0.0), Pose2D(1.0, 1.2, 0.0), Pose2D(1.0, 1.2, 0.0)]
    h = _run([Action.MOVE_FORWARD, Action.MOVE_FORWARD, Action.MOVE_FORWARD], poses=poses)
    assert [v["euclidean_distance_to_goal"] for v in h] == pytest.approx([1.0, 0.2, 0.8, 0.8])
    assert [v["min_euclidean_distance_to_goal"] for v in h] == pytest.approx([1.0, 0.2, 0.2, 0.2])
    assert MinDistanceToGoal(DistanceToGoal(True)).name == "min_distance_to_goal"
    with pytest.raises(RuntimeError, match="before reset"):
        MinDistanceToGoal(DistanceToGoal(False)).update(ScriptedSim(poses), Action.STOP)
