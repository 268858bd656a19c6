"""The viewer with the REAL RNR-Map navigation agent (shipped weights, default scene): every agent panel is filled
from the agent's own state, the timeline replays it, and the noise / ablation switches and "make this query the
goal" rebuild the right real agent. One app is shared by the module (built once, ~3 s; 42 steps, ~4 s)."""

import math
from collections.abc import Iterator

import numpy as np
import pytest

from rnr_viz.viewer import scene_nodes
from rnr_viz.viewer.app import DEFAULT_SCENE, AppConfig, build_app
from rnr_viz.viewer.controller import RnrVizApp
from rnr_viz.viewer.panel_images import OCC_FREE, OCC_OCCUPIED

from viewertools import click, record_notifications

STEPS = 42
"""The agent spins for 36 steps (a look-around), then builds its graph and plans: 42 steps show everything."""
SPIN_STEP = 10
"""A step inside the look-around (no graph, no heatmap yet)."""


@pytest.fixture(scope="module")
def real_app(tmp_path_factory: pytest.TempPathFactory) -> Iterator[RnrVizApp]:
    a = build_app(AppConfig(port=0, seed=0, agent="rnr", episodes=tmp_path_factory.mktemp("ep") / "none.json.gz"))
    record_notifications(a)
    for _ in range(STEPS):
        a.step_once()
    yield a
    a.stop()


def test_default_app_runs_the_real_rnr_agent(real_app: RnrVizApp) -> None:
    from rnr_viz.navigation.agent import RNRNavAgent

    s = real_app.state.session
    assert DEFAULT_SCENE.is_file() and AppConfig().agent == "rnr"
    assert s.agent_name == "rnr" and isinstance(s.agent, RNRNavAgent) and s.agent.latent_score_fn is not None
    assert real_app.state.step == STEPS and not s.done
    # the shipped F_stop runs every step with its calibrated gate, and the panel's number is its output
    assert s.agent.stop_prob_fn is not None and 0.0 < s.agent.stop_prob_fn.threshold < 0.5
    assert s.agent.view.stop_prob is not None and 0.0 <= s.agent.view.stop_prob <= 1.0


def test_record_holds_the_agents_own_state(real_app: RnrVizApp) -> None:
    s = real_app.state.session
    agent, rec = s.agent, real_app.state.live
    # PCA of the agent's own RNR-Map (the viewer adopted it instead of building its own)
    assert s.mapper.state is agent.view.map_state
    observed = agent.view.map_state.counts.numpy() > 0
    assert observed.sum() > 100 and np.array_equal(rec.pca.any(-1), observed)
    # nav F_loc heatmap over the same map cells
    assert rec.heatmap is not None and rec.heatmap.shape == rec.pca.shape[:2]
    assert np.isfinite(rec.heatmap).all() and rec.heatmap.max() > 0
    # Voronoi graph with scores, the chosen node and the planned path, in the world frame
    plan = rec.plan
    assert plan is not None and plan.nodes_xz is not None and len(plan.nodes_xz) >= 3
    assert plan.edges is not None and len(plan.edges) >= 2 and plan.scores.shape == (len(plan.nodes_xz),)
    assert plan.chosen is not None and plan.path_xz is not None and len(plan.path_xz) >= 2
    T = s.mapper.T_world_map
    np.testing.assert_allclose(plan.nodes_xz, T.apply(agent.view.nodes_xz))
    assert np.linalg.norm(plan.path_xz[0] - rec.gt_pose.xz) < 0.6  # the path starts at the agent
    g = real_app.state.sim.nav_grid
    for xz in plan.nodes_xz:  # graph nodes lie on the agent's free space, in the world frame of the nav grid
        c, r = np.floor((xz - g.origin_xz) / g.res).astype(int)
        assert (rec.occupancy[r - 1:r + 2, c - 1:c + 2] == OCC_FREE).any(), xz
    # estimated pose: noise off, so the agent's dead-reckoned estimate equals the ground truth at every record
    errs = [math.dist(r.est_pose.xz, r.gt_pose.xz) for r in s.recording.records]
    assert max(errs) < 1e-6 and rec.est_pose is not None
    # occupancy map, status and per-module timings
    assert rec.occupancy is not None and rec.occupancy.shape == real_app.state.sim.nav_grid.navigable.shape
    assert (rec.occupancy == OCC_FREE).sum() > 100 and (rec.occupancy == OCC_OCCUPIED).sum() > 10
    assert rec.agent_status is not None and rec.agent_status.split(" · ")[0] in ("explore", "last_mile", "recover")
    for k in ("agent_ms", "sim_ms", "pca_ms", "pose_ms", "mapping_ms", "occupancy_ms", "planning_ms"):
        assert rec.timings_ms.get(k, -1) >= 0, k
    assert any("localization_ms" in r.timings_ms for r in s.recording.records)  # F_loc ran at the graph builds


def test_real_agent_recording_round_trips(real_app: RnrVizApp) -> None:
    from rnr_viz.viewer.records import Recording

    rec = real_app.state.session.recording
    data = rec.to_bytes()
    back = Recording.from_bytes(data)
    a, b = rec.records[-1], back.records[-1]
    np.testing.assert_allclose(b.plan.nodes_xz, a.plan.nodes_xz)
    assert b.plan.chosen == a.plan.chosen and b.agent_status == a.agent_status and b.est_pose == a.est_pose
    np.testing.assert_allclose(b.heatmap, a.heatmap, atol=1e-3)
    assert np.array_equal(b.occupancy, a.occupancy)
    n_occ = sum(1 for k in np.load(__import__("io").BytesIO(data)).files if k.startswith("occ_"))
    assert 1 <= n_occ < len(rec.records) - 30  # each distinct occupancy map stored once


def test_panels_and_3d_nodes_show_the_agent(real_app: RnrVizApp) -> None:
    handles = real_app.server.scene._handle_from_node_name
    for name in (*scene_nodes.PLAN_NODES, scene_nodes.ESTIMATED_PATH, scene_nodes.MAP_HEATMAP, scene_nodes.MAP_LATENT):
        assert name in handles, name
    imgs = real_app.images
    assert imgs.heatmap.visible and imgs.heatmap.image.std() > 0
    rec = real_app.state.live
    no_occ = real_app.plan_canvas.draw([], rec.gt_pose, None, None)
    assert imgs.plan.image.shape == no_occ.shape and np.abs(imgs.plan.image.astype(int) - no_occ).mean() > 5
    text = real_app.stats.numbers.content
    assert "**rnr**" in text and "agent: " in text and "agent modules (Hz):" in text and "mapping" in text
    assert real_app.state.session.hz["step_ms"] > 0.5  # the whole tick, not the sum of nested module timings
    loop_hz = real_app.state.session.hz["step_ms"]
    assert loop_hz <= 1.5 * real_app.state.session.hz["agent_ms"]


def test_timeline_shows_a_past_step_of_the_real_agent(real_app: RnrVizApp) -> None:
    live_pca, live_plan = real_app.images.pca.image.copy(), real_app.images.plan.image.copy()
    handles = real_app.server.scene._handle_from_node_name
    real_app.show_step(SPIN_STEP)
    past = real_app.state.shown
    assert past.step == SPIN_STEP and past.plan is None and past.heatmap is None
    assert not np.array_equal(real_app.images.pca.image, live_pca)
    assert not np.array_equal(real_app.images.plan.image, live_plan)
    assert not real_app.images.heatmap.visible
    assert f"{scene_nodes.PLAN_GRAPH}/nodes" not in handles and scene_nodes.PLAN_PATH not in handles
    real_app.show_step(STEPS)  # an exploring step: its graph comes back
    assert f"{scene_nodes.PLAN_GRAPH}/nodes" in handles and real_app.images.heatmap.visible
    real_app.show_step(None)
    assert real_app.state.view_index is None


def test_query_as_goal_restarts_the_real_agent(real_app: RnrVizApp) -> None:
    st = real_app.state
    goal = st.session.episode.goal
    real_app.query.click_capture.value = True
    origin = np.array([goal.x, st.scene.floor_y + 3.0, goal.z + 0.05])  # steep ray, yaw 0 (looking -Z)
    real_app.on_scene_click(_Click(origin, np.array([goal.x, st.scene.floor_y, goal.z]) - origin))
    real_app.query.click_capture.value = False
    assert st.query.pose_world is not None and st.query.image.depth is not None
    click(real_app.query.as_goal)
    s = st.session
    assert s.episode.episode_id == "query_goal" and s.agent_name == "rnr" and st.step == 0
    real_app.step_once()
    assert np.array_equal(s.recording.goal_rgb, st.query.image.rgb)
    assert s.agent.view.step == 1 and s.agent.query.latents.shape[0] == s.agent.view.map_state.latents.shape[0]


def test_noise_and_ablation_switches_rebuild_real_variants(real_app: RnrVizApp) -> None:
    panel, s = real_app.episode_panel, real_app.state.session
    panel.actuation_noise.value = True
    panel.odometry_noise.value = True
    assert real_app.state.sim.noise == (True, True) and s.agent_name == "rnr" and s.agent.tracker is not None
    assert real_app.state.step == 0 and any(n[0] == "Agent rebuilt" for n in real_app.notifications)
    for _ in range(3):
        real_app.step_once()
    assert all(r.est_pose is not None for r in s.recording.records)
    panel.ablations["latent_score"].value = False
    assert s.agent_name == "rnr_no_latent" and s.agent.cfg.exploration.mode == "exploration"
    assert s.agent.tracker is not None
    panel.ablations["latent_score"].value = True
    panel.ablations["tracking"].value = False
    assert s.agent_name == "rnr_no_track" and s.agent.tracker is None and s.agent.cfg.exploration.mode == "both"
    panel.ablations["tracking"].value = True
    assert s.agent_name == "rnr" and s.agent.tracker is not None
    panel.actuation_noise.value = False
    panel.odometry_noise.value = False
    assert s.agent_name == "rnr" and s.agent.tracker is None  # F_track runs only under noise


class _Click:
    def __init__(self, origin, direction):
        self.ray_origin, self.ray_direction, self.client = tuple(origin), tuple(direction), None
