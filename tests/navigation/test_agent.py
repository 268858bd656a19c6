"""The RNR-Map navigation agent end to end in the box room (random-init RNR-Map, no F_loc), and its F_stop gate."""

import numpy as np
import pytest
import torch

from rnr_viz.geometry.transforms import Pose2D
from rnr_viz.model.rnr_map import RNRMap
from rnr_viz.model.stopper import Stopper
from rnr_viz.navigation.agent import NavAgentConfig, RNRNavAgent
from rnr_viz.navigation.parts import stop_prob_from_stopper
from rnr_viz.scene.types import Action
from rnr_viz.tasks.episodes import make_episode
from rnr_viz.tasks.measures import default_measures
from rnr_viz.tasks.runner import run_episode, step_episode


@pytest.fixture(scope="module")
def setup():
    from rnr_viz.scene.boxroom import make_box_room
    from rnr_viz.scene.simulator import SimConfig, Simulator

    torch.set_num_threads(1)
    sim = Simulator(make_box_room(), SimConfig())
    start, goal = Pose2D(3.0, 4.3, 0.0), Pose2D(2.0, 1.9, 0.0)  # goal 2.6 m ahead-left, visible from the start
    ep = make_episode("box_0", "box", start, goal, 0.0, sim.geodesic_distance(start.xz, goal.xz))
    torch.manual_seed(0)
    return sim, ep, RNRMap().eval()


def test_episode_reaches_goal(setup):
    """The whole loop (look-around, graph exploration, planning, F_stop, STOP) with a stub F_stop that fires within
    0.9 m of the goal (test-only, privileged); the real F_stop path and the last mile are tested separately."""
    sim, ep, model = setup

    def stub_stop(m, pose, q) -> float:
        return float(np.linalg.norm(sim.pose.xz - ep.goal.xz) < 0.9)

    agent = RNRNavAgent(model, NavAgentConfig(spin_steps=12, fstop_stop_prob=0.9, fstop_stop_steps=1),
                        stop_prob_fn=stub_stop)
    res = run_episode(sim, agent, ep, max_steps=200)
    assert res.stopped and res.success_habitat == 1.0 and res.success_nrns == 1.0
    v = agent.view
    assert v.mode == "stop" and res.path_length > 1.0
    assert {"mapping", "occupancy", "stopper", "total"} <= set(v.timings_ms)
    assert len(v.nodes_xz) > 0 and len(v.scores["total"]) == len(v.nodes_xz)
    assert v.occupancy_cell == 0.05 and float(v.map_state.counts.sum()) > 0


def test_fstop_gate_and_view(setup):
    sim, ep, model = setup
    closed = RNRNavAgent(model, NavAgentConfig(spin_steps=4), stop_prob_fn=lambda m, p, q: 0.0)
    recs = list(step_episode(sim, closed, ep, default_measures(max_steps=15), max_steps=15))
    assert closed.view.last_mile == "inactive" and closed.view.stop_prob == 0.0  # the gate never opened
    assert recs[-1].action != Action.STOP
    real = RNRNavAgent(model, NavAgentConfig(spin_steps=2), stop_prob_fn=stop_prob_from_stopper(Stopper().eval()))
    list(step_episode(sim, real, ep, default_measures(max_steps=6), max_steps=6))
    assert 0.0 <= real.view.stop_prob <= 1.0 and real.view.timings_ms["stopper"] > 0
    assert len(real.view.nodes_xz) >= 0 and real.view.pose.as_array().shape == (3,)


def test_fstop_alone_can_stop(setup):
    sim, ep, model = setup
    agent = RNRNavAgent(model, NavAgentConfig(spin_steps=2, fstop_stop_prob=0.9, fstop_stop_steps=2),
                        stop_prob_fn=lambda m, p, q: 0.95)
    recs = list(step_episode(sim, agent, ep, default_measures(max_steps=10), max_steps=10))
    assert recs[-1].action == Action.STOP and len(recs) == 2


def test_act_before_reset():
    with pytest.raises(RuntimeError):
        RNRNavAgent(RNRMap()).act(None)  # type: ignore[arg-type]
