"""The viewer reads an agent's internal state (AgentView: map, heatmap, graph, path, tracked pose) and its ablation
variants; a fake planning agent registered in the evaluation registry drives the whole app path."""

from types import SimpleNamespace

import numpy as np
import pytest

from rnr_viz import eval as rnr_eval
from rnr_viz.geometry.transforms import Pose2D
from rnr_viz.scene.types import Action
from rnr_viz.viewer import scene_nodes
from rnr_viz.viewer.agents import ablation_variant, read_agent_view, supported_ablations


class PlanningAgent:
    """Turns left forever and exposes an AgentView-like state in the map frame."""

    def __init__(self, model) -> None:
        self.model = model
        self.view = SimpleNamespace(map_state=None)

    def reset(self, episode, goal_rgb, goal_depth) -> None:
        self.t = 0

    def act(self, obs) -> Action:
        self.t += 1
        heat = np.zeros((128, 128), np.float32)
        heat[60, 70] = 1.0
        self.view = SimpleNamespace(
            map_state=self.model.new_map(), heatmap=heat, pose=Pose2D(0.1 * self.t, 0.0, 0.0),
            nodes_xz=np.array([[0.0, 0.0], [1.0, 0.0], [1.0, -1.0]]), edges=[(0, 1), (1, 2)],
            scores={"total": np.array([0.1, 0.5, 0.9])}, target_xz=np.array([1.0, -1.0]),
            path_xz=np.array([[0.0, 0.0], [1.0, 0.0], [1.0, -1.0]]), stop_prob=0.25, timings_ms={"planning": 2.0})
        return Action.TURN_LEFT


def test_read_agent_view_converts_map_frame_to_world() -> None:
    T = Pose2D(2.0, 3.0, np.pi / 2)
    view = SimpleNamespace(pose=Pose2D(0.0, -1.0, 0.0), nodes_xz=np.array([[0.0, -1.0]]), edges=[],
                           scores={"total": np.array([1.0])}, target_xz=np.array([0.0, -1.0]),
                           path_xz=np.zeros((0, 2)), timings_ms={"a": 1.5})
    d = read_agent_view(SimpleNamespace(view=view), T)
    expected = T.apply(np.array([0.0, -1.0]))  # one metre ahead of the anchor, which faces -X at yaw 90 deg
    np.testing.assert_allclose(d.est_pose.xz, expected)
    np.testing.assert_allclose(d.plan.nodes_xz[0], expected)
    assert d.plan.chosen == 0 and d.plan.path_xz is None and d.timings_ms == {"a": 1.5}
    assert read_agent_view(SimpleNamespace(), T) is None


def test_ablation_variants() -> None:
    assert supported_ablations("oracle") == {}
    assert supported_ablations("rnr_no_track") == {"latent_score": True, "tracking": False}
    assert ablation_variant("rnr", "latent_score", False) == "rnr_no_latent"
    assert ablation_variant("rnr_no_latent", "latent_score", True) == "rnr"
    assert ablation_variant("rnr_no_latent", "tracking", False) is None  # both off: not registered


def test_app_shows_a_planning_agents_state(app, monkeypatch: pytest.MonkeyPatch) -> None:
    model = app.state.session.mapper.model
    monkeypatch.setitem(rnr_eval.AGENTS, "planner_fake", rnr_eval.AgentSpec(lambda sim, cfg: PlanningAgent(model),
                                                                            needs_images=True))
    app.select_agent("planner_fake")
    app.step_once()
    app.step_once()
    rec = app.state.live
    T = app.state.session.mapper.T_world_map
    np.testing.assert_allclose(rec.est_pose.xz, T.apply(np.array([0.2, 0.0])))
    assert rec.plan is not None and rec.plan.chosen == 2 and rec.stop_prob == 0.25
    assert rec.heatmap is not None and rec.timings_ms["planning_ms"] == 2.0
    handles = app.server.scene._handle_from_node_name
    for name in (f"{scene_nodes.PLAN_GRAPH}/nodes", f"{scene_nodes.PLAN_GRAPH}/chosen", scene_nodes.PLAN_PATH,
                 scene_nodes.ESTIMATED_PATH, scene_nodes.MAP_HEATMAP):
        assert name in handles, name
    assert app.images.heatmap.visible
    assert "stop p 0.25" in app.stats.numbers.content
