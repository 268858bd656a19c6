"""Drawing the app state into the 3-D view and the panels (the one place that reads records and writes handles).

``draw_record`` shows one :class:`~rnr_viz.viewer.records.StepRecord` (live or from the timeline): the agent
frustum and body, the three trajectories up to that step, the floor layers, the plan, and every panel image.
Callers hold ``state.lock`` and wrap the call in ``server.atomic()``.
"""

import time
from typing import TYPE_CHECKING

import numpy as np

from rnr_viz.viewer import scene_nodes
from rnr_viz.viewer.colormaps import colorize_depth
from rnr_viz.viewer.panel_images import (
    PlanCanvas, heatmap_rgb, heatmap_rgba, map_panel, pca_rgba, score_colors, upscale,
)
from rnr_viz.viewer.records import StepRecord

if TYPE_CHECKING:
    from rnr_viz.viewer.controller import RnrVizApp

PLOT_PERIOD_S = 0.5
"""The plot is redrawn at most this often while playing."""


def records_until(app: "RnrVizApp", rec: StepRecord) -> list[StepRecord]:
    recs = app.state.session.recording.records if app.state.session.recording else [rec]
    return [r for r in recs if r.step <= rec.step]


def draw_paths(app: "RnrVizApp", recs: list[StepRecord]) -> None:
    st, server = app.state, app.server
    s = st.settings
    y = st.scene.floor_y
    gt = scene_nodes.draw_path(server, scene_nodes.GT_PATH, [r.gt_pose for r in recs], y, scene_nodes.GT_PATH_COLOR)
    gt.visible = s.show_gt_path
    odo = scene_nodes.draw_path(server, scene_nodes.ODOMETRY_PATH, [r.odom_pose for r in recs], y + 0.01,
                                scene_nodes.ODOMETRY_PATH_COLOR)
    odo.visible = s.show_odom_path
    est = [r.est_pose for r in recs if r.est_pose is not None]
    if est:
        h = scene_nodes.draw_path(server, scene_nodes.ESTIMATED_PATH, est, y + 0.02, scene_nodes.ESTIMATED_PATH_COLOR)
        h.visible = s.show_est_path
    else:  # an agent without a tracker: no stale path of an earlier episode
        server.scene.remove_by_name(scene_nodes.ESTIMATED_PATH)


def draw_layers(app: "RnrVizApp", rec: StepRecord) -> None:
    """Floor layers: the latent PCA and the heatmap (the agent's, else the last query's)."""
    st = app.state
    m = st.session.mapper
    cells = rec.pca.shape[0]
    observed = rec.pca.any(-1)
    scene_nodes.draw_floor_layer(app.server, scene_nodes.MAP_LATENT, upscale(pca_rgba(rec.pca, observed), 256),
                                 m.T_world_map, cells, m.model.cfg.map.cell_size, st.scene.floor_y,
                                 st.settings.show_latent_layer)
    heat = current_heatmap(app, rec)
    if heat is not None:
        scene_nodes.draw_floor_layer(app.server, scene_nodes.MAP_HEATMAP, upscale(heatmap_rgba(heat), 256),
                                     m.T_world_map, cells, m.model.cfg.map.cell_size, st.scene.floor_y + 0.005,
                                     st.settings.show_heatmap_layer)
    else:
        app.server.scene.remove_by_name(scene_nodes.MAP_HEATMAP)


def current_heatmap(app: "RnrVizApp", rec: StepRecord) -> np.ndarray | None:
    if rec.heatmap is not None:
        return rec.heatmap
    q = app.state.query.result
    return None if q is None else q.heatmap


def draw_plan(app: "RnrVizApp", rec: StepRecord) -> None:
    st = app.state
    plan = rec.plan
    if plan is None:
        scene_nodes.draw_plan(app.server, None, None, None, None, None, st.scene.floor_y, st.settings.show_plan)
        return
    colors = None if plan.nodes_xz is None else score_colors(plan.scores, len(plan.nodes_xz))
    scene_nodes.draw_plan(app.server, plan.nodes_xz, plan.edges, colors, plan.chosen, plan.path_xz, st.scene.floor_y,
                          st.settings.show_plan)


def draw_panels(app: "RnrVizApp", rec: StepRecord) -> None:
    """Every panel image of ``rec`` (the map render arrives later from the render worker)."""
    st, imgs = app.state, app.images
    depth_rgb = colorize_depth(rec.depth.astype(np.float32), st.settings.depth_max_m)
    cached = app.map_render_for(rec.step)
    imgs.show_observation(rec.rgb, depth_rgb, *(cached if cached is not None else (None, None)))
    imgs.pca.image = map_panel(rec.pca)
    observed = rec.pca.any(-1)
    heat = current_heatmap(app, rec)
    if heat is not None:
        imgs.heatmap.image = heatmap_rgb(heat, observed)
    imgs.heatmap.visible = heat is not None  # shown once something was localized
    ep = st.session.episode
    recs = records_until(app, rec)
    canvas = app.plan_canvas
    paths = [([r.gt_pose for r in recs], scene_nodes.GT_PATH_COLOR),
             ([r.odom_pose for r in recs], scene_nodes.ODOMETRY_PATH_COLOR)]
    est = [r.est_pose for r in recs if r.est_pose is not None]
    if est:
        paths.append((est, scene_nodes.ESTIMATED_PATH_COLOR))
    imgs.plan.image = canvas.draw(paths, rec.gt_pose, None if ep is None else ep.goal, rec.plan, rec.occupancy)


def draw_record(app: "RnrVizApp", rec: StepRecord, full: bool) -> None:
    """Show ``rec`` everywhere; ``full`` also redraws the plot (throttled while playing)."""
    st = app.state
    T_world_cam = st.camera_matrix(rec.gt_pose)
    scene_nodes.update_frustum(app.frustum, T_world_cam, rec.rgb)
    scene_nodes.place_agent_body(app.body, rec.gt_pose, st.scene.floor_y, st.sim.cfg.camera_height)
    recs = records_until(app, rec)
    draw_paths(app, recs)
    draw_layers(app, rec)
    draw_plan(app, rec)
    draw_panels(app, rec)
    app.drive.show(rec)
    app.stats.show_numbers(rec, st.session.summary, st.session.hz, st.session.done, st.session.agent_name)
    now = time.monotonic()
    if full or now - app.last_plot_t >= PLOT_PERIOD_S:
        app.stats.show_plot(recs)
        app.last_plot_t = now
    n = len(st.session.recording.records) if st.session.recording else 1
    app.timeline.show_length(n, st.view_index)
    if app.ceiling_handle is not None:
        app.ceiling_handle.visible = st.settings.show_ceiling


def draw_goal(app: "RnrVizApp") -> None:
    """The goal frustum and image of the current episode."""
    st = app.state
    rec = st.session.recording
    ep = st.session.episode
    if rec is None or ep is None or rec.goal_rgb is None:
        return
    app.images.show_goal(rec.goal_rgb, None if st.query.image is None else st.query.image.rgb)
    scene_nodes.draw_frustum(app.server, scene_nodes.GOAL_FRUSTUM, st.camera_matrix(ep.goal), st.sim.intrinsics,
                             rec.goal_rgb, color=scene_nodes.GOAL_COLOR, scale=0.35)


def make_plan_canvas(app: "RnrVizApp") -> PlanCanvas:
    g = app.state.sim.nav_grid
    return PlanCanvas(g.navigable, g.origin_xz, g.res)
