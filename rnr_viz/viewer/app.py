"""The rnr-viz viser app: server, state and panels composed (issue 2's drive stage; issue 6 grows it).

``build_app(cfg)`` builds everything and returns at once (tests use ``port=0`` and ``stop()``); ``run(cfg)`` blocks
until Ctrl-C; ``main(argv)`` is the CLI behind ``python app.py``. GUI callbacks change :class:`AppState` under its
lock and call :meth:`RnrVizApp.sync`, the one place that draws the state.
"""

import math
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np
import tyro
import viser

from rnr_viz.conventions import IMAGE_HW, MAX_DEPTH
from rnr_viz.geometry.transforms import Pose2D
from rnr_viz.scene.mesh_io import SceneLoadError, load_scene
from rnr_viz.scene.simulator import SimConfig, Simulator
from rnr_viz.scene.types import Action, Observation, SceneMesh
from rnr_viz.viewer import scene_nodes
from rnr_viz.viewer.mesh_view import scene_to_glbs
from rnr_viz.viewer.panels.drive import DrivePanel, build_drive_panel
from rnr_viz.viewer.panels.view import ViewPanel, build_view_panel
from rnr_viz.viewer.state import AppState, ViewSettings

REPO_ROOT = Path(__file__).resolve().parents[2]
DEFAULT_SCENE = REPO_ROOT / "scenes" / "apartment_a.glb"
"""The scene ``python app.py`` shows without ``--scene``."""
BRAND_COLOR = (64, 110, 200)


@dataclass(frozen=True)
class AppConfig:
    """Command-line options of ``python app.py``."""

    scene: Path = DEFAULT_SCENE
    """Scene mesh to load (.glb, .gltf, .obj or .ply)."""
    up_axis: Literal["y", "z"] = "y"
    """Up axis of the scene file: 'y' (Habitat, glTF) or 'z'."""
    host: str = "127.0.0.1"
    """Interface to serve on; 0.0.0.0 makes the page reachable from other machines."""
    port: int = 8080
    """HTTP / websocket port; 0 picks a free one."""
    seed: int = 0
    """Seed of the simulator (start pose, noise)."""
    noise: bool = False
    """Enable the Active Neural SLAM actuation and odometry noise."""
    image_hw: tuple[int, int] = IMAGE_HW
    """Observation size (H, W), pixels."""
    depth_max_m: float = MAX_DEPTH
    """Depth shown with the last colour of the depth colour map, metres."""
    dark_mode: bool = True
    """Dark page theme."""
    environment_map: bool = False
    """Light the 3-D view with viser's HDRI and default lights instead of the baked shade (slow without a GPU)."""
    ambient_intensity: float = 3.0
    """Ambient light intensity of the 3-D view without the environment map (about pi shows the baked colours 1:1)."""
    verbose: bool = False
    """Let viser log client connections and disconnections."""


class SceneFileError(ValueError):
    """The scene given on the command line cannot be used (missing, unreadable, no floor)."""


def load_app_scene(cfg: AppConfig) -> SceneMesh:
    """Load ``cfg.scene`` with ``cfg.up_axis``.

    Raises:
        SceneFileError: with a message naming the file and the reason.
    """
    path = Path(cfg.scene)
    if not path.is_file():
        hint = " (generate the demo scenes first, or pass --scene PATH)" if path == DEFAULT_SCENE else ""
        raise SceneFileError(f"scene file not found: {path}{hint}")
    try:
        return load_scene(path, up_axis=cfg.up_axis)
    except SceneLoadError as exc:
        raise SceneFileError(str(exc)) from exc


class RnrVizApp:
    """A running viewer: the viser server, the :class:`AppState` and the panels."""

    def __init__(self, cfg: AppConfig, server: viser.ViserServer, state: AppState) -> None:
        self.cfg = cfg
        self.server = server
        self.state = state
        self.glbs = scene_to_glbs(state.scene)
        with state.lock:
            settings = state.settings
        self.mesh_handle, self.ceiling_handle = scene_nodes.draw_scene(server, self.glbs, settings.show_ceiling)
        with server.gui.add_folder("Drive"):
            self.drive: DrivePanel = build_drive_panel(server, state, self.act, self.reset)
        with server.gui.add_folder("View", expand_by_default=False):
            self.view: ViewPanel = build_view_panel(server, state, self.sync, self.look_from_above,
                                                    has_ceiling=self.ceiling_handle is not None)
        K = state.sim.intrinsics
        with state.lock:
            T_world_cam = state.camera_matrix()
            self.frustum = scene_nodes.draw_frustum(server, scene_nodes.AGENT_FRUSTUM, T_world_cam, K, state.obs.rgb)
        self.body = scene_nodes.draw_agent_body(server, state.sim.cfg.agent_radius, state.sim.cfg.camera_height)
        self.sync()
        server.on_client_connect(lambda client: self.look_from_above(client))

    @property
    def port(self) -> int:
        return self.server.get_port()

    @property
    def url(self) -> str:
        host = self.cfg.host if self.cfg.host not in ("0.0.0.0", "") else "127.0.0.1"
        return f"http://{host}:{self.port}"

    def act(self, action: Action) -> Observation:
        """Step the agent with ``action`` and redraw (the drive buttons call this)."""
        with self.state.lock:
            obs = self.state.apply(action)
            self._draw_locked()
        return obs

    def reset(self, pose: Pose2D | None = None) -> Observation:
        """Put the agent at ``pose`` (default: its last start pose), clear the path and redraw (Reset calls this)."""
        with self.state.lock:
            obs = self.state.reset(pose)
            self._draw_locked()
        return obs

    def sync(self) -> None:
        """Redraw everything the state shows."""
        with self.state.lock:
            self._draw_locked()

    def _draw_locked(self) -> None:
        """Draw the state into the scene and panels (caller holds ``state.lock``)."""
        st = self.state
        settings: ViewSettings = st.settings
        T_world_cam = st.camera_matrix()
        with self.server.atomic():
            self.drive.show(st.obs, st.step, settings.depth_max_m)
            scene_nodes.update_frustum(self.frustum, T_world_cam, st.obs.rgb)
            scene_nodes.place_agent_body(self.body, st.pose, st.scene.floor_y, st.sim.cfg.camera_height)
            path = scene_nodes.draw_path(self.server, scene_nodes.GT_PATH, st.gt_path, st.scene.floor_y,
                                         scene_nodes.GT_PATH_COLOR)
            path.visible = settings.show_gt_path
            if self.ceiling_handle is not None:
                self.ceiling_handle.visible = settings.show_ceiling

    def look_from_above(self, client: viser.ClientHandle | None) -> None:
        """Put a client's camera above and behind the agent, looking down at it (all clients if ``None``)."""
        with self.state.lock:
            pose, scene = self.state.pose, self.state.scene
        lo, hi = scene.bounds()
        extent = float(max(hi[0] - lo[0], hi[2] - lo[2]))
        height = float(np.clip(0.4 * extent, 4.0, 8.0))
        target = np.array([pose.x, scene.floor_y, pose.z])
        back = -np.array([-math.sin(pose.yaw), 0.0, -math.cos(pose.yaw)])
        position = target + np.array([0.0, height, 0.0]) + back * 0.4 * height
        clients = [client] if client is not None else list(self.server.get_clients().values())
        for c in clients:
            with c.atomic():
                c.camera.position = position
                c.camera.look_at = target

    def stop(self) -> None:
        """Stop the server (idempotent enough for tests)."""
        self.server.stop()


def _configure_server(server: viser.ViserServer, cfg: AppConfig) -> None:
    """Theme, up direction and lighting."""
    server.gui.configure_theme(show_share_button=False, dark_mode=cfg.dark_mode, brand_color=BRAND_COLOR,
                               control_width="medium", show_logo=False)
    server.scene.set_up_direction("+y")
    if cfg.environment_map:
        return  # viser's HDRI and default lights on top of the baked shade
    # The scene's colours carry the renderer's baked shade: light them evenly, like the agent's camera sees them.
    server.scene.configure_environment_map(None)
    server.scene.configure_default_lights(enabled=False)
    server.scene.add_light_ambient(scene_nodes.AMBIENT_LIGHT, intensity=cfg.ambient_intensity)


def build_app(cfg: AppConfig, scene: SceneMesh | None = None) -> RnrVizApp:
    """Build the server, state and panels and return without blocking.

    Args:
        cfg: the options.
        scene: a scene to show instead of loading ``cfg.scene`` (tests pass the box room).

    Raises:
        SceneFileError: when ``scene`` is None and ``cfg.scene`` cannot be loaded.
    """
    mesh = scene if scene is not None else load_app_scene(cfg)
    sim_cfg = SimConfig(image_hw=tuple(cfg.image_hw), actuation_noise=cfg.noise, odometry_noise=cfg.noise,
                        seed=cfg.seed)
    sim = Simulator(mesh, sim_cfg)
    state = AppState.create(mesh, sim, settings=ViewSettings(depth_max_m=cfg.depth_max_m))
    server = viser.ViserServer(host=cfg.host, port=cfg.port, label="RNR-Map viewer", verbose=cfg.verbose)
    try:
        _configure_server(server, cfg)
        return RnrVizApp(cfg, server, state)
    except BaseException:
        server.stop()
        raise


def run(cfg: AppConfig) -> None:
    """Serve the app until Ctrl-C."""
    t0 = time.perf_counter()
    app = build_app(cfg)
    print(f"rnr-viz: scene {app.state.scene.name!r} ({app.state.scene.num_faces} faces), "
          f"ready in {time.perf_counter() - t0:.1f} s at {app.url}", flush=True)
    try:
        while True:
            time.sleep(0.5)
    except KeyboardInterrupt:
        print("rnr-viz: stopping", flush=True)
    finally:
        app.stop()


def main(argv: Sequence[str] | None = None) -> int:
    """CLI entry point: parse options, run; a bad scene file prints an error and returns 2."""
    cfg = tyro.cli(AppConfig, args=argv, description="RNR-Map viewer: drive an agent through a scene in the browser")
    try:
        run(cfg)
    except SceneFileError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0
