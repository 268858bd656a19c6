"""Data types shared by the scene layer: the renderable mesh, actions, agent state and observations."""

import enum
from dataclasses import dataclass, field

import numpy as np
from jaxtyping import Float, Int, UInt8

from rnr_viz.geometry.transforms import Pose2D


class Action(enum.IntEnum):
    """Discrete actions (Habitat / RNR-Map convention)."""

    STOP = 0
    MOVE_FORWARD = 1
    TURN_LEFT = 2
    TURN_RIGHT = 3


@dataclass
class SceneMesh:
    """A triangle mesh in the world frame (+Y up, metres) with what the renderer needs to colour it.

    Colour of a hit = ``face_color[f] * texture[face_texture[f]](uv)`` (texture term 1 when ``face_texture[f] < 0``),
    times a view-independent shade the renderer bakes from the geometry.
    """

    vertices: Float[np.ndarray, "V 3"]
    """Vertex positions, world frame, float32."""
    faces: Int[np.ndarray, "F 3"]
    """Triangle vertex indices, int32."""
    face_uv: Float[np.ndarray, "F 3 2"]
    """Texture coordinates of each triangle corner (texture space repeats with period 1), float32."""
    face_texture: Int[np.ndarray, "F"]
    """Index into ``textures`` per face, -1 for untextured, int32."""
    face_color: Float[np.ndarray, "F 3"]
    """Base colour (tint) per face in [0, 1], float32."""
    textures: UInt8[np.ndarray, "T S S 3"]
    """Stacked square RGB textures (T may be 0)."""
    floor_y: float = 0.0
    """Height of the main floor, metres."""
    name: str = "scene"
    metadata: dict = field(default_factory=dict)
    """Free-form data from the generator (rooms, doors, furniture) for floor plans."""

    @property
    def num_faces(self) -> int:
        return int(self.faces.shape[0])

    def bounds(self) -> Float[np.ndarray, "2 3"]:
        return np.stack([self.vertices.min(0), self.vertices.max(0)])


@dataclass(frozen=True)
class AgentState:
    """Ground-truth agent state: planar pose in the world frame (the agent stands on the scene floor)."""

    pose: Pose2D


@dataclass(frozen=True)
class Observation:
    """What the agent receives after reset or a step."""

    rgb: UInt8[np.ndarray, "H W 3"]
    depth: Float[np.ndarray, "H W"]
    """z-depth, metres, 0 = invalid, clipped at MAX_DEPTH."""
    odometry: tuple[float, float, float]
    """Reported (noisy if enabled) pose change of the last step (forward m, left m, dyaw rad); zeros after reset."""
    gt_pose: Pose2D
    """Ground-truth pose in the world frame (privileged; for metrics and display)."""
    collided: bool = False
    step: int = 0
