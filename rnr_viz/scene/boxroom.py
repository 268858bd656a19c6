"""A tiny procedural box room (floor, ceiling, four walls, optional box obstacle) for tests and examples."""

import numpy as np

from rnr_viz.scene.types import SceneMesh


def _quad(p0: np.ndarray, p1: np.ndarray, p2: np.ndarray, p3: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two triangles (p0, p1, p2), (p0, p2, p3) and their corner positions."""
    tri = np.array([[p0, p1, p2], [p0, p2, p3]], dtype=np.float32)
    return tri


def _box_faces(lo: np.ndarray, hi: np.ndarray, inward: bool) -> list[np.ndarray]:
    """Six quads of an axis-aligned box, normals pointing out (or in when ``inward``)."""
    x0, y0, z0 = lo
    x1, y1, z1 = hi
    c = lambda x, y, z: np.array([x, y, z], dtype=np.float32)  # noqa: E731
    quads = [
        (c(x0, y0, z0), c(x1, y0, z0), c(x1, y0, z1), c(x0, y0, z1)),  # bottom (normal -Y)
        (c(x0, y1, z0), c(x0, y1, z1), c(x1, y1, z1), c(x1, y1, z0)),  # top (+Y)
        (c(x0, y0, z0), c(x0, y0, z1), c(x0, y1, z1), c(x0, y1, z0)),  # -X
        (c(x1, y0, z0), c(x1, y1, z0), c(x1, y1, z1), c(x1, y0, z1)),  # +X
        (c(x0, y0, z0), c(x0, y1, z0), c(x1, y1, z0), c(x1, y0, z0)),  # -Z
        (c(x0, y0, z1), c(x1, y0, z1), c(x1, y1, z1), c(x0, y1, z1)),  # +Z
    ]
    out = []
    for q in quads:
        tri = _quad(*q)
        if inward:
            tri = tri[:, ::-1]
        out.append(tri)
    return out


def _checker(size: int, period: int, a: tuple[int, int, int], b: tuple[int, int, int]) -> np.ndarray:
    yy, xx = np.mgrid[:size, :size]
    mask = ((yy // period + xx // period) % 2).astype(bool)
    tex = np.empty((size, size, 3), np.uint8)
    tex[mask] = a
    tex[~mask] = b
    return tex


def make_box_room(
    size_xz: tuple[float, float] = (4.0, 5.0),
    height: float = 2.6,
    obstacle: tuple[float, float, float, float] | None = (0.8, 0.8, 1.6, 1.4),
    obstacle_height: float = 0.8,
) -> SceneMesh:
    """A closed room spanning x in [0, sx], z in [0, sz], floor at y = 0, optional box obstacle.

    Args:
        size_xz: room extent along x and z, metres.
        height: ceiling height, metres.
        obstacle: (x0, z0, x1, z1) footprint of a box on the floor, metres, or None.
        obstacle_height: box height, metres.

    Each of the six room surfaces and the box gets its own texture and tint, so views are distinguishable.
    """
    sx, sz = size_xz
    tris = _box_faces(np.array([0.0, 0.0, 0.0]), np.array([sx, height, sz]), inward=True)
    groups = [0, 1, 2, 3, 4, 5]  # texture per room surface
    if obstacle is not None:
        x0, z0, x1, z1 = obstacle
        box = _box_faces(np.array([x0, 0.0, z0]), np.array([x1, obstacle_height, z1]), inward=False)
        tris += box[1:]  # no bottom face
        groups += [6] * 5
    faces_xyz = np.concatenate(tris, 0)  # (F, 3, 3)
    face_group = np.repeat(np.array(groups), 2)
    vertices = faces_xyz.reshape(-1, 3).astype(np.float32)
    faces = np.arange(len(vertices), dtype=np.int32).reshape(-1, 3)
    # world-space UVs with a 1 m period: project each face on its dominant plane
    n = np.cross(faces_xyz[:, 1] - faces_xyz[:, 0], faces_xyz[:, 2] - faces_xyz[:, 0])
    axis = np.abs(n).argmax(1)
    uv = np.empty((len(faces), 3, 2), np.float32)
    for i, a in enumerate(axis):
        keep = [k for k in range(3) if k != a]
        uv[i] = faces_xyz[i][:, keep]
    rng = np.random.default_rng(0)
    palette = rng.uniform(0.2, 1.0, size=(7, 3)).astype(np.float32)
    textures = np.stack([_checker(64, 8 + 4 * k, (230, 230, 230), (90 + 15 * k, 80, 70)) for k in range(7)])
    return SceneMesh(
        vertices=vertices,
        faces=faces,
        face_uv=uv,
        face_texture=face_group.astype(np.int32),
        face_color=palette[face_group],
        textures=textures,
        floor_y=0.0,
        name="box_room",
    )
