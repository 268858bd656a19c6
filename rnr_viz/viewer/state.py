"""The viewer's single source of truth (style anchor A8): scene, simulator, episode session, playback, query, settings.

GUI callbacks change an :class:`AppState` while holding ``state.lock`` and then redraw from it; nothing else in the
viewer keeps agent or episode state. The episode itself (agent, loop, records, map) lives in ``state.session``.
"""

import threading
from dataclasses import dataclass, field, replace

import numpy as np

from rnr_viz.conventions import MAX_DEPTH
from rnr_viz.geometry.transforms import Pose2D
from rnr_viz.scene.simulator import Simulator
from rnr_viz.scene.types import SceneMesh
from rnr_viz.tasks.episodes import Episode
from rnr_viz.viewer.localization import LocalizationResult
from rnr_viz.viewer.query_image import QueryImage
from rnr_viz.viewer.records import StepRecord
from rnr_viz.viewer.session import Session


@dataclass(frozen=True)
class ViewSettings:
    """What the 3-D view and the image panels show."""

    show_ceiling: bool = False
    """Draw the ceiling faces (hidden by default so the rooms are visible from above)."""
    show_gt_path: bool = True
    """Draw the ground-truth trajectory."""
    show_odom_path: bool = True
    """Draw the dead-reckoned odometry trajectory."""
    show_est_path: bool = True
    """Draw the agent's tracked trajectory (when it tracks)."""
    show_latent_layer: bool = True
    """Lay the latent-map PCA on the floor."""
    show_heatmap_layer: bool = False
    """Lay the localization heatmap on the floor."""
    show_plan: bool = True
    """Draw the agent's graph, chosen node and path."""
    novel_views: bool = True
    """Render the RNR-Map (and the ground truth) from each browser's camera."""
    depth_max_m: float = MAX_DEPTH
    """Depth shown with the last colour of the depth colour map, metres."""


@dataclass
class QueryState:
    """The current query image and what is known about where it was taken."""

    image: QueryImage | None = None
    pose_world: Pose2D | None = None
    """Known capture pose (a floor click), world frame."""
    result: LocalizationResult | None = None
    """The last localization of ``image`` on the map."""


@dataclass
class AppState:
    """Mutable app state; read or write it only while holding ``lock``."""

    scene: SceneMesh
    """The scene being shown and simulated (world frame, +Y up)."""
    sim: Simulator
    """The simulator the agent lives in."""
    session: Session
    """Episode controller: agent, shared loop, RNR-Map, records."""
    episodes: list[Episode] = field(default_factory=list)
    """Episodes of the current scene from the episode file (may be empty: then only random episodes)."""
    split: str = "random"
    """Episode picker split: one of the six NRNS splits or 'random'."""
    episode_index: int = 0
    """Index within the split's episodes of this scene (or the random episode's seed offset)."""
    playing: bool = False
    """The play loop is advancing the agent."""
    speed_sps: float = 5.0
    """Play speed, agent steps per second."""
    view_index: int | None = None
    """Timeline position shown (record index); None follows the live step."""
    query: QueryState = field(default_factory=QueryState)
    settings: ViewSettings = field(default_factory=ViewSettings)
    """Display settings."""
    lock: threading.RLock = field(default_factory=threading.RLock, repr=False, compare=False)
    """Guards every field; held by GUI callbacks and the play loop while they step the simulator."""

    # ---- derived views, all under lock ----
    @property
    def live(self) -> StepRecord:
        """The latest record of the running episode."""
        rec = self.session.last
        if rec is None:
            raise RuntimeError("no episode started")
        return rec

    @property
    def shown(self) -> StepRecord:
        """The record the panels show: the timeline's, or the live one."""
        recs = self.session.recording.records if self.session.recording is not None else []
        if self.view_index is not None and 0 <= self.view_index < len(recs):
            return recs[self.view_index]
        return self.live

    @property
    def step(self) -> int:
        """Actions taken in the running episode."""
        return self.live.step

    @property
    def pose(self) -> Pose2D:
        """Current ground-truth pose, world frame."""
        return self.live.gt_pose

    @property
    def gt_path(self) -> list[Pose2D]:
        """Ground-truth poses of the running episode, the current one last."""
        return [r.gt_pose for r in self.session.recording.records] if self.session.recording else []

    def camera_matrix(self, pose: Pose2D | None = None) -> np.ndarray:
        """4x4 ``T_world_cam`` (OpenCV camera -> world) of the agent's camera at ``pose`` (default: current)."""
        p = pose if pose is not None else self.pose
        return p.camera_matrix(self.scene.floor_y, self.sim.cfg.camera_height)

    def episodes_in_split(self, split: str | None = None) -> list[Episode]:
        s = split or self.split
        return [e for e in self.episodes if e.split == s]

    def update_settings(self, **changes: object) -> ViewSettings:
        """Replace some display settings (caller holds ``lock``); unknown names raise ``TypeError``."""
        self.settings = replace(self.settings, **changes)
        return self.settings
