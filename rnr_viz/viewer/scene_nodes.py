"""Scene-tree node names of the 3-D view and the small ``draw_*`` helpers that write them (viewer, style anchor A9).

Every node the app draws is named here, so panels and tests never spell a path. Drawing is stateless: each helper
(re)creates its node from values, and viser replaces a node that is added again under the same name.
"""

import math
from typing import Final

import numpy as np
import viser
from jaxtyping import Float, UInt8

from rnr_viz.geometry.camera import Intrinsics
from rnr_viz.geometry.transforms import Pose2D, matrix_to_quat_wxyz
from rnr_viz.viewer.mesh_view import SceneGlbs

# --- node names (issue 6 adds the map, plan and goal nodes under these roots) ---
AMBIENT_LIGHT: Final = "/lights/ambient"
"""The 3-D view's only light (the mesh colours carry the baked shade)."""
MESH: Final = "/world/mesh"
"""The scene without its ceiling."""
CEILING: Final = "/world/ceiling"
"""The ceiling faces, hidden unless 'Show ceiling' is ticked."""
AGENT_FRUSTUM: Final = "/agent/frustum"
"""The agent's camera frustum with its current RGB image, at the ground-truth pose."""
AGENT_BODY: Final = "/agent/body"
"""A cylinder of the agent's radius from the floor to the camera, at the ground-truth position."""
GT_PATH: Final = "/paths/ground_truth"
"""The agent's ground-truth trajectory."""
ODOMETRY_PATH: Final = "/paths/odometry"
"""Dead-reckoned trajectory from the (noisy) odometry (issue 6)."""
ESTIMATED_PATH: Final = "/paths/estimated"
"""Trajectory tracked by the RNR-Map localizer (issue 6)."""
GOAL_FRUSTUM: Final = "/goal/frustum"
"""The goal pose and image (issue 6)."""
MAP_LATENT: Final = "/map/latent"
"""Latent-map PCA floor layer (issue 6)."""
MAP_HEATMAP: Final = "/map/heatmap"
"""Localization heatmap floor layer (issue 6)."""
PLAN_GRAPH: Final = "/plan/graph"
"""Voronoi graph with the chosen node (issue 6)."""
PLAN_PATH: Final = "/plan/path"
"""Planned path (issue 6)."""

# --- colours (RGB 0-255), one per trajectory kind ---
GT_PATH_COLOR: Final = (40, 200, 90)
ODOMETRY_PATH_COLOR: Final = (240, 160, 40)
ESTIMATED_PATH_COLOR: Final = (60, 140, 255)
AGENT_COLOR: Final = (230, 40, 60)

_Z_TO_Y_WXYZ: Final = np.array([math.cos(math.pi / 4), math.sin(math.pi / 4), 0.0, 0.0])
"""Rotation by 90 deg about +X: viser's cylinder axis (+Z) to the world's up (+Y)."""
PATH_LIFT: Final = 0.03
"""Height of drawn paths above the floor, metres (keeps them from z-fighting the floor)."""


def draw_scene(server: viser.ViserServer, glbs: SceneGlbs, show_ceiling: bool) -> tuple[viser.GlbHandle, viser.GlbHandle | None]:
    """Add the scene body and (if any) its ceiling; returns their handles (ceiling ``None`` when absent)."""
    body = server.scene.add_glb(MESH, glbs.body, cast_shadow=False, receive_shadow=False)
    ceiling = None
    if glbs.ceiling is not None:
        ceiling = server.scene.add_glb(CEILING, glbs.ceiling, visible=show_ceiling, cast_shadow=False,
                                       receive_shadow=False)
    return body, ceiling


def frustum_pose(T_world_cam: Float[np.ndarray, "4 4"]) -> tuple[np.ndarray, np.ndarray]:
    """(wxyz, position) of a viser frustum from ``T_world_cam`` (camera -> world; both use the OpenCV camera)."""
    return matrix_to_quat_wxyz(T_world_cam[:3, :3]), np.asarray(T_world_cam[:3, 3], dtype=np.float64)


def draw_frustum(
    server: viser.ViserServer,
    name: str,
    T_world_cam: Float[np.ndarray, "4 4"],
    K: Intrinsics,
    image: UInt8[np.ndarray, "H W 3"] | None,
    color: tuple[int, int, int] = AGENT_COLOR,
    scale: float = 0.45,
) -> viser.CameraFrustumHandle:
    """Add (or replace) a camera frustum at ``T_world_cam`` (camera -> world) showing ``image``."""
    wxyz, position = frustum_pose(T_world_cam)
    vfov = 2.0 * math.atan(K.height / (2.0 * K.fy))
    return server.scene.add_camera_frustum(
        name, fov=vfov, aspect=K.width / K.height, scale=scale, thickness=0.015, color=color, image=image,
        format="jpeg", wxyz=wxyz, position=position, cast_shadow=False, receive_shadow=False,
    )


def update_frustum(
    handle: viser.CameraFrustumHandle, T_world_cam: Float[np.ndarray, "4 4"], image: UInt8[np.ndarray, "H W 3"]
) -> None:
    """Move an existing frustum to ``T_world_cam`` (camera -> world) and show a new image."""
    handle.wxyz, handle.position = frustum_pose(T_world_cam)
    handle.image = image


def draw_agent_body(server: viser.ViserServer, radius: float, height: float) -> viser.CylinderHandle:
    """Add the agent's body: a vertical cylinder (moved with :func:`place_agent_body`)."""
    return server.scene.add_cylinder(AGENT_BODY, radius=radius, height=height, color=AGENT_COLOR,
                                     wxyz=_Z_TO_Y_WXYZ, cast_shadow=False, receive_shadow=False)


def place_agent_body(handle: viser.CylinderHandle, pose: Pose2D, floor_y: float, height: float) -> None:
    """Stand the body cylinder on the floor at ``pose`` (world frame)."""
    handle.position = np.array([pose.x, floor_y + 0.5 * height, pose.z])


def path_segments(poses: list[Pose2D], y: float) -> Float[np.ndarray, "N 2 3"]:
    """Consecutive world-frame positions of a planar trajectory as line segments at height ``y``.

    A single pose gives one zero-length segment, so the node always exists.
    """
    if not poses:
        raise ValueError("a path needs at least one pose")
    p = np.array([[pose.x, y, pose.z] for pose in poses], dtype=np.float32)
    if len(p) == 1:
        p = np.concatenate([p, p])
    return np.stack([p[:-1], p[1:]], axis=1)


def draw_path(
    server: viser.ViserServer, name: str, poses: list[Pose2D], floor_y: float, color: tuple[int, int, int]
) -> viser.LineSegmentsHandle:
    """Add (or replace) a trajectory drawn just above the floor (world frame)."""
    return server.scene.add_line_segments(
        name, path_segments(poses, floor_y + PATH_LIFT), colors=color, thickness=4.0, thickness_units="screen"
    )


# --- issue 6: goal, floor layers, plan ---
GOAL_COLOR: Final = (250, 200, 30)
QUERY_COLOR: Final = (200, 80, 255)
QUERY_FRUSTUM: Final = "/query/frustum"
"""The last query image at its known (clicked) or predicted (localized) pose."""
LAYER_LIFT: Final = 0.015
"""Height of the floor layers above the floor, metres (below the paths)."""
_RX90: Final = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
"""viser image nodes show rows along local +Y and columns along +X; this lays them on the floor, rows along +Z."""


def floor_layer_pose(T_world_map: Pose2D, cells: int, cell_size: float, floor_y: float) -> tuple[np.ndarray, np.ndarray]:
    """(wxyz, position) of a (cells x cells) map image laid on the floor: row -> +Z_map, col -> +X_map.

    The image centre sits half a cell before the anchor cell's centre (cell (Hm//2, Wm//2) is the map origin).
    """
    R = T_world_map.to_matrix()[:3, :3] @ _RX90
    half = (cells / 2.0 - 0.5 - cells // 2) * cell_size
    cx, cz = T_world_map.apply(np.array([half, half]))
    return matrix_to_quat_wxyz(R), np.array([cx, floor_y + LAYER_LIFT, cz])


def draw_floor_layer(
    server: viser.ViserServer, name: str, rgba: UInt8[np.ndarray, "h w 4"], T_world_map: Pose2D, cells: int,
    cell_size: float, floor_y: float, visible: bool,
) -> viser.ImageHandle:
    """Add (or replace) a map-sized RGBA image on the floor, placed with the map frame's ``T_world_map``."""
    wxyz, position = floor_layer_pose(T_world_map, cells, cell_size, floor_y)
    side = cells * cell_size
    return server.scene.add_image(name, rgba, side, side, format="png", wxyz=wxyz, position=position,
                                  visible=visible, cast_shadow=False, receive_shadow=False)


def draw_plan(
    server: viser.ViserServer, nodes_xz: np.ndarray | None, edges: np.ndarray | None, node_rgb: np.ndarray | None,
    chosen: int | None, path_xz: np.ndarray | None, floor_y: float, visible: bool,
) -> None:
    """Draw the agent's graph (edges, nodes coloured by score, the chosen node) and planned path (world frame);
    parts that are missing are removed (a step without a plan shows none, not an older one)."""
    y = floor_y + 2 * PATH_LIFT
    drawn: set[str] = set()
    if nodes_xz is not None and len(nodes_xz):
        p = np.column_stack([nodes_xz[:, 0], np.full(len(nodes_xz), y), nodes_xz[:, 1]]).astype(np.float32)
        colors = node_rgb if node_rgb is not None else np.tile(np.array([[200, 200, 200]], np.uint8), (len(p), 1))
        server.scene.add_point_cloud(f"{PLAN_GRAPH}/nodes", p, colors, point_size=0.12, point_shape="circle",
                                     visible=visible)
        drawn.add(f"{PLAN_GRAPH}/nodes")
        if edges is not None and len(edges):
            server.scene.add_line_segments(f"{PLAN_GRAPH}/edges", p[edges], colors=(150, 150, 150), thickness=2.0,
                                           thickness_units="screen", visible=visible)
            drawn.add(f"{PLAN_GRAPH}/edges")
        if chosen is not None and 0 <= chosen < len(p):
            server.scene.add_icosphere(f"{PLAN_GRAPH}/chosen", radius=0.12, color=GOAL_COLOR, position=p[chosen],
                                       visible=visible)
            drawn.add(f"{PLAN_GRAPH}/chosen")
    if path_xz is not None and len(path_xz) >= 2:
        q = np.column_stack([path_xz[:, 0], np.full(len(path_xz), y), path_xz[:, 1]]).astype(np.float32)
        server.scene.add_line_segments(PLAN_PATH, np.stack([q[:-1], q[1:]], 1), colors=GOAL_COLOR, thickness=4.0,
                                       thickness_units="screen", visible=visible)
        drawn.add(PLAN_PATH)
    for name in PLAN_NODES:
        if name not in drawn:
            server.scene.remove_by_name(name)


PLAN_NODES: Final = (f"{PLAN_GRAPH}/nodes", f"{PLAN_GRAPH}/edges", f"{PLAN_GRAPH}/chosen", PLAN_PATH)
"""Every scene node :func:`draw_plan` may add."""
