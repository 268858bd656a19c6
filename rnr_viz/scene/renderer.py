"""RGB-D ray-cast renderer of a :class:`SceneMesh` (the Habitat simulator's sensor, which the paper's data come from).

Embree (``embreex``) casts one ray per pixel through the pixel centre; depth is z-depth (the camera rays have z = 1 in
the camera frame, so the ray parameter ``t`` *is* the z-depth). Colour of a hit:
``texel(uv) * face_color * shade``, where ``uv`` is the barycentric interpolation of the face's corner UVs wrapped
with period 1 (texel row ``(1 - frac(v)) * S``, column ``frac(u) * S``: the trimesh / OpenGL convention), the texel is
looked up nearest (default) or bilinearly, and ``shade`` is a view-independent factor baked per face at construction:
``(0.55 + 0.45 * |n . l|) * (1 - 0.2 * max(0, -n_y))`` for the fixed light direction ``l`` (from above, slightly
oblique, so walls of different orientation differ) and the unit face normal ``n``; the absolute value keeps
single-sided meshes with flipped normals lit, the second factor darkens ceilings and downward faces. No headlight.

Anti-aliasing ``k``: colour is rendered at ``(k H, k W)`` and box-averaged; depth and face ids are those of the ray
through the pixel centre (the centre sub-sample for odd ``k``, an extra base-resolution cast for even ``k``), so they
equal a non-anti-aliased render's.

Embree's ``run`` loops over rays on the calling thread (embreex exposes no thread option; the BVH build at
construction may use several TBB threads). A ``Renderer`` holds no per-call buffers, so one instance may be used from
several threads.
"""

from dataclasses import dataclass
from typing import Literal

import numpy as np
from embreex import mesh_construction, rtcore_scene
from jaxtyping import Float, Int, UInt8

from rnr_viz.conventions import MAX_DEPTH
from rnr_viz.geometry.camera import Intrinsics, camera_rays
from rnr_viz.scene.types import SceneMesh

LIGHT_DIR: tuple[float, float, float] = (0.35, 0.85, 0.4)
"""Direction towards the fixed light (world frame, normalised at use)."""
AMBIENT: float = 0.55
"""Shade of a face perpendicular to the light."""
DIFFUSE: float = 0.45
"""Extra shade of a face facing the light."""
DOWN_DARKEN: float = 0.2
"""Darkening of a face whose normal points straight down."""
_MISS_T: float = 1e30
"""Embree reports misses with tfar ~ 1e37; anything above this is a miss."""


@dataclass(frozen=True)
class RenderOutput:
    """One rendered view."""

    rgb: UInt8[np.ndarray, "H W 3"]
    """Colour, uint8; black where no surface is hit."""
    depth: Float[np.ndarray, "H W"]
    """z-depth, metres, float32; 0 = no hit; clipped to max_depth."""
    face_id: Int[np.ndarray, "H W"]
    """Index of the hit triangle, int32; -1 = no hit."""


def face_shade(vertices: Float[np.ndarray, "V 3"], faces: Int[np.ndarray, "F 3"]) -> Float[np.ndarray, "F"]:
    """The baked view-independent shade of every face (formula in the module docstring)."""
    tri = vertices.astype(np.float64)[faces]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    norm = np.linalg.norm(n, axis=1, keepdims=True)
    n = np.divide(n, norm, out=np.zeros_like(n), where=norm > 0)
    light = np.asarray(LIGHT_DIR) / np.linalg.norm(LIGHT_DIR)
    shade = (AMBIENT + DIFFUSE * np.abs(n @ light)) * (1.0 - DOWN_DARKEN * np.maximum(0.0, -n[:, 1]))
    return shade.astype(np.float32)


@dataclass(frozen=True)
class _Shared:
    """What all renderers of one mesh share: the Embree scene and per-face colour tables (row F = 'no hit')."""

    scene: rtcore_scene.EmbreeScene
    num_faces: int
    uv_table: Float[np.ndarray, "F+1 6"]
    """Corner-0 UV and the two UV edge vectors per face."""
    tex_base: Int[np.ndarray, "F+1"]
    """Flat offset of the face's texture in ``texels`` (the white texture for untextured faces)."""
    scale: Float[np.ndarray, "F+1 3"]
    """face_color * shade * (1 / 255 for texel bytes); zeros for 'no hit'."""
    texels: UInt8[np.ndarray, "N 3"]
    """Stacked textures, flattened, plus one white texture."""
    size: int
    """Texture side, texels."""


def _validate(mesh: SceneMesh) -> None:
    """Raise ValueError on a mesh the renderer cannot draw."""
    F = mesh.num_faces
    if F == 0:
        raise ValueError(f"cannot render scene {mesh.name!r}: it has no faces")
    if mesh.faces.min() < 0 or mesh.faces.max() >= len(mesh.vertices):
        raise ValueError(f"scene {mesh.name!r}: face indices outside [0, {len(mesh.vertices)})")
    for name, arr, shape in (("face_uv", mesh.face_uv, (F, 3, 2)), ("face_texture", mesh.face_texture, (F,)),
                             ("face_color", mesh.face_color, (F, 3))):
        if arr.shape != shape:
            raise ValueError(f"scene {mesh.name!r}: {name} has shape {arr.shape}, expected {shape}")
    n_tex = int(mesh.textures.shape[0])
    if n_tex and (mesh.textures.ndim != 4 or mesh.textures.shape[1] != mesh.textures.shape[2]
                  or mesh.textures.shape[3] != 3):
        raise ValueError(f"textures must be (T, S, S, 3), got {mesh.textures.shape}")
    if mesh.face_texture.max(initial=-1) >= n_tex:
        raise ValueError(f"scene {mesh.name!r}: face_texture refers to texture {mesh.face_texture.max()} of {n_tex}")


def _build_shared(mesh: SceneMesh) -> _Shared:
    _validate(mesh)
    vertices = np.ascontiguousarray(mesh.vertices, np.float32)
    faces = np.ascontiguousarray(mesh.faces, np.int32)
    scene = rtcore_scene.EmbreeScene()
    mesh_construction.TriangleMesh(scene, vertices, faces)
    n_tex = int(mesh.textures.shape[0])
    size = int(mesh.textures.shape[1]) if n_tex else 1
    texels = np.concatenate([mesh.textures.reshape(-1, 3).astype(np.uint8), np.full((size * size, 3), 255, np.uint8)])
    tex_idx = np.where(mesh.face_texture < 0, n_tex, mesh.face_texture).astype(np.int64)
    tex_base = np.append(tex_idx * size * size, n_tex * size * size).astype(np.int32)
    fuv = mesh.face_uv.astype(np.float64)
    uv_table = np.concatenate([fuv[:, 0], fuv[:, 1] - fuv[:, 0], fuv[:, 2] - fuv[:, 0]], 1)
    uv_table = np.concatenate([uv_table, np.zeros((1, 6))]).astype(np.float32)
    scale = mesh.face_color.astype(np.float32) * face_shade(vertices, faces)[:, None] / 255.0
    scale = np.concatenate([scale, np.zeros((1, 3), np.float32)]).astype(np.float32)
    return _Shared(scene, mesh.num_faces, uv_table, tex_base, scale, np.ascontiguousarray(texels), size)


def _box_average(sub: Float[np.ndarray, "H k W k 3"]) -> Float[np.ndarray, "H W 3"]:
    """Mean over the k x k sub-samples (sums of strided views: ~6x faster than ``mean((1, 3))``)."""
    k = sub.shape[1]
    acc = sub[:, 0, :, 0].copy()
    for i in range(k):
        for j in range(k):
            if i or j:
                acc += sub[:, i, :, j]
    acc *= 1.0 / (k * k)
    return acc


class Renderer:
    """Renders RGB, z-depth and face ids of a mesh from OpenCV cameras ``T_world_cam`` (see module docstring).

    Args:
        mesh: the scene (world frame).
        K: intrinsics of the output images.
        antialias: supersampling factor per axis for the colour (1 = off).
        max_depth: depth clipping distance, metres.
        texture_filter: "nearest" or "bilinear" texel lookup.
    """

    def __init__(self, mesh: SceneMesh, K: Intrinsics, antialias: int = 1, max_depth: float = MAX_DEPTH,
                 texture_filter: Literal["nearest", "bilinear"] = "nearest") -> None:
        self._init(_build_shared(mesh), K, antialias, max_depth, texture_filter)

    def _init(self, shared: _Shared, K: Intrinsics, antialias: int, max_depth: float, texture_filter: str) -> None:
        if int(antialias) != antialias or antialias < 1:
            raise ValueError(f"antialias must be a positive integer, got {antialias}")
        if not max_depth > 0:
            raise ValueError(f"max_depth must be positive, got {max_depth}")
        if texture_filter not in ("nearest", "bilinear"):
            raise ValueError(f"texture_filter must be 'nearest' or 'bilinear', got {texture_filter!r}")
        if K.height < 1 or K.width < 1:
            raise ValueError(f"image size must be positive, got {K.hw}")
        self._shared = shared
        self.K = K
        self.antialias = int(antialias)
        self.max_depth = float(max_depth)
        self.texture_filter = texture_filter
        k = self.antialias
        self._rays_colour = camera_rays(K.scaled(K.height * k, K.width * k)).reshape(-1, 3).astype(np.float32)
        self._rays_depth = camera_rays(K).reshape(-1, 3).astype(np.float32) if k % 2 == 0 else None
        if k > 1 and k % 2 == 1:  # the centre sub-sample of each pixel
            grid = np.arange(K.height * k * K.width * k).reshape(K.height, k, K.width, k)
            self._centre = grid[:, k // 2, :, k // 2].reshape(-1)
        else:
            self._centre = None

    def with_intrinsics(self, K: Intrinsics, antialias: int | None = None) -> "Renderer":
        """A renderer for other intrinsics (and optionally anti-aliasing) sharing this one's Embree scene."""
        other = Renderer.__new__(Renderer)
        aa = self.antialias if antialias is None else antialias
        other._init(self._shared, K, aa, self.max_depth, self.texture_filter)
        return other

    @property
    def num_faces(self) -> int:
        return self._shared.num_faces

    def render_rays(self, origins: Float[np.ndarray, "N 3"], dirs: Float[np.ndarray, "N 3"]
                    ) -> tuple[Float[np.ndarray, "N"], Int[np.ndarray, "N"], Float[np.ndarray, "N"],
                               Float[np.ndarray, "N"]]:
        """Closest hit of each ray (world frame; both faces of a triangle are hit).

        Returns:
            ``t`` (float32, in units of ``|dir|``; inf on a miss), face id (int32, -1 on a miss) and barycentric
            ``u, v`` (float32; hit point ``(1 - u - v) p0 + u p1 + v p2``).
        """
        o = np.ascontiguousarray(origins, np.float32)
        d = np.ascontiguousarray(dirs, np.float32)
        if o.ndim != 2 or o.shape[1] != 3 or d.shape != o.shape:
            raise ValueError(f"origins and dirs must both be (N, 3), got {o.shape} and {d.shape}")
        hit = self._shared.scene.run(o, d, output=1)
        t = hit["tfar"]
        t[t > _MISS_T] = np.inf
        return t, hit["primID"], hit["u"], hit["v"]

    def _cast(self, R: np.ndarray, origin: np.ndarray, rays_cam: np.ndarray) -> dict[str, np.ndarray]:
        # dirs = rays_cam @ R.T written out elementwise: numpy's matmul hands (N, 3) @ (3, 3) with large N to a
        # multi-threaded BLAS, which was 300x slower on a process pinned to one core (15 ms for N = 65536)
        dirs = rays_cam[:, 0:1] * R[:, 0]
        dirs += rays_cam[:, 1:2] * R[:, 1]
        dirs += rays_cam[:, 2:3] * R[:, 2]
        origins = np.broadcast_to(origin, dirs.shape).copy()
        return self._shared.scene.run(origins, dirs, output=1)

    def _colour(self, prim: np.ndarray, u: np.ndarray, v: np.ndarray) -> Float[np.ndarray, "N 3"]:
        """Linear colour in [0, 1] per ray from Embree hit fields (prim -1 -> black)."""
        sh = self._shared
        tab = sh.uv_table[prim]
        uu = tab[:, 0] + u * tab[:, 2] + v * tab[:, 4]
        vv = tab[:, 1] + u * tab[:, 3] + v * tab[:, 5]
        s = sh.size
        base = sh.tex_base[prim]
        if self.texture_filter == "nearest":
            col = ((uu - np.floor(uu)) * s).astype(np.int32)
            row = ((np.ceil(vv) - vv) * s).astype(np.int32)  # (1 - frac(v)) * S
            np.clip(col, 0, s - 1, out=col)
            np.clip(row, 0, s - 1, out=row)
            tex = sh.texels[base + row * s + col].astype(np.float32)
        else:
            tex = self._bilinear(base, uu, vv)
        tex *= sh.scale[prim]
        return tex

    def _bilinear(self, base: np.ndarray, uu: np.ndarray, vv: np.ndarray) -> Float[np.ndarray, "N 3"]:
        s = self._shared.size
        x = uu * s - 0.5
        y = (1.0 - vv) * s - 0.5
        x0, y0 = np.floor(x), np.floor(y)
        fx, fy = (x - x0)[:, None], (y - y0)[:, None]
        c0 = np.mod(x0.astype(np.int64), s)
        r0 = np.mod(y0.astype(np.int64), s)
        c1, r1 = (c0 + 1) % s, (r0 + 1) % s
        t = self._shared.texels
        top = t[base + r0 * s + c0] * (1 - fx) + t[base + r0 * s + c1] * fx
        bot = t[base + r1 * s + c0] * (1 - fx) + t[base + r1 * s + c1] * fx
        return (top * (1 - fy) + bot * fy).astype(np.float32)

    def render(self, T_world_cam: Float[np.ndarray, "4 4"]) -> RenderOutput:
        """RGB, z-depth and face ids seen by an OpenCV camera at ``T_world_cam``."""
        T = np.asarray(T_world_cam, np.float64)
        if T.shape != (4, 4) or not np.isfinite(T).all():
            raise ValueError(f"T_world_cam must be a finite (4, 4) matrix, got shape {T.shape}")
        R = T[:3, :3].astype(np.float32)
        origin = T[:3, 3].astype(np.float32)
        H, W, k = self.K.height, self.K.width, self.antialias
        hit = self._cast(R, origin, self._rays_colour)
        colour = self._colour(hit["primID"], hit["u"], hit["v"])
        if k > 1:
            colour = _box_average(colour.reshape(H, k, W, k, 3))
            if self._rays_depth is not None:
                hit = self._cast(R, origin, self._rays_depth)
            else:
                hit = {key: hit[key][self._centre] for key in ("primID", "tfar")}
        prim = hit["primID"].reshape(H, W)
        tfar = hit["tfar"].reshape(H, W)
        depth = np.where(prim >= 0, np.minimum(tfar, self.max_depth), 0.0).astype(np.float32)
        rgb = (np.clip(colour, 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8).reshape(H, W, 3)
        return RenderOutput(rgb=rgb, depth=depth, face_id=prim.astype(np.int32, copy=False))
