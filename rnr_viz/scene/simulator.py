"""A Habitat-like simulator: discrete actions, sliding collisions, ANS noise, RGB-D observations and odometry.

Stands in for Habitat-Sim in the paper's experiments (RNR-Map Sec. 4, Active Neural SLAM / NRNS agent conventions):
MOVE_FORWARD 0.25 m, TURN_LEFT / TURN_RIGHT 10 deg, STOP; an agent of radius 0.1 m on the navigability grid; a camera
1.25 m above the floor rendering 128 x 128 RGB-D with a 90 deg HFOV; optional actuation and odometry noise.

Motion rule (Habitat's "sliding"): the commanded translation (nominal, or the actuation-noise sample) is walked in
1 cm sub-steps. A sub-step that would leave the navigable set is replaced by its component along the wall (the
component along the clearance gradient, i.e. into or out of the wall, is removed); if that also leaves the navigable
set, the agent stops there. Then the commanded rotation is applied in place. ``collided`` is True when the
straight-line displacement of the step is shorter than 99 % of the commanded translation (turns without noise
command none and never collide). Every accepted position is navigable, so the agent never ends a step outside the
navigable set.
"""

import math
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from jaxtyping import Float, UInt8

from rnr_viz.geometry.camera import Intrinsics
from rnr_viz.geometry.transforms import Pose2D, wrap_angle
from rnr_viz.scene.navigability import GeodesicCache, NavGrid, build_nav_grid, geodesic_distance, sample_navigable_point
from rnr_viz.scene.noise import ActuationNoise, OdometryNoise
from rnr_viz.scene.types import Action, Observation, SceneMesh

SUBSTEP: float = 0.01
"""Length of one sliding sub-step, metres."""
COLLISION_FRACTION: float = 0.99
"""A step collided when it moved less than this fraction of its commanded translation."""


@dataclass(frozen=True)
class SimConfig:
    """Simulator settings (defaults: the RNR-Map / ANS agent)."""

    image_hw: tuple[int, int] = (128, 128)
    """Observation size (H, W), pixels."""
    hfov_deg: float = 90.0
    """Horizontal field of view, degrees."""
    camera_height: float = 1.25
    """Camera height above the floor, metres."""
    max_depth: float = 10.0
    """Depth clipping distance, metres."""
    antialias: int = 1
    """RGB super-sampling factor per axis (1 = off)."""
    actuation_noise: bool = False
    """Apply ANS actuation noise to the body's motion."""
    odometry_noise: bool = False
    """Apply ANS sensor noise to the reported odometry."""
    noise_level: float = 1.0
    """Odometry noise multiplier (dimensionless)."""
    seed: int = 0
    """Seed of the start-pose sampler and both noise streams."""
    forward_step: float = 0.25
    """MOVE_FORWARD distance, metres."""
    turn_angle_deg: float = 10.0
    """TURN_LEFT / TURN_RIGHT angle, degrees."""
    agent_radius: float = 0.1
    """Agent body radius, metres."""
    nav_res: float = 0.05
    """Navigability grid cell size, metres."""


def _relative_odometry(prev: Pose2D, new: Pose2D) -> tuple[float, float, float]:
    """(forward m, left m, dyaw rad) of ``new`` in the agent frame of ``prev`` (= ``new.relative_to(prev)``)."""
    c, s = math.cos(prev.yaw), math.sin(prev.yaw)
    dx, dz = new.x - prev.x, new.z - prev.z
    return -s * dx - c * dz, -c * dx + s * dz, wrap_angle(new.yaw - prev.yaw)


class RendererLike(Protocol):
    """What the simulator needs from a renderer (``rnr_viz.scene.renderer.Renderer``)."""

    def render(self, T_world_cam: np.ndarray) -> Any: ...


class Simulator:
    """Discrete-action RGB-D simulator on a :class:`SceneMesh` (motion rule in the module docstring).

    Args:
        mesh: the scene.
        cfg: settings.
        renderer: an object with ``render(T_world_cam) -> RenderOutput``; None builds
            ``rnr_viz.scene.renderer.Renderer`` (imported lazily).
        render: False skips rendering altogether, for fast motion-only runs: observations then carry one shared,
            read-only pair of zero images.
    """

    def __init__(self, mesh: SceneMesh, cfg: SimConfig = SimConfig(), renderer: RendererLike | None = None,
                 render: bool = True) -> None:
        if cfg.forward_step <= 0 or cfg.turn_angle_deg <= 0 or cfg.noise_level < 0:
            raise ValueError(f"need forward_step > 0, turn_angle_deg > 0, noise_level >= 0; got {cfg}")
        self._mesh = mesh
        self.cfg = cfg
        self._K = Intrinsics.from_hfov(cfg.image_hw[0], cfg.image_hw[1], cfg.hfov_deg)
        self._grid = build_nav_grid(mesh, res=cfg.nav_res, agent_radius=cfg.agent_radius)
        self._geo = GeodesicCache(self._grid)
        self._render_enabled = render
        if render and renderer is None:
            from rnr_viz.scene.renderer import Renderer

            renderer = Renderer(mesh, self._K, antialias=cfg.antialias, max_depth=cfg.max_depth)
        self._renderer = renderer if render else None
        h, w = cfg.image_hw
        self._blank = (np.zeros((h, w, 3), np.uint8), np.zeros((h, w), np.float32))
        for a in self._blank:
            a.setflags(write=False)  # shared by every observation when rendering is off
        self.reseed(cfg.seed)
        self._use_actuation = cfg.actuation_noise
        self._use_odometry = cfg.odometry_noise
        self._pose: Pose2D | None = None
        self._steps = 0

    def reseed(self, seed: int | list[int]) -> None:
        """Restart the start-pose and both noise streams from ``seed`` (e.g. per episode, so results do not depend
        on the order episodes run in)."""
        s_pose, s_act, s_odo = np.random.SeedSequence(seed).spawn(3)
        self._rng = np.random.default_rng(s_pose)
        self._actuation = ActuationNoise(s_act)
        self._odometry = OdometryNoise(s_odo, level=self.cfg.noise_level)

    # ------------------------------------------------------------------------------------------------- properties

    @property
    def pose(self) -> Pose2D:
        """Ground-truth pose in the world frame (raises before reset)."""
        if self._pose is None:
            raise RuntimeError("no pose before reset()")
        return self._pose

    @property
    def nav_grid(self) -> NavGrid:
        return self._grid

    @property
    def mesh(self) -> SceneMesh:
        return self._mesh

    @property
    def intrinsics(self) -> Intrinsics:
        return self._K

    @property
    def step_count(self) -> int:
        """Steps since the last reset."""
        return self._steps

    @property
    def noise(self) -> tuple[bool, bool]:
        """(actuation noise on, odometry noise on)."""
        return self._use_actuation, self._use_odometry

    def set_noise(self, actuation: bool, odometry: bool) -> None:
        """Switch actuation and odometry noise on or off (their random streams continue)."""
        self._use_actuation, self._use_odometry = bool(actuation), bool(odometry)

    # ------------------------------------------------------------------------------------------------- queries

    def geodesic_distance(self, a_xz: Float[np.ndarray, "2"], b_xz: Float[np.ndarray, "2"]) -> float:
        """Shortest navigable path length between two world points, metres (inf if disconnected); cached per goal."""
        return geodesic_distance(self._grid, a_xz, b_xz, self._geo)

    def is_navigable(self, xz: Float[np.ndarray, "*N 2"]) -> bool | np.ndarray:
        return self._grid.is_navigable(xz)

    def sample_navigable_pose(self, rng: np.random.Generator | None = None, min_clearance: float = 0.0) -> Pose2D:
        """A random navigable position with clearance >= ``min_clearance`` metres and a uniform yaw."""
        rng = rng if rng is not None else self._rng
        x, z = sample_navigable_point(self._grid, rng, min_clearance)
        return Pose2D(float(x), float(z), wrap_angle(float(rng.uniform(-math.pi, math.pi))))

    def render_rgbd(self, T_world_cam: Float[np.ndarray, "4 4"]) -> Any:
        """Render any camera pose (OpenCV camera, world frame); returns the renderer's ``RenderOutput``."""
        if self._renderer is None:
            raise RuntimeError("rendering is disabled (Simulator(..., render=False))")
        return self._renderer.render(np.asarray(T_world_cam, dtype=np.float64))

    def observe(self, pose: Pose2D) -> tuple[UInt8[np.ndarray, "H W 3"], Float[np.ndarray, "H W"]]:
        """RGB (uint8) and z-depth (float32, metres) seen from ``pose`` without moving the agent."""
        if self._renderer is None:
            return self._blank
        out = self.render_rgbd(pose.camera_matrix(self._mesh.floor_y, self.cfg.camera_height))
        return out.rgb, out.depth

    # ------------------------------------------------------------------------------------------------- episode

    def reset(self, pose: Pose2D | None = None) -> Observation:
        """Place the agent (a random navigable pose when None) and return the first observation (zero odometry).

        Raises:
            ValueError: if ``pose`` is not navigable.
        """
        if pose is None:
            pose = self.sample_navigable_pose()
        elif not self._grid.is_navigable_xz(pose.x, pose.z):
            raise ValueError(f"reset pose ({pose.x:.3f}, {pose.z:.3f}) is not navigable")
        self._pose = Pose2D(float(pose.x), float(pose.z), wrap_angle(float(pose.yaw)))
        self._steps = 0
        return self._observation((0.0, 0.0, 0.0), collided=False)

    def step(self, action: Action) -> Observation:
        """Execute one action (motion rule in the module docstring) and return the new observation."""
        if self._pose is None:
            raise RuntimeError("step() before reset()")
        action = Action(action)
        prev = self._pose
        forward, left, dyaw = self._commanded_motion(action)
        length = math.hypot(forward, left)
        collided = False
        x, z = prev.x, prev.z
        if length > 1e-9:
            # (forward, left) in the pre-step agent frame -> world (x, z): forward = (-sin, -cos), left = (-cos, sin)
            c, s = math.cos(prev.yaw), math.sin(prev.yaw)
            x, z = self._slide(prev.x, prev.z, -s * forward - c * left, -c * forward + s * left)
            collided = math.hypot(x - prev.x, z - prev.z) < COLLISION_FRACTION * length
        self._pose = Pose2D(x, z, wrap_angle(prev.yaw + dyaw))
        self._steps += 1
        true_delta = _relative_odometry(prev, self._pose)
        reported = self._odometry.report(true_delta, action) if self._use_odometry else true_delta
        return self._observation(reported, collided)

    # ------------------------------------------------------------------------------------------------- internals

    def _commanded_motion(self, action: Action) -> tuple[float, float, float]:
        """(forward m, left m, dyaw rad) the body attempts: nominal, or the actuation-noise sample."""
        if action == Action.STOP:
            return 0.0, 0.0, 0.0
        if self._use_actuation:
            return self._actuation.sample_motion(action)
        if action == Action.MOVE_FORWARD:
            return self.cfg.forward_step, 0.0, 0.0
        turn = math.radians(self.cfg.turn_angle_deg)
        return 0.0, 0.0, turn if action == Action.TURN_LEFT else -turn

    def _slide(self, x: float, z: float, dx: float, dz: float) -> tuple[float, float]:
        """Walk the world displacement (dx, dz) from (x, z) in sub-steps, sliding along walls; returns the end."""
        grid = self._grid
        n = max(1, math.ceil(math.hypot(dx, dz) / SUBSTEP - 1e-9))
        sx, sz = dx / n, dz / n
        # fast path: the whole straight segment is navigable
        ts = np.arange(1, n + 1, dtype=np.float64)[:, None]
        path = np.array([x, z]) + ts * np.array([sx, sz])
        ok = grid.navigable_many(path)
        if ok.all():
            return float(path[-1, 0]), float(path[-1, 1])
        first_bad = int(np.argmin(ok))
        if first_bad > 0:
            x, z = float(path[first_bad - 1, 0]), float(path[first_bad - 1, 1])
        for _ in range(n - first_bad):
            if grid.is_navigable_xz(x + sx, z + sz):
                x, z = x + sx, z + sz
                continue
            gx, gz = grid.clearance_gradient(x, z)
            tx, tz = -gz, gx  # wall tangent
            a = sx * tx + sz * tz
            px, pz = a * tx, a * tz
            if math.hypot(px, pz) < 1e-9 or not grid.is_navigable_xz(x + px, z + pz):
                break  # stuck
            x, z = x + px, z + pz
        return x, z

    def _observation(self, odometry: tuple[float, float, float], collided: bool) -> Observation:
        rgb, depth = self.observe(self._pose)
        return Observation(rgb=rgb, depth=depth, odometry=tuple(float(v) for v in odometry), gt_pose=self._pose,
                           collided=bool(collided), step=self._steps)
