"""The shared episode loop, the reference agents and the per-split table."""

import numpy as np
import pytest
from _scenes import FakeSim, two_room_mesh

from rnr_viz.geometry.transforms import Pose2D
from rnr_viz.scene.navigability import build_nav_grid
from rnr_viz.scene.simulator import Simulator
from rnr_viz.scene.types import Action
from rnr_viz.tasks.agents import GroundTruthStopper, OracleAgent, RandomAgent, RandomConfig
from rnr_viz.tasks.episodes import Episode, generate_episodes
from rnr_viz.tasks.measures import default_measures
from rnr_viz.tasks.runner import evaluate, results_table, run_episode, step_episode, wilson_interval

EPISODE = Episode("e1", "two_rooms.glb", Pose2D(1.0, 1.0, 0.0), Pose2D(6.5, 3.0, 1.0), 0.0, 6.4, 5.85,
                  "curved", "hard")


class Scripted:
    def __init__(self, actions: list[Action]) -> None:
        self.actions = list(actions)
        self.goal_shape = None

    def reset(self, episode, goal_rgb, goal_depth) -> None:
        self.goal_shape = goal_rgb.shape
        self.i = 0

    def act(self, obs) -> Action:
        a = self.actions[self.i]
        self.i += 1
        return a


class CountingSim(FakeSim):
    def __init__(self, grid) -> None:
        super().__init__(grid)
        self.step_calls = 0

    def step(self, action):
        self.step_calls += 1
        return super().step(action)


@pytest.fixture(scope="module")
def grid():
    return build_nav_grid(two_room_mesh())


def test_one_record_per_action_until_stop(grid) -> None:
    sim, agent = CountingSim(grid), Scripted([Action.MOVE_FORWARD, Action.TURN_LEFT, Action.STOP, Action.STOP])
    recs = list(step_episode(sim, agent, EPISODE, default_measures()))
    assert [r.step for r in recs] == [1, 2, 3]
    assert [r.action for r in recs] == [Action.MOVE_FORWARD, Action.TURN_LEFT, Action.STOP]
    assert [r.done for r in recs] == [False, False, True]
    assert sim.step_calls == 2  # STOP does not move the agent
    assert recs[0].measures["path_length"] == pytest.approx(0.25) and recs[-1].measures["steps"] == 3
    assert agent.goal_shape == (4, 4, 3)


def test_step_limit(grid) -> None:
    recs = list(step_episode(FakeSim(grid), RandomAgent(RandomConfig(p_stop=0.0)), EPISODE, default_measures(max_steps=7), max_steps=7))
    assert len(recs) == 7 and recs[-1].done and all(r.action != Action.STOP for r in recs)
    assert recs[-1].measures["success_nrns"] == 0.0
    res = run_episode(FakeSim(grid), RandomAgent(RandomConfig(p_stop=0.0)), EPISODE, max_steps=7)
    assert res.steps == 7 and not res.stopped and res.success_habitat == 0.0


def test_random_agent_is_seeded_and_forward_biased() -> None:
    a, b = RandomAgent(RandomConfig(seed=3, p_stop=0.0)), RandomAgent(RandomConfig(seed=3, p_stop=0.0))
    a.reset(EPISODE, None, None)
    b.reset(EPISODE, None, None)
    xs = [a.act(None) for _ in range(3000)]
    assert xs == [b.act(None) for _ in range(3000)]
    assert Action.STOP not in xs
    assert np.mean([x == Action.MOVE_FORWARD for x in xs]) == pytest.approx(0.6, abs=0.03)
    with pytest.raises(RuntimeError, match="before reset"):
        RandomAgent().act(None)
    c = RandomAgent(RandomConfig(seed=3, p_stop=0.05))
    c.reset(EPISODE, None, None)
    assert np.mean([c.act(None) == Action.STOP for _ in range(4000)]) == pytest.approx(0.05, abs=0.01)


def test_oracle_succeeds_with_sliding_simulator() -> None:
    sim = Simulator(two_room_mesh(), render=False)
    eps = generate_episodes(sim, "two_rooms.glb", np.random.default_rng(1), 2, 200)
    results = [run_episode(sim, OracleAgent(sim), e) for e in eps]
    assert len(results) == 12
    assert all(r.success_nrns == 1.0 and r.success_habitat == 1.0 and r.stopped for r in results)
    assert all(0.9 <= r.spl_habitat <= 1.0 for r in results), [r.spl_habitat for r in results]
    summary = evaluate(results)
    assert summary["overall"]["n"] == 12 and summary["straight_overall"]["n"] == 6
    table = results_table(results)
    assert "curved_hard" in table and "overall" in table and "100.0" in table


def test_ground_truth_stopper_stops_near_the_goal_and_vetoes_false_stops() -> None:
    """The "GT Stopper" diagnostic: an agent that STOPs at once is vetoed (its STOP becomes a turn) until it is near
    the goal; wrapped around the oracle with its own STOP removed it still succeeds, stopping within 0.9 m."""
    sim = Simulator(two_room_mesh(), render=False)
    ep = generate_episodes(sim, "two_rooms.glb", np.random.default_rng(1), 1, 200)[0]
    eager = GroundTruthStopper(Scripted([Action.STOP] * 5), sim)
    recs = list(step_episode(sim, eager, ep, default_measures(max_steps=5), max_steps=5))
    assert all(r.action == Action.TURN_LEFT for r in recs)  # never stopped far from the goal
    oracle = GroundTruthStopper(OracleAgent(sim), sim)
    res = run_episode(sim, oracle, ep)
    assert res.stopped and res.success_habitat == 1.0
    assert sim.geodesic_distance(sim.pose.xz, ep.goal.xz) <= 0.9 + 1e-6


def test_wilson_interval() -> None:
    lo, hi = wilson_interval(50, 100)
    assert (lo, hi) == pytest.approx((0.4038, 0.5962), abs=1e-4)
    assert wilson_interval(0, 10)[0] == 0.0 and wilson_interval(10, 10)[1] == pytest.approx(1.0)
    assert wilson_interval(0, 0) == (0.0, 1.0)
