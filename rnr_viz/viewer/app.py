"""The rnr-viz viser app (issue 6): configuration, construction, scene switching and the CLI behind ``python app.py``.

``build_app(cfg)`` builds everything and returns at once (tests use ``port=0`` and ``stop()``); ``run(cfg)`` blocks
until Ctrl-C; ``main(argv)`` parses the options. The running app is :class:`~rnr_viz.viewer.controller.RnrVizApp`.
"""

import sys
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Literal

import torch
import tyro
import viser

from rnr_viz.conventions import IMAGE_HW, MAX_DEPTH
from rnr_viz.model.rnr_map import RNRMap, default_weights_path, load_checkpoint
from rnr_viz.scene.simulator import SimConfig, Simulator
from rnr_viz.scene.types import SceneMesh
from rnr_viz.tasks.episodes import EpisodeFormatError, load_episodes
from rnr_viz.viewer import scene_nodes
from rnr_viz.viewer.agents import MANUAL, unavailable_reason
from rnr_viz.viewer.controller import RnrVizApp
from rnr_viz.viewer.localization import QueryLocalizer, load_query_localizer
from rnr_viz.viewer.mapping import MapPipeline, MappingConfig
from rnr_viz.viewer.records import Recording, RecordingFormatError
from rnr_viz.viewer.scenes import REPO_ROOT, SceneEntry, SceneFileError, catalogue, episodes_for_scene, key_for_path
from rnr_viz.viewer.scenes import load_scene_file
from rnr_viz.viewer.session import Session, SessionConfig
from rnr_viz.viewer.state import AppState, ViewSettings

DEFAULT_SCENE = REPO_ROOT / "scenes" / "apartment_a.glb"
"""The scene ``python app.py`` shows without ``--scene``."""
DEFAULT_EPISODES = REPO_ROOT / "episodes" / "test.json.gz"
TRAINING_WEIGHTS = REPO_ROOT / "runs" / "autoencoder" / "autoencoder.pt"
"""Checkpoint the autoencoder training rewrites while it runs (used when the shipped weights are missing)."""
BRAND_COLOR = (64, 110, 200)


@dataclass(frozen=True)
class AppConfig:
    """Command-line options of ``python app.py``."""

    scene: Path = DEFAULT_SCENE
    """Scene mesh to load first (.glb, .gltf, .obj or .ply); it is also offered in the scene picker."""
    up_axis: Literal["y", "z"] = "y"
    """Up axis of the scene file: 'y' (Habitat, glTF) or 'z'."""
    host: str = "127.0.0.1"
    """Interface to serve on; 0.0.0.0 makes the page reachable from other machines."""
    port: int = 8080
    """HTTP / websocket port; 0 picks a free one."""
    seed: int = 0
    """Seed of the simulator (noise), stochastic agents and random episodes."""
    noise: bool = False
    """Start with the Active Neural SLAM actuation and odometry noise on."""
    agent: str = "rnr"
    """Initial agent: rnr (the RNR-Map navigation agent, shipped weights), its ablations rnr_no_latent /
    rnr_latent_only / rnr_no_track, frontier, oracle, random or manual (drive with the buttons)."""
    episodes: Path = DEFAULT_EPISODES
    """Episode file (habitat-lab layout) offered by the episode picker."""
    episode: Path | None = None
    """Replay an exported recording (.npz) instead of starting a live episode."""
    weights: Path | None = None
    """RNR-Map autoencoder checkpoint (default: rnr_viz/weights/autoencoder.pt, else the training run's)."""
    localizer_weights: Path | None = None
    """F_loc checkpoint (default: rnr_viz/weights/localizer.pt)."""
    map_pose: Literal["odometry", "gt"] = "odometry"
    """Pose at which the viewer registers frames into its RNR-Map (for agents that do not map themselves)."""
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
    compile: bool = False
    """Compile the decoder's field with torch.compile in a background thread at start-up (map renders and novel
    views run faster once it is ready; until then, and if it fails, the eager field renders). Needs a C++ compiler
    and a few tens of seconds of CPU (``python -m rnr_viz.bench render_speed --compile`` measures it)."""
    torch_threads: int = 1
    """Torch CPU threads (the loop, the map render and each browser's novel view run on separate threads)."""
    verbose: bool = False
    """Let viser log client connections and disconnections."""


def load_model(cfg: AppConfig) -> tuple[RNRMap, str]:
    """The RNR-Map autoencoder and a note on where it came from.

    Raises:
        SceneFileError: never; FileNotFoundError / ValueError for an explicit ``--weights`` that cannot be read.
    """
    if cfg.weights is not None:
        return load_checkpoint(cfg.weights), f"RNR-Map weights: {cfg.weights}"
    for path in (default_weights_path(), TRAINING_WEIGHTS):
        if path.is_file():
            try:
                return load_checkpoint(path), f"RNR-Map weights: {path}"
            except ValueError:
                continue  # a checkpoint being rewritten: try the next
    with torch.random.fork_rng():
        torch.manual_seed(cfg.seed)
        model = RNRMap().eval()
    return model, (f"RNR-Map weights not found at {default_weights_path()}: the map renders come from an "
                             "untrained model")


def _configure_server(server: viser.ViserServer, cfg: AppConfig) -> None:
    """Theme, up direction and lighting."""
    server.gui.configure_theme(show_share_button=False, dark_mode=cfg.dark_mode, brand_color=BRAND_COLOR,
                               control_width="large", show_logo=False)
    server.scene.set_up_direction("+y")
    if cfg.environment_map:
        return
    server.scene.configure_environment_map(None)
    server.scene.configure_default_lights(enabled=False)
    server.scene.add_light_ambient(scene_nodes.AMBIENT_LIGHT, intensity=cfg.ambient_intensity)


def make_sim(scene: SceneMesh, cfg: AppConfig) -> Simulator:
    sim_cfg = SimConfig(image_hw=tuple(cfg.image_hw), actuation_noise=cfg.noise, odometry_noise=cfg.noise,
                        seed=cfg.seed)
    return Simulator(scene, sim_cfg)


def _read_episodes(path: Path) -> tuple[list, str | None]:
    try:
        return load_episodes(path), None
    except (FileNotFoundError, EpisodeFormatError) as e:
        return [], f"no episode file: {e}"


def build_app(cfg: AppConfig, scene: SceneMesh | None = None, model: RNRMap | None = None,
              localizer: QueryLocalizer | None = None) -> RnrVizApp:
    """Build the server, state and panels and return without blocking.

    Args:
        cfg: the options.
        scene: a scene to show instead of loading ``cfg.scene`` (tests pass the box room).
        model: an RNR-Map to use instead of loading weights (tests pass a randomly initialised one).
        localizer: a query localizer instead of loading F_loc weights (tests pass an untrained one).

    Raises:
        SceneFileError: when ``scene`` is None and ``cfg.scene`` cannot be loaded.
        FileNotFoundError, ValueError: an explicit ``--weights`` / ``--episode`` file is missing or invalid.
    """
    torch.set_num_threads(max(1, cfg.torch_threads))
    recording = Recording.load(cfg.episode) if cfg.episode is not None else None
    if recording is not None and cfg.scene == DEFAULT_SCENE and recording.config.get("scene_path"):
        cfg = replace(cfg, scene=Path(recording.config["scene_path"]))  # replay in the recorded scene
    mesh = scene if scene is not None else load_scene_file(cfg.scene, cfg.up_axis)
    model_note = "RNR-Map: model given by the caller"
    if model is None:
        model, model_note = load_model(cfg)
    if cfg.compile:
        threading.Thread(target=model.renderer.compile_field, name="compile-field", daemon=True).start()
        model_note += "; compiling the decoder field in the background"
    loc_note = "localizer given by the caller"
    if localizer is None:
        localizer, loc_note = load_query_localizer(model, cfg.localizer_weights)
    scenes = catalogue(None if scene is not None else cfg.scene)
    key = "box_room" if scene is not None else (key_for_path(scenes, cfg.scene) or next(iter(scenes)))
    if scene is not None:
        scenes = {key: SceneEntry(key, None), **scenes}
    all_eps, ep_note = _read_episodes(cfg.episodes)
    sim = make_sim(mesh, cfg)
    mapper = MapPipeline(model, sim.intrinsics, MappingConfig(pose_source=cfg.map_pose))
    session = Session(sim, mapper, SessionConfig(seed=cfg.seed,
                                                 agent_weights=None if cfg.weights is None else str(cfg.weights)))
    session.scene_ref = "" if scene is not None else str(cfg.scene)
    state = AppState(scene=mesh, sim=sim, session=session,
                     episodes=episodes_for_scene(all_eps, scenes[key].path), settings=ViewSettings(depth_max_m=cfg.depth_max_m))
    state.all_episodes = all_eps  # type: ignore[attr-defined]
    server = viser.ViserServer(host=cfg.host, port=cfg.port, label="RNR-Map viewer", verbose=cfg.verbose)
    try:
        _configure_server(server, cfg)
        app = RnrVizApp(cfg, server, state, scenes, key, localizer, loc_note)
        app.notes = [n for n in (model_note, loc_note, ep_note) if n]  # type: ignore[attr-defined]
        first_episode(app, cfg)
        if recording is not None:
            app.replay(recording)
        return app
    except BaseException:
        server.stop()
        raise


def first_episode(app: RnrVizApp, cfg: AppConfig) -> None:
    """Start the first episode (the first test episode of the scene, else a random one) with ``cfg.agent``; an agent
    that cannot be built (e.g. missing weights) falls back to the manual one, with a note for the CLI."""
    st = app.state
    split = next((e.split for e in st.episodes), "random")
    st.split = split
    reason = unavailable_reason(cfg.agent)
    if reason is None:
        st.session.agent_name = cfg.agent  # the first episode starts with it (no throw-away manual episode)
        app.select_episode(split, 0)
    if st.session.recording is None or st.session.agent_name != cfg.agent:
        st.session.agent_name = MANUAL
        app.select_episode(split, 0)
        app.notes.append(f"agent {cfg.agent!r} could not be started ({reason or 'see the warning above'}): "
                         "running the manual agent")


def switch_scene(app: RnrVizApp, key: str) -> None:
    """Load scene ``key`` of the catalogue and restart on it (called on a worker thread).

    Raises:
        SceneFileError: the scene cannot be loaded (the current one keeps running).
    """
    entry = app.scenes[key]
    if entry.path is None and entry.split is None:
        raise SceneFileError(f"{key} is an in-memory scene and cannot be reloaded")
    path = entry.resolve()
    mesh = load_scene_file(path, app.cfg.up_axis if key.startswith("cli/") else "y")
    sim = make_sim(mesh, app.cfg)
    from rnr_viz.scene.renderer import Renderer
    from rnr_viz.viewer import draw

    renderer = Renderer(mesh, sim.intrinsics)
    with app.state.lock:
        st = app.state
        noise = st.sim.noise
        sim.set_noise(*noise)
        st.playing = False
        st.scene, st.sim = mesh, sim
        st.session.sim = sim
        st.session.scene_ref = str(path)
        st.episodes = episodes_for_scene(getattr(st, "all_episodes", []), path)
        app.scene_key, app.gt_renderer = key, renderer
        app.plan_canvas = draw.make_plan_canvas(app)
        app._draw_scene_mesh()
        st.query.result = None
        # the first episode starts under the same lock: no step can run the old episode in the new scene
        split = next((e.split for e in st.episodes), "random")
        app.select_episode(split, 0)
    app.look_from_above(None)


def run(cfg: AppConfig) -> None:
    """Serve the app until Ctrl-C."""
    t0 = time.perf_counter()
    app = build_app(cfg)
    for note in getattr(app, "notes", []):
        print(f"rnr-viz: {note}", flush=True)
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
    """CLI entry point: parse options, run; a bad scene / weights / recording file prints an error and returns 2."""
    cfg = tyro.cli(AppConfig, args=argv, description="RNR-Map viewer: the whole RNR-Map loop live in the browser")
    try:
        run(cfg)
    except (SceneFileError, FileNotFoundError, RecordingFormatError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0
