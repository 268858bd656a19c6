"""The viewer's single source of truth (style anchor A8): scene, simulator, last observation, trajectory, settings.

GUI callbacks change an :class:`AppState` while holding ``state.lock`` and then redraw from it; nothing else in the
viewer keeps agent or episode state. Issue 6 grows this with the episode, the RNR-Map, the plan and render settings.
"""

import threading
from dataclasses import dataclass, field, replace

import numpy as np

from rnr_viz.conventions import MAX_DEPTH
from rnr_viz.geometry.transforms import Pose2D
from rnr_viz.scene.simulator import Simulator
from rnr_viz.scene.types import Action, Observation, SceneMesh


@dataclass(frozen=True)
class ViewSettings:
    """What the 3-D view and the image panels show."""

    show_ceiling: bool = False
    """Draw the ceiling faces (hidden by default so the rooms are visible from above)."""
    show_gt_path: bool = True
    """Draw the ground-truth trajectory."""
    depth_max_m: float = MAX_DEPTH
    """Depth shown with the last colour of the depth colour map, metres."""


@dataclass
class AppState:
    """Mutable app state; read or write it only while holding ``lock``."""

    scene: SceneMesh
    """The scene being shown and simulated (world frame, +Y up)."""
    sim: Simulator
    """The simulator the agent lives in."""
    obs: Observation
    """The latest observation (after reset or the last step)."""
    start_pose: Pose2D
    """Pose of the last reset, world frame."""
    gt_path: list[Pose2D] = field(default_factory=list)
    """Ground-truth poses since the last reset (world frame), the current pose last."""
    actions: list[Action] = field(default_factory=list)
    """Actions taken since the last reset."""
    num_collisions: int = 0
    """Steps since the last reset that collided."""
    settings: ViewSettings = field(default_factory=ViewSettings)
    """Display settings."""
    lock: threading.Lock = field(default_factory=threading.Lock, repr=False, compare=False)
    """Guards every field; held by GUI callbacks while they step the simulator."""

    @staticmethod
    def create(
        scene: SceneMesh, sim: Simulator, start_pose: Pose2D | None = None, settings: ViewSettings | None = None
    ) -> "AppState":
        """Reset ``sim`` (at ``start_pose``, or where the simulator chooses) and wrap it in a fresh state."""
        obs = sim.reset(start_pose)
        return AppState(scene=scene, sim=sim, obs=obs, start_pose=obs.gt_pose, gt_path=[obs.gt_pose],
                        settings=settings if settings is not None else ViewSettings())

    @property
    def step(self) -> int:
        """Number of actions taken since the last reset."""
        return len(self.actions)

    @property
    def pose(self) -> Pose2D:
        """Current ground-truth pose, world frame."""
        return self.obs.gt_pose

    def camera_matrix(self) -> np.ndarray:
        """4x4 ``T_world_cam`` (OpenCV camera -> world) of the agent's camera at the current pose."""
        return self.pose.camera_matrix(self.scene.floor_y, self.sim.cfg.camera_height)

    def apply(self, action: Action) -> Observation:
        """Step the simulator with ``action`` and record the result (caller holds ``lock``)."""
        obs = self.sim.step(action)
        self.obs = obs
        self.actions.append(action)
        self.gt_path.append(obs.gt_pose)
        self.num_collisions += int(obs.collided)
        return obs

    def reset(self, start_pose: Pose2D | None = None) -> Observation:
        """Reset the simulator (to ``start_pose``, default: the last start pose) and clear the history (holds ``lock``)."""
        obs = self.sim.reset(start_pose if start_pose is not None else self.start_pose)
        self.obs = obs
        self.start_pose = obs.gt_pose
        self.gt_path = [obs.gt_pose]
        self.actions = []
        self.num_collisions = 0
        return obs

    def update_settings(self, **changes: object) -> ViewSettings:
        """Replace some display settings (caller holds ``lock``); unknown names raise ``TypeError``."""
        self.settings = replace(self.settings, **changes)
        return self.settings
