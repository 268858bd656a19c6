"""The user actions of :class:`~rnr_viz.viewer.controller.RnrVizApp` (bound as its methods).

Each takes the lock, changes :class:`~rnr_viz.viewer.state.AppState` (usually through its ``Session``), redraws, and
turns bad input into a notification for the browser that sent it.
"""

import math
import time
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import viser

from rnr_viz.geometry.transforms import Pose2D
from rnr_viz.scene.types import Action
from rnr_viz.tasks.episodes import Episode, make_episode
from rnr_viz.viewer import draw, scene_nodes
from rnr_viz.viewer.agents import (
    MANUAL, NOISE_DEPENDENT, ablation_variant, supported_ablations, unavailable_reason,
)
from rnr_viz.viewer.camera import floor_hit, heading_of
from rnr_viz.viewer.panel_images import heatmap_rgb, upscale
from rnr_viz.viewer.query_image import QueryImage, QueryImageError, decode_depth_png, decode_query, with_depth
from rnr_viz.viewer.records import Recording, RecordingFormatError
from rnr_viz.viewer.session import random_episode

if TYPE_CHECKING:
    from rnr_viz.viewer.controller import RnrVizApp

EXPORT_DIR = Path(__file__).resolve().parents[2] / "runs" / "recordings"
"""Exports are also written here (besides the browser download)."""


# ---------------------------------------------------------------------------------------------------- episodes


def start_episode(self: "RnrVizApp", episode: Episode, agent: str | None = None, start_pose: Pose2D | None = None,
                  client: viser.ClientHandle | None = None) -> bool:
    """Start ``episode`` with ``agent`` (default: the current one); False (and a notification) on failure."""
    with self.state.lock:
        try:
            self.state.session.start(episode, agent, start_pose)
        except ValueError as e:
            self.notify(client, "Cannot start the episode", str(e))
            return False
        self.state.view_index = None
        self.state.playing = self.state.playing and not self.state.session.is_manual
        with self.server.atomic():
            draw.draw_goal(self)
            self._draw_locked(full=True)
    return True


def reset(self: "RnrVizApp", pose: Pose2D | None = None) -> None:
    """Restart the current episode, optionally from ``pose`` (world frame; must be navigable)."""
    ep = self.state.session.episode
    if ep is not None:
        self.start_episode(ep, start_pose=pose)


def restart(self: "RnrVizApp") -> None:
    self.reset(None)


def select_agent(self: "RnrVizApp", name: str) -> None:
    reason = unavailable_reason(name)
    if reason is not None:
        self.notify(None, f"Agent {name!r} unavailable", reason, color="yellow")
        self.episode_panel.show_selection(self.state.session.agent_name, self.state.split, self.state.episode_index)
        return
    ep = self.state.session.episode
    if ep is not None and not self.start_episode(ep, agent=name):
        self.episode_panel.show_selection(self.state.session.agent_name, self.state.split, self.state.episode_index)


def select_episode(self: "RnrVizApp", split: str, index: int) -> None:
    """Pick episode ``index`` of ``split`` in the current scene ('random': a random episode seeded by ``index``)."""
    with self.state.lock:
        st = self.state
        st.split = split
        if split == "random":
            rng = np.random.default_rng([st.session.cfg.seed, max(0, index)])
            ep = random_episode(st.sim, rng, episode_id=f"random_{index}")
        else:
            eps = st.episodes_in_split(split)
            if not eps:
                self.notify(None, "No episodes", f"the scene has no {split} test episodes; showing a random one",
                            color="yellow")
                st.split = "random"
                self.episode_panel.show_selection(st.session.agent_name, "random", st.episode_index)
                return
            ep = eps[min(max(0, index), len(eps) - 1)]
        st.episode_index = index
    self.start_episode(ep)


def select_scene(self: "RnrVizApp", key: str, client: viser.ClientHandle | None = None) -> None:
    """Switch to another scene (loaded on a worker thread so the page stays live)."""
    from rnr_viz.viewer.app import switch_scene

    if key == self.scene_key:
        return
    note = None
    if client is None:
        for c in self.server.get_clients().values():
            c.add_notification("Loading scene", key, loading=True, with_close_button=False, auto_close_seconds=30.0)
    else:
        note = client.add_notification("Loading scene", key, loading=True, with_close_button=False)

    def work() -> None:
        try:
            switch_scene(self, key)
        except Exception as e:  # noqa: BLE001 - a bad scene must leave the current one running
            self.notify(client, "Scene not loaded", f"{key}: {e}")
            self.episode_panel.updating = True
            self.episode_panel.scene.value = self.scene_key
            self.episode_panel.updating = False
        finally:
            if note is not None:
                note.remove()

    import threading

    self._scene_thread = threading.Thread(target=work, name="load-scene", daemon=True)
    self._scene_thread.start()


# ---------------------------------------------------------------------------------------------------- loop


def act(self: "RnrVizApp", action: Action, client: viser.ClientHandle | None = None) -> None:
    """One manual action (the drive buttons). Another agent running is replaced by the manual one from here."""
    st = self.state
    with st.lock:
        if not st.session.is_manual and st.session.episode is not None:
            st.playing = False
            here = st.pose
            st.session.start(st.session.episode, MANUAL, here)
        if st.session.done:
            self.notify(client, "Episode over", "press Restart or pick another episode", color="yellow")
            return
        st.session.tick(action)
        st.view_index = None
        with self.server.atomic():
            self._draw_locked(full=True)


def step_once(self: "RnrVizApp", from_play: bool = False) -> None:
    """One action of the current (non-manual) agent."""
    st = self.state
    with st.lock:
        if st.session.is_manual:
            st.playing = False
            if not from_play:
                self.notify(None, "Manual agent", "drive with Forward / Turn, or pick an agent to Step or Play",
                            color="yellow")
            return
        if st.session.done:
            st.playing = False
            self.episode_panel.show_agent(supported_ablations(st.session.agent_name), False, False,
                                          len(st.episodes_in_split()))
            return
        st.session.tick()
        st.view_index = None
        with self.server.atomic():
            self._draw_locked(full=not from_play or st.session.done)


def play_step(self: "RnrVizApp") -> None:
    """The play loop's step: taken only while playing, checked under the state lock (a Pause between the loop's
    check and this lock means no step; once ``pause`` returns, no further step is taken)."""
    with self.state.lock:
        if self.state.playing:
            self.step_once(from_play=True)


def play(self: "RnrVizApp") -> None:
    with self.state.lock:
        if self.state.session.is_manual:
            self.notify(None, "Manual agent", "pick oracle, random or rnr to play", color="yellow")
            return
        if self.state.session.done:
            self.notify(None, "Episode over", "press Restart or pick another episode", color="yellow")
            return
        self.state.playing = True
        self.state.view_index = None
        self.episode_panel.show_agent(supported_ablations(self.state.session.agent_name), True, False,
                                      len(self.state.episodes_in_split()))


def pause(self: "RnrVizApp") -> None:
    """Stop playback. Once this returns no further step is taken (:func:`play_step` checks under the lock)."""
    with self.state.lock:
        self.state.playing = False
        self._draw_locked(full=True)


def set_speed(self: "RnrVizApp", steps_per_s: float) -> None:
    with self.state.lock:
        self.state.speed_sps = float(np.clip(steps_per_s, 0.1, 60.0))


def set_noise(self: "RnrVizApp", actuation: bool, odometry: bool) -> None:
    """Switch the simulator's noise (takes effect at the next step). The navigation agents are built for a noise
    setting (F_track runs only under noise), so for them the episode restarts with a rebuilt agent."""
    with self.state.lock:
        before = any(self.state.sim.noise)
        self.state.sim.set_noise(actuation, odometry)
        name = self.state.session.agent_name
        rebuild = name in NOISE_DEPENDENT and before != any(self.state.sim.noise)
    if rebuild:
        self.restart()
        track = "on" if any(self.state.sim.noise) and name != "rnr_no_track" else "off"
        self.notify(None, "Agent rebuilt", f"{name} restarted for the new noise setting (F_track {track})",
                    color="blue")


def set_ablation(self: "RnrVizApp", name: str, on: bool) -> None:
    """Flip an ablation switch: restart the episode with the agent variant it names (rnr / rnr_no_latent / ...)."""
    with self.state.lock:
        current = self.state.session.agent_name
        if name not in supported_ablations(current):
            return
        variant = ablation_variant(current, name, on)
    if variant is None:
        self.notify(None, "No such variant", "turning off both the latent score and F_track has no registered agent",
                    color="yellow")
        self.episode_panel.show_agent(supported_ablations(current), self.state.playing, False,
                                      len(self.state.episodes_in_split()))
        return
    self.select_agent(variant)


# ---------------------------------------------------------------------------------------------------- timeline


def show_step(self: "RnrVizApp", index: int | None) -> None:
    """Show record ``index`` of the recording (None: follow the live step)."""
    with self.state.lock:
        recs = self.state.session.recording.records if self.state.session.recording else []
        self.state.view_index = None if index is None or not recs else int(np.clip(index, 0, len(recs) - 1))
        if self.state.view_index is not None:
            self.state.playing = False
        with self.server.atomic():
            self._draw_locked(full=True)


def export_recording(self: "RnrVizApp", client: viser.ClientHandle | None) -> Path | None:
    """Download the recording to the browser and write it under runs/recordings/."""
    with self.state.lock:
        rec = self.state.session.recording
        if rec is None or not rec.records:
            self.notify(client, "Nothing to export", "run a few steps first", color="yellow")
            return None
        self.state.session.finalize_snapshot()
        data = rec.to_bytes()
        ep = rec.episode.episode_id if rec.episode else "episode"
    name = f"rnrviz_{ep}_{time.strftime('%Y%m%d_%H%M%S')}.npz"
    path = EXPORT_DIR / name
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(data)
    if client is not None:
        client.send_file_download(name, data, save_immediately=True)  # straight to the browser's downloads
    size = f"{len(data) / 1e6:.1f} MB" if len(data) >= 100_000 else f"{len(data) / 1e3:.0f} kB"
    self.notify(client, "Episode exported", f"{name} ({size}), also saved as {path}", color="green")
    return path


def load_recording(self: "RnrVizApp", name: str, content: bytes, client: viser.ClientHandle | None) -> None:
    try:
        recording = Recording.from_bytes(content, name)
    except RecordingFormatError as e:
        self.notify(client, "Not a recording", str(e))
        return
    self.replay(recording)
    self.notify(client, "Recording loaded", f"{name}: {len(recording.records)} steps", color="green")


def replay(self: "RnrVizApp", recording: Recording) -> None:
    """Show a loaded recording on the timeline (the loop is idle until another episode starts)."""
    with self.state.lock:
        s = self.state.session
        s.recording, s.episode, s.done = recording, recording.episode, True
        s.mapper.T_world_map = recording.T_world_map
        if recording.snapshots:
            s.mapper.state = s.snapshot_state(len(recording.snapshots) - 1)
        self.state.playing = False
        self.state.view_index = 0
        with self.server.atomic():
            draw.draw_goal(self)
            self._draw_locked(full=True)


# ---------------------------------------------------------------------------------------------------- query


def upload_query(self: "RnrVizApp", name: str, content: bytes, client: viser.ClientHandle | None) -> None:
    """A query upload: an image, or a 16-bit depth PNG completing the last RGB query."""
    st = self.state
    try:
        if "depth" in name.lower() and st.query.image is not None and not st.query.image.has_depth:
            depth = decode_depth_png(name, content, st.sim.cfg.image_hw)
            query = with_depth(st.query.image, depth, name)
        else:
            query = decode_query(name, content, st.sim.cfg.image_hw)
    except QueryImageError as e:
        self.notify(client, "Query image rejected", str(e))
        return
    with st.lock:
        st.query.image, st.query.pose_world, st.query.result = query, None, None
        self.images.query.image = upscale(query.rgb, 160)
        draw.draw_goal(self)
    if query.notices:
        self.notify(client, "Query image adjusted", "; ".join(query.notices), color="yellow")
    self.localize_query(client)


def localize_query(self: "RnrVizApp", client: viser.ClientHandle | None) -> None:
    """Localize the current query on the live map (heatmap + predicted pose), or say why not."""
    st = self.state
    q = st.query.image
    if q is None:
        self.notify(client, "No query", "upload an image or click the floor first", color="yellow")
        return
    if self.localizer is None:
        self.query.status.content = f"**Not localized:** {self.localizer_note}"
        self.notify(client, "Localizer unavailable", self.localizer_note, color="yellow")
        return
    if q.depth is None:
        self.notify(client, "Depth needed", "localization needs RGB-D: upload a 4-channel PNG or a 16-bit depth PNG "
                    "named *depth*", color="yellow")
        return
    with st.lock:
        mapper, state = st.session.mapper, st.session.mapper.state
    self.query.status.content = "Localizing: F_loc, then rendering the map from its peaks (a second or two)..."
    try:
        result = self.localizer.localize(state, q.rgb, q.depth, st.sim.intrinsics)
    except ValueError as e:
        self.query.status.content = f"**Not localized:** {e}"
        self.notify(client, "Not localized", str(e), color="yellow")
        return
    with st.lock:
        pose_world = mapper.T_world_map.compose(result.pose_map)
        observed = state.counts.numpy() > 0
        self.images.query_heatmap.image = heatmap_rgb(result.heatmap, observed)
        scene_nodes.draw_frustum(self.server, scene_nodes.QUERY_FRUSTUM, st.camera_matrix(pose_world),
                                 st.sim.intrinsics, q.rgb, color=scene_nodes.QUERY_COLOR, scale=0.35)
        checked = (f" (heatmap peak {result.peak + 1}, chosen by rendering the map from each peak)" if result.peak
                   else "")
        if result.unrefined is not None:
            moved = math.hypot(result.pose_map.x - result.unrefined.x, result.pose_map.z - result.unrefined.z)
            checked += f"; pose search by rendering moved it {moved:.2f} m"
        self.query.status.content = (f"**Localized** in {1e3 * result.seconds:.0f} ms at x {pose_world.x:.2f}, "
                                     f"z {pose_world.z:.2f} m, yaw {math.degrees(pose_world.yaw):+.0f}°{checked}")
        st.query.result = result  # last: whoever sees the result also sees its panel (the UI tests poll on it)
        with self.server.atomic():
            self._draw_locked(full=True)


def query_as_goal(self: "RnrVizApp", client: viser.ClientHandle | None) -> None:
    """Start an episode from the agent's pose to the query's known or localized pose."""
    st = self.state
    with st.lock:
        goal = st.query.pose_world
        if goal is None and st.query.result is not None:
            goal = st.session.mapper.T_world_map.compose(st.query.result.pose_map)
        if goal is None:
            self.notify(client, "Goal unknown", "the query has no known or localized pose (click the floor to capture "
                        "one, or load localizer weights)", color="yellow")
            return
        start = st.pose
        if not st.sim.is_navigable(goal.xz):
            self.notify(client, "Goal not reachable", f"({goal.x:.2f}, {goal.z:.2f}) is not navigable")
            return
        geo = st.sim.geodesic_distance(start.xz, goal.xz)
        if not math.isfinite(geo):
            self.notify(client, "Goal not reachable", "no navigable path from the agent to the query pose")
            return
        ep = make_episode("query_goal", st.scene.name, start, goal, st.scene.floor_y, geo)
        if ep is None:
            ep = Episode("query_goal", st.scene.name, start, goal, st.scene.floor_y, geo,
                         float(np.linalg.norm(goal.xz - start.xz)), "curved", "easy")
    if self.start_episode(ep, client=client):
        self.notify(client, "New goal", f"episode to the query ({geo:.1f} m geodesic)", color="green")


def on_scene_click(self: "RnrVizApp", event) -> None:
    """A click in the 3-D view: with "Click floor to capture" on, render a query where the ray meets the floor."""
    if not self.query.capture_on_click:
        return
    st = self.state
    from rnr_viz.viewer.mesh_view import CEILING_MIN_HEIGHT

    skip = None if st.settings.show_ceiling else st.scene.floor_y + CEILING_MIN_HEIGHT
    p = floor_hit(np.asarray(event.ray_origin), np.asarray(event.ray_direction), st.scene.floor_y, self.gt_renderer,
                  skip_above=skip)
    if p is None:
        self.notify(event.client, "No floor there", "click on the floor (not a wall, furniture or the sky)",
                    color="yellow")
        return
    pose = Pose2D(float(p[0]), float(p[2]), heading_of(np.asarray(event.ray_direction)))
    rgb, depth = st.sim.observe(pose)
    with st.lock:
        st.query.image = QueryImage(f"click ({pose.x:.2f}, {pose.z:.2f})", rgb, depth)
        st.query.pose_world, st.query.result = pose, None
        self.images.query.image = upscale(rgb, 160)
        draw.draw_goal(self)
        scene_nodes.draw_frustum(self.server, scene_nodes.QUERY_FRUSTUM, st.camera_matrix(pose), st.sim.intrinsics,
                                 rgb, color=scene_nodes.QUERY_COLOR, scale=0.35)
        self.query.status.content = f"Captured at x {pose.x:.2f}, z {pose.z:.2f} m, yaw {math.degrees(pose.yaw):+.0f}°"
    self.localize_query(event.client)

