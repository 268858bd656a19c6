"""Frames, axes, units and grid indexing for all of rnr-viz (the one place they are defined).

World frame ``world`` (Habitat's): right-handed, **+Y up**, metres, radians. Scenes (ours and users' meshes after
their up-axis conversion) have their floor near ``y = floor_y``. The floor plane is spanned by X and Z.

Agent frame ``agent`` (Habitat's): origin on the floor under the camera, +Y up, the agent **looks along -Z**, +X is
its right. Its planar pose is ``Pose2D(x, z, yaw)``: position on the floor plane and the rotation about +Y. ``yaw = 0``
looks along world -Z; positive yaw turns left (counter-clockwise seen from above). Forward in world (x, z) is
``(-sin yaw, -cos yaw)``, left is ``(-cos yaw, sin yaw)``.

Camera frame ``cam``: **OpenCV** (+X right, +Y down, +Z forward, as viser), mounted ``CAMERA_HEIGHT`` above the agent
origin with no tilt: ``R_agent_cam = diag(1, -1, -1)``, ``t_agent_cam = (0, CAMERA_HEIGHT, 0)``.

Images: sizes are always ``(H, W)``. Pixel ``(row v, col u)`` has its centre at image coordinates ``(u + 0.5, v + 0.5)``;
intrinsics ``K = [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]`` with ``cx = W / 2``, ``cy = H / 2``; HFOV 90 deg gives
``fx = W / 2``. **Depth is z-depth** (along the optical axis), metres; ``0`` marks an invalid pixel (no hit); hits
beyond ``MAX_DEPTH`` are clipped to it. RGB is uint8 (H, W, 3) in the simulator and float in [0, 1] in the model.

Odometry: a step's relative pose change in the previous agent frame, ``(forward m, left m, dyaw rad)``.

Map frame ``map``: a planar frame anchored at a pose (the episode's first pose, as in the paper): ``T_world_map`` is a
``Pose2D``; map coordinates ``(x_m, z_m)`` follow the agent conventions (the anchor looks along -Z_m); heights are
metres above the floor. Map cells: ``row = round(z_m / s) + Hm // 2``, ``col = round(x_m / s) + Wm // 2`` with
``s = MAP_CELL_SIZE`` (so the anchor sits at the centre of cell (Hm//2, Wm//2) and looks towards row 0). Rows grow with
+Z and columns with +X, so a map drawn as an image is the top-down view from above, unmirrored.

Navigation grid (``scene.navigability``): ``row = floor((z - origin_z) / res)``, ``col = floor((x - origin_x) / res)``,
cell centre at ``origin + (index + 0.5) * res``; same orientation as the map.

Quaternions: ``wxyz`` everywhere inside rnr-viz (viser's order). Habitat episode files store ``[x, y, z, w]``:
convert only in ``tasks.episodes`` at the file boundary.
"""

import math

CAMERA_HEIGHT: float = 1.25
"""Camera height above the floor, metres."""
IMAGE_HW: tuple[int, int] = (128, 128)
"""Default observation size (H, W), pixels."""
HFOV_DEG: float = 90.0
"""Default horizontal field of view, degrees."""
MAX_DEPTH: float = 10.0
"""Depth clipping distance, metres."""
MAP_CELLS: int = 128
"""RNR-Map side length, cells."""
MAP_CELL_SIZE: float = 0.25
"""RNR-Map cell size, metres."""
LATENT_DIM: int = 32
"""RNR-Map channels."""
NAV_RES: float = 0.05
"""Navigability grid resolution, metres."""
AGENT_RADIUS: float = 0.1
"""Agent body radius, metres."""
AGENT_BAND: tuple[float, float] = (0.1, 1.5)
"""Height band above the floor whose obstacles block the agent, metres."""
FORWARD_STEP: float = 0.25
"""MOVE_FORWARD distance, metres."""
TURN_ANGLE: float = math.radians(10.0)
"""TURN_LEFT / TURN_RIGHT angle, radians."""
MAX_EPISODE_STEPS: int = 500
"""Episode step limit."""
SUCCESS_DISTANCE: float = 1.0
"""Success radius of both success rules, metres."""
