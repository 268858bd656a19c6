"""SceneMesh -> glTF (glb bytes) for the viewer's 3-D view: textured, tinted, with the ceiling split off.

Display only (the simulator's renderer ray-casts the SceneMesh itself). Faces are grouped by texture; each group becomes
one trimesh with ``TextureVisuals`` (repeating UVs, the glTF default sampler) and the per-face tint times the
renderer's baked shade as vertex colours (glTF multiplies ``COLOR_0`` by the base-colour texture, as the renderer
does), so under a plain ambient light the 3-D view has the agent's lighting. Horizontal faces high above the floor
form a separate "ceiling" glb, so the app can hide it and users see into the rooms from above.
"""

import io
from dataclasses import dataclass

import numpy as np
import trimesh
from jaxtyping import Bool, Float
from PIL import Image

from rnr_viz.scene.renderer import face_shade
from rnr_viz.scene.types import SceneMesh

CEILING_MIN_HEIGHT: float = 2.3
"""Horizontal faces whose centre lies this far or more above the floor count as ceiling, metres."""
HORIZONTAL_COS: float = 0.9
"""|normal_y| above this makes a face horizontal."""
SRGB_GAMMA: float = 2.2
"""Power law used to move vertex colours from sRGB to linear RGB."""


@dataclass(frozen=True)
class SceneGlbs:
    """The scene split for display: everything but the ceiling, and the ceiling (``None`` when it has no faces)."""

    body: bytes
    """glb of the walls, floors and furniture."""
    ceiling: bytes | None
    """glb of the ceiling faces, or None."""
    num_body_faces: int
    num_ceiling_faces: int


def face_normals(mesh: SceneMesh) -> Float[np.ndarray, "F 3"]:
    """Unit face normals (counter-clockwise winding), zero for degenerate faces."""
    tri = mesh.vertices[mesh.faces].astype(np.float64)
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    length = np.linalg.norm(n, axis=1, keepdims=True)
    return np.divide(n, length, out=np.zeros_like(n), where=length > 0)


def ceiling_mask(mesh: SceneMesh, min_height: float = CEILING_MIN_HEIGHT) -> Bool[np.ndarray, "F"]:
    """Horizontal faces whose centroid is at least ``min_height`` metres above ``mesh.floor_y``."""
    centroid_y = mesh.vertices[mesh.faces][:, :, 1].mean(1)
    horizontal = np.abs(face_normals(mesh)[:, 1]) > HORIZONTAL_COS
    return horizontal & (centroid_y >= mesh.floor_y + min_height)


def display_colors(mesh: SceneMesh) -> Float[np.ndarray, "F 3"]:
    """Per-face colour factor in *linear* RGB: the tint times the renderer's baked shade.

    glTF reads ``COLOR_0`` as linear and the base-colour texture as sRGB; since sRGB decoding is close to a power
    law, ``decode(texel) * decode(tint * shade)`` re-encodes to about ``texel * tint * shade``: the agent's colours.
    """
    srgb = np.clip(mesh.face_color * face_shade(mesh.vertices, mesh.faces)[:, None], 0.0, 1.0)
    return srgb**SRGB_GAMMA


def _group_trimesh(mesh: SceneMesh, face_ids: np.ndarray, texture: int, colors: np.ndarray) -> trimesh.Trimesh:
    """One trimesh of the given faces (unshared corners, per-face colour), textured if ``texture >= 0``."""
    corners = mesh.vertices[mesh.faces[face_ids]].reshape(-1, 3).astype(np.float64)
    faces = np.arange(len(corners), dtype=np.int64).reshape(-1, 3)
    rgba = np.empty((len(corners), 4), np.uint8)
    rgba[:, :3] = np.repeat(np.round(colors[face_ids] * 255.0).astype(np.uint8), 3, axis=0)
    rgba[:, 3] = 255
    # an explicit matte material: glTF's default one is fully metallic (black without an environment map)
    image = Image.fromarray(mesh.textures[texture]) if texture >= 0 else None
    material = trimesh.visual.material.PBRMaterial(baseColorTexture=image, metallicFactor=0.0, roughnessFactor=1.0)
    uv = mesh.face_uv[face_ids].reshape(-1, 2).astype(np.float64) if texture >= 0 else None
    visual = trimesh.visual.TextureVisuals(uv=uv, material=material)
    visual.vertex_attributes["color"] = rgba  # exported as COLOR_0, multiplied with the texture
    return trimesh.Trimesh(corners, faces, visual=visual, process=False)


def faces_to_glb(mesh: SceneMesh, face_ids: np.ndarray, colors: np.ndarray) -> bytes:
    """glb bytes of a subset of the mesh's faces, one primitive per texture (plus one untextured).

    Args:
        mesh: the scene.
        face_ids: faces to include.
        colors: (F, 3) linear colour factor of every face of ``mesh`` in [0, 1].
    """
    scene = trimesh.Scene()
    tex = mesh.face_texture[face_ids]
    for t in np.unique(tex):
        ids = face_ids[tex == t]
        scene.add_geometry(_group_trimesh(mesh, ids, int(t), colors), geom_name=f"tex{int(t)}")
    with io.BytesIO() as buf:
        scene.export(buf, file_type="glb")
        return buf.getvalue()


def scene_to_glbs(mesh: SceneMesh, ceiling_min_height: float = CEILING_MIN_HEIGHT) -> SceneGlbs:
    """Split and convert a scene for display.

    Args:
        mesh: the scene (world frame, +Y up).
        ceiling_min_height: height above the floor from which horizontal faces are ceiling, metres.

    Raises:
        ValueError: for a mesh without faces.
    """
    if mesh.num_faces == 0:
        raise ValueError(f"scene {mesh.name!r} has no faces to display")
    is_ceiling = ceiling_mask(mesh, ceiling_min_height)
    body_ids = np.flatnonzero(~is_ceiling)
    ceiling_ids = np.flatnonzero(is_ceiling)
    if len(body_ids) == 0:
        raise ValueError(f"scene {mesh.name!r} has only ceiling faces (horizontal, >= {ceiling_min_height} m up)")
    colors = display_colors(mesh)
    return SceneGlbs(
        body=faces_to_glb(mesh, body_ids, colors),
        ceiling=faces_to_glb(mesh, ceiling_ids, colors) if len(ceiling_ids) else None,
        num_body_faces=len(body_ids),
        num_ceiling_faces=len(ceiling_ids),
    )
