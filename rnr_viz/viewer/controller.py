"""RnrVizApp: the running viewer, i.e. server + :class:`AppState` + panels + workers, and every user action.

GUI callbacks call one method here; each changes the state under ``state.lock`` and redraws with
:func:`rnr_viz.viewer.draw.draw_record`. A play thread ticks the session at the chosen speed; a render worker draws
the RNR-Map at the agent's pose; one :class:`ClientViewWorker` per browser renders novel views. Bad input of any
kind ends in a notification to the browser that caused it (or all browsers), never in a dead server.
"""

import logging
import threading
import time
from pathlib import Path

import numpy as np
import viser

from rnr_viz.scene.renderer import Renderer
from rnr_viz.scene.types import Action
from rnr_viz.viewer import draw, scene_nodes
from rnr_viz.viewer.agents import MANUAL, supported_ablations
from rnr_viz.viewer.camera import CameraState, viser_to_T_world_cam
from rnr_viz.viewer.colormaps import colorize_depth
from rnr_viz.viewer.localization import QueryLocalizer
from rnr_viz.viewer.mesh_view import scene_to_glbs
from rnr_viz.viewer.panel_images import upscale
from rnr_viz.viewer.panels.drive import build_drive_panel
from rnr_viz.viewer.panels.episode import build_episode_panel
from rnr_viz.viewer.panels.images import build_images_panel, side_by_side
from rnr_viz.viewer.panels.query import build_query_panel
from rnr_viz.viewer.panels.stats import build_stats_panel
from rnr_viz.viewer.panels.timeline import build_timeline_panel
from rnr_viz.viewer.panels.view import build_view_panel
from rnr_viz.viewer.render_worker import ClientViewWorker, LatestJobWorker
from rnr_viz.viewer.scenes import SceneEntry
from rnr_viz.viewer.state import AppState

LOG = logging.getLogger(__name__)
MAP_RENDER_HW = 64
"""Size of the RNR-Map rendering beside the observation (64 x 64: ~0.1 s on this CPU, 128 x 128: ~0.4 s)."""


class RnrVizApp:
    """A running viewer (see module docstring). Built by :func:`rnr_viz.viewer.app.build_app`."""

    from rnr_viz.viewer.actions import (  # noqa: PLC0415 - the action methods live in their own module
        act, export_recording, localize_query, load_recording, on_scene_click, pause, play, query_as_goal, replay,
        restart, reset, select_agent, select_episode, select_scene, set_ablation, set_noise, set_speed, show_step,
        play_step, start_episode, step_once, upload_query,
    )

    def __init__(self, cfg, server: viser.ViserServer, state: AppState, scenes: dict[str, SceneEntry], scene_key: str,
                 localizer: QueryLocalizer | None, localizer_note: str) -> None:
        self.cfg, self.server, self.state = cfg, server, state
        self.scenes, self.scene_key = scenes, scene_key
        self.localizer, self.localizer_note = localizer, localizer_note
        self.last_plot_t = 0.0
        self._map_render: tuple[int, np.ndarray, np.ndarray] | None = None
        self._stopped = threading.Event()
        self._scene_thread: threading.Thread | None = None
        """The scene load in progress (``actions.select_scene``); ``stop`` waits for it."""
        self._clients: dict[int, ClientViewWorker] = {}
        self._client_images: dict[int, viser.GuiImageHandle] = {}
        self._client_images_lock = threading.Lock()
        """Guards ``_client_images``: a novel view finishing as its browser leaves must not write to the closed page."""
        self.gt_renderer = Renderer(state.scene, state.sim.intrinsics)
        self.plan_canvas = draw.make_plan_canvas(self)
        self._draw_scene_mesh()
        self.images = build_images_panel(server)
        with self.images.agent_tab:
            self.stats = build_stats_panel(server)
        self._build_controls()
        self.frustum = scene_nodes.draw_frustum(server, scene_nodes.AGENT_FRUSTUM, np.eye(4), state.sim.intrinsics, None)
        self.body = scene_nodes.draw_agent_body(server, state.sim.cfg.agent_radius, state.sim.cfg.camera_height)
        self.render_worker = LatestJobWorker("map-render", on_error=lambda e: self.notify(None, "Render error", str(e)))
        server.on_client_connect(self._on_connect)
        server.on_client_disconnect(self._on_disconnect)
        server.scene.on_click()(self.on_scene_click)
        self._play_thread = threading.Thread(target=self._play_loop, name="play", daemon=True)
        self._play_thread.start()

    # ------------------------------------------------------------------------------------------------ building

    def _draw_scene_mesh(self) -> None:
        self.glbs = scene_to_glbs(self.state.scene)
        self.mesh_handle, self.ceiling_handle = scene_nodes.draw_scene(self.server, self.glbs,
                                                                       self.state.settings.show_ceiling)

    def _build_controls(self) -> None:
        from rnr_viz.viewer.agents import agent_names

        gui, st = self.server.gui, self.state
        tabs = gui.add_tab_group()
        with tabs.add_tab("Episode", viser.Icon.PLAYER_PLAY):
            self.episode_panel = build_episode_panel(
                self.server, self, agent_names(), st.session.agent_name, list(self.scenes), self.scene_key, st.split,
                st.sim.noise, st.speed_sps)
            with gui.add_folder("Drive (manual agent)"):
                self.drive = build_drive_panel(self.server, self.act, self.restart)
        with tabs.add_tab("Inspect", viser.Icon.TIMELINE):
            self.timeline = build_timeline_panel(self.server, self)
            with gui.add_folder("Query image"):
                self.query = build_query_panel(self.server, self, self.localizer_note)
        with tabs.add_tab("View", viser.Icon.EYE):
            self.view = build_view_panel(self.server, st, self.sync, self.look_from_above,
                                         has_ceiling=self.ceiling_handle is not None)

    # ------------------------------------------------------------------------------------------------ properties

    @property
    def port(self) -> int:
        return self.server.get_port()

    @property
    def url(self) -> str:
        host = self.cfg.host if self.cfg.host not in ("0.0.0.0", "") else "127.0.0.1"
        return f"http://{host}:{self.port}"

    # ------------------------------------------------------------------------------------------------ drawing

    def sync(self, full: bool = True) -> None:
        """Redraw everything the state shows."""
        with self.state.lock, self.server.atomic():
            self._draw_locked(full)

    def _draw_locked(self, full: bool = True) -> None:
        st = self.state
        rec = st.shown
        draw.draw_record(self, rec, full)
        ablations = supported_ablations(st.session.agent_name)
        self.episode_panel.show_agent(ablations, st.playing, st.session.is_manual, len(st.episodes_in_split()))
        self.episode_panel.show_selection(st.session.agent_name, st.split, st.episode_index)
        self._request_map_render(rec)
        for worker in self._clients.values():
            worker.invalidate()

    def map_render_for(self, step: int) -> tuple[np.ndarray, np.ndarray] | None:
        """The last RNR-Map rendering (RGB, coloured depth) if it was made for ``step``."""
        r = self._map_render
        return None if r is None or r[0] != step else (r[1], r[2])

    def _request_map_render(self, rec) -> None:
        """Render the map at the record's mapping pose on the worker, then show it beside the observation."""
        st = self.state
        m = st.session.mapper
        idx = st.view_index
        state = m.state
        if idx is not None and st.session.recording is not None:
            snaps = [r.snapshot for r in st.session.recording.records[: idx + 1] if r.snapshot is not None]
            state = st.session.snapshot_state(snaps[-1]) if snaps else state
        pose_world = rec.odom_pose if m.cfg.pose_source == "odometry" else rec.gt_pose
        if rec.est_pose is not None:  # the agent's own map: render it where the agent believes it is
            pose_world = rec.est_pose
        pose_map = m.world_to_map(pose_world)
        K = st.sim.intrinsics.scaled(MAP_RENDER_HW, MAP_RENDER_HW)
        depth_max = st.settings.depth_max_m

        def job() -> None:
            rgb, depth = m.render(pose_map, K, state)
            depth_rgb = colorize_depth(depth, depth_max)
            self._map_render = (rec.step, rgb, depth_rgb)
            with self.state.lock:
                if self.state.shown.step != rec.step:
                    return
                self.images.show_render(rec.rgb, rgb, colorize_depth(rec.depth.astype(np.float32), depth_max),
                                        depth_rgb)

        self.render_worker.submit(job)

    def look_from_above(self, client: viser.ClientHandle | None) -> None:
        """Put a client's camera above and behind the agent, looking down at it (all clients if ``None``)."""
        with self.state.lock:
            pose, scene = self.state.pose, self.state.scene
        lo, hi = scene.bounds()
        extent = float(max(hi[0] - lo[0], hi[2] - lo[2]))
        height = float(np.clip(0.4 * extent, 4.0, 8.0))
        target = np.array([pose.x, scene.floor_y, pose.z])
        back = -np.array([-np.sin(pose.yaw), 0.0, -np.cos(pose.yaw)])
        position = target + np.array([0.0, height, 0.0]) + back * 0.4 * height
        clients = [client] if client is not None else list(self.server.get_clients().values())
        for c in clients:
            with c.atomic():
                c.camera.position = position
                c.camera.look_at = target

    def notify(self, client: viser.ClientHandle | None, title: str, body: str, color: str = "red") -> None:
        """A notification to ``client`` (every connected browser when None); also logged."""
        LOG.warning("%s: %s", title, body)
        targets = [client] if client is not None else list(self.server.get_clients().values())
        for c in targets:
            try:
                c.add_notification(title, body, color=color, auto_close_seconds=8.0)
            except Exception:  # noqa: BLE001 - the browser may have left meanwhile
                LOG.debug("notification to a closed client dropped")

    # ------------------------------------------------------------------------------------------------ play loop

    def _play_loop(self) -> None:
        while not self._stopped.is_set():
            with self.state.lock:
                playing, period = self.state.playing, 1.0 / max(self.state.speed_sps, 0.1)
            if not playing:
                self._stopped.wait(0.05)
                continue
            t0 = time.perf_counter()
            try:
                self.play_step()
            except Exception as e:  # noqa: BLE001 - an agent error pauses playback, the server stays up
                LOG.exception("agent step failed")
                with self.state.lock:
                    self.state.playing = False
                self.notify(None, "Agent error", f"{type(e).__name__}: {e}")
            self._stopped.wait(max(0.0, period - (time.perf_counter() - t0)))

    # ------------------------------------------------------------------------------------------------ clients

    def _on_connect(self, client: viser.ClientHandle) -> None:
        self.look_from_above(client)
        with client.gui.add_folder("Novel view (your camera)", expand_by_default=True):
            client.gui.add_markdown("RNR-Map render | ground truth, from your camera's floor position and heading")
            image = client.gui.add_image(np.zeros((64, 132, 3), np.uint8), format="png")
        with self._client_images_lock:
            self._client_images[client.client_id] = image

        def get_camera() -> CameraState | None:
            cam = client.camera
            if cam.update_timestamp == 0.0:
                return None
            return CameraState(viser_to_T_world_cam(cam.wxyz, cam.position), float(cam.fov), float(cam.aspect))

        worker = ClientViewWorker(get_camera, lambda cam, h: self._render_novel(client.client_id, cam, h),
                                  lambda: self.state.settings.novel_views,
                                  on_error=lambda e: self.notify(client, "Novel view error", str(e)))
        self._clients[client.client_id] = worker

    def _on_disconnect(self, client: viser.ClientHandle) -> None:
        worker = self._clients.pop(client.client_id, None)
        with self._client_images_lock:
            self._client_images.pop(client.client_id, None)
        if worker is not None:
            threading.Thread(target=worker.stop, daemon=True).start()  # do not block viser's event loop

    def _render_novel(self, client_id: int, cam: CameraState, height: int) -> None:
        """RNR-Map and ground-truth renders from a browser camera, side by side (square crop of its view)."""
        square = CameraState(cam.T_world_cam, cam.fov_rad, 1.0)
        K = square.intrinsics(height)
        with self.state.lock:
            mapper, state = self.state.session.mapper, self.state.session.mapper.state
        rnr, _ = mapper.render_camera(cam.T_world_cam, K, state)
        gt = self.gt_renderer.with_intrinsics(K).render(cam.T_world_cam).rgb
        pair = upscale(side_by_side(rnr, gt), 256)
        with self._client_images_lock:
            image = self._client_images.get(client_id)
            if image is not None:
                image.image = pair

    def stop(self) -> None:
        """Stop the workers and the server."""
        self._stopped.set()
        if self._scene_thread is not None:  # a scene still loading would draw into the stopped server
            self._scene_thread.join(timeout=30.0)
        self.render_worker.stop()
        for worker in list(self._clients.values()):
            worker.stop()
        self.server.stop()

    def save_default(self, path: Path) -> Path:
        """Export the current recording to ``path`` (CLI / tests)."""
        with self.state.lock:
            self.state.session.finalize_snapshot()
            assert self.state.session.recording is not None
            return self.state.session.recording.save(path)
