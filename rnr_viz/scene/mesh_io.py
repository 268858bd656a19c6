"""Scene file I/O: our scenes to ``.glb`` and back, and any user mesh (``.glb/.gltf/.obj/.ply``) to a :class:`SceneMesh`.

Part of the simulator substrate the paper takes from Habitat (its scenes are Gibson ``.glb`` meshes): the project
writes its procedural apartments as glTF binaries and reads them, or a user's mesh, back through trimesh.

File layout written by :func:`save_scene_glb` (one glTF file, no sidecar):

- one geometry (glTF mesh) per group of faces sharing (texture index, tint); its PBR material has
  ``baseColorTexture`` = that texture (PNG, lossless), ``baseColorFactor`` = the tint, ``doubleSided`` and a sampler
  with REPEAT wrapping (our UVs are world-space and repeat with period 1);
- UVs stored as they are (not wrapped into [0, 1]); trimesh flips v to glTF's convention on export and back on load;
- the scene's ``extras`` hold ``{"rnr_viz": {"version", "name", "floor_y", "metadata", "tints"}}``: ``metadata`` goes
  through JSON (tuples come back as lists, numpy arrays as lists) and ``tints`` keeps each group's exact float tint
  (the glTF material's factor is exact too, but trimesh quantises it to 8 bits on load).

Texture coordinates follow trimesh / OpenGL: ``u`` to the right, ``v`` up, so texel row ``= (1 - frac(v)) * S``.

Floor detection for foreign meshes (:func:`detect_floor_y`): up-facing triangles (unit normal's y >= cos 20 deg) are
binned by centroid height in 5 cm bins; each bin's area is summed with its two neighbours; the floor is the lowest bin
whose window holds >= 2 m^2, >= 20 % of all up-facing area and >= 5 % of the whole surface area; ``floor_y`` is the
area-weighted median height of the triangles in that window. The 5 % rule rejects a mesh read with the wrong up axis
(the side of a box is not a floor); the 20 % rule skips small low surfaces such as the bottom of a pit.
"""

import hashlib
import json
import math
from pathlib import Path
from typing import Any, Literal

import numpy as np
import trimesh
from jaxtyping import Float
from PIL import Image

from rnr_viz.scene.types import SceneMesh

FORMAT_VERSION: int = 1
"""Version of the ``rnr_viz`` extras block."""
DEFAULT_GREY: float = 0.7
"""Colour of faces whose file gives none, in [0, 1]."""
FLOOR_COS: float = math.cos(math.radians(20.0))
"""Minimum normal y of a floor triangle (up to 20 deg tilt)."""
FLOOR_BIN: float = 0.05
"""Height bin of the floor histogram, metres."""
FLOOR_MIN_AREA: float = 2.0
"""Minimum floor area, m^2."""
FLOOR_MIN_UP_FRACTION: float = 0.2
"""Minimum share of all up-facing area the floor must hold."""
FLOOR_MIN_TOTAL_FRACTION: float = 0.05
"""Minimum share of the whole surface area the floor must hold."""
_WRAP_REPEAT: int = 10497
"""glTF sampler wrap mode REPEAT."""
_R_YUP_FROM_ZUP: np.ndarray = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
"""Rotation taking a Z-up frame to our Y-up one: (x, y, z) -> (x, z, -y)."""


class SceneLoadError(ValueError):
    """A scene file is missing, unreadable, empty or has no usable floor."""


# ----------------------------------------------------------------------------------------------------------- saving


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    raise TypeError(f"metadata value of type {type(obj).__name__} is not JSON serialisable")


def _png_images(textures: np.ndarray) -> list[Image.Image]:
    """PIL images of the textures, preset to fast PNG compression (trimesh re-encodes an image for every material
    that uses it; Pillow keeps a preset ``encoderinfo``: level 1 is ~5x faster than the default 6)."""
    images = []
    for tex in textures:
        img = Image.fromarray(np.ascontiguousarray(tex, np.uint8))
        img.encoderinfo = {"compress_level": 1}
        images.append(img)
    return images


def _group_mesh(mesh: SceneMesh, face_ids: np.ndarray, image: Image.Image | None, tint: np.ndarray, name: str
                ) -> trimesh.Trimesh:
    """One trimesh geometry for faces ``face_ids`` (one vertex per distinct (vertex, uv) corner)."""
    corners_v = mesh.faces[face_ids].reshape(-1)
    if image is not None:
        corners_uv = mesh.face_uv[face_ids].reshape(-1, 2).astype(np.float32)
        key = np.concatenate([corners_v[:, None].astype(np.int32), corners_uv.view(np.int32)], 1)
    else:
        corners_uv = None
        key = corners_v[:, None]
    _, first, inverse = np.unique(key, axis=0, return_index=True, return_inverse=True)
    vertices = mesh.vertices[corners_v[first]].astype(np.float64)
    faces = inverse.reshape(-1, 3)
    material = trimesh.visual.material.PBRMaterial(
        name=name,
        baseColorFactor=[*tint.tolist(), 1.0],
        baseColorTexture=image,
        doubleSided=True,
        metallicFactor=0.0,
        roughnessFactor=1.0,
    )
    uv = corners_uv[first].astype(np.float64) if corners_uv is not None else None
    visual = trimesh.visual.texture.TextureVisuals(uv=uv, material=material)
    return trimesh.Trimesh(vertices, faces, visual=visual, process=False)


def _postprocess(tints: dict[str, list[float]]) -> Any:
    """A glTF tree hook: exact float base colours and a REPEAT sampler on every texture."""

    def hook(tree: dict) -> None:
        for mat in tree.get("materials", []):
            pbr = mat.setdefault("pbrMetallicRoughness", {})
            if mat.get("name") in tints:
                pbr["baseColorFactor"] = [*tints[mat["name"]], 1.0]
        if tree.get("textures"):
            tree["samplers"] = [{"wrapS": _WRAP_REPEAT, "wrapT": _WRAP_REPEAT}]
            for texture in tree["textures"]:
                texture["sampler"] = 0

    return hook


def save_scene_glb(mesh: SceneMesh, path: str | Path) -> Path:
    """Write ``mesh`` as a glTF binary that :func:`load_scene` reads back to the same scene.

    Args:
        mesh: the scene; ``metadata`` must be JSON serialisable (numpy arrays and scalars are converted).
        path: output file, ``.glb``; parent folders are created.

    Returns:
        The path written.
    """
    path = Path(path)
    if path.suffix.lower() != ".glb":
        raise ValueError(f"save_scene_glb writes .glb files, got {path}")
    if mesh.num_faces == 0:
        raise ValueError(f"cannot save scene {mesh.name!r}: it has no faces")
    tint = np.asarray(mesh.face_color, np.float32)
    key = np.concatenate([mesh.face_texture.astype(np.int32)[:, None], tint.view(np.int32)], 1)
    groups, group_of_face = np.unique(key, axis=0, return_inverse=True)
    images = _png_images(mesh.textures)
    scene = trimesh.Scene()
    tints: dict[str, list[float]] = {}
    for g, row in enumerate(groups):
        name = f"group_{g:04d}"
        tex, color = int(row[0]), row[1:].view(np.float32)
        face_ids = np.flatnonzero(group_of_face.reshape(-1) == g)
        image = images[tex] if tex >= 0 else None
        scene.add_geometry(_group_mesh(mesh, face_ids, image, color, name), geom_name=name, node_name=name)
        tints[name] = [float(c) for c in color]
    extras = {"version": FORMAT_VERSION, "name": mesh.name, "floor_y": float(mesh.floor_y), "tints": tints,
              "metadata": mesh.metadata}
    scene.metadata["rnr_viz"] = json.loads(json.dumps(extras, default=_json_default))
    data = trimesh.exchange.gltf.export_glb(scene, include_normals=False, tree_postprocessor=_postprocess(tints))
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(data)
    return path


# ---------------------------------------------------------------------------------------------------------- loading


class _Parts:
    """Accumulates per-geometry arrays while reading a file."""

    def __init__(self, texture_size: int) -> None:
        self.size = texture_size
        self.vertices: list[np.ndarray] = []
        self.faces: list[np.ndarray] = []
        self.uv: list[np.ndarray] = []
        self.tex: list[np.ndarray] = []
        self.color: list[np.ndarray] = []
        self.textures: list[np.ndarray] = []
        self._tex_index: dict[str, int] = {}
        self.offset = 0

    def texture_id(self, image: Image.Image) -> int:
        """Index of ``image`` (resampled to the texture size) in the stack, added once per distinct content."""
        img = image.convert("RGB")
        if img.size != (self.size, self.size):
            img = img.resize((self.size, self.size), Image.Resampling.LANCZOS)
        arr = np.asarray(img, dtype=np.uint8)
        digest = hashlib.sha1(arr.tobytes()).hexdigest()
        if digest not in self._tex_index:
            self._tex_index[digest] = len(self.textures)
            self.textures.append(arr)
        return self._tex_index[digest]

    def add(self, vertices: np.ndarray, faces: np.ndarray, uv: np.ndarray, tex: int, color: np.ndarray) -> None:
        n = len(faces)
        self.vertices.append(vertices.astype(np.float32))
        self.faces.append(faces.astype(np.int64) + self.offset)
        self.uv.append(uv.astype(np.float32))
        self.tex.append(np.full(n, tex, np.int32))
        self.color.append(np.broadcast_to(np.asarray(color, np.float32), (n, 3)))
        self.offset += len(vertices)


def _material_colour(material: Any) -> tuple[Image.Image | None, np.ndarray | None]:
    """(base colour image or None, base colour factor RGB in [0, 1] or None) of a trimesh material."""
    if material is None:
        return None, None
    pbr = material.to_pbr() if hasattr(material, "to_pbr") else material
    image = getattr(pbr, "baseColorTexture", None)
    factor = getattr(pbr, "baseColorFactor", None)
    rgb = None if factor is None else trimesh.visual.color.to_float(np.asarray(factor)).reshape(-1)[:3]
    return (image if isinstance(image, Image.Image) else None), rgb


def _geometry_colours(geom: trimesh.Trimesh, parts: _Parts, exact: np.ndarray | None
                      ) -> tuple[np.ndarray, int, np.ndarray]:
    """Per-face (uv (F, 3, 2), texture index, colour (F, 3) or (3,)) of one geometry, by the module's priority."""
    n = len(geom.faces)
    no_uv = np.zeros((n, 3, 2), np.float32)
    visual = geom.visual
    if getattr(visual, "kind", None) == "texture" or isinstance(visual, trimesh.visual.texture.TextureVisuals):
        image, factor = _material_colour(getattr(visual, "material", None))
        color = exact if exact is not None else (factor if factor is not None else np.ones(3))
        uv = getattr(visual, "uv", None)
        if image is not None and uv is not None and len(uv) == len(geom.vertices):
            return np.asarray(uv, np.float32)[:, :2][geom.faces], parts.texture_id(image), color
        if exact is not None or factor is not None:
            return no_uv, -1, color
        return no_uv, -1, np.full(3, DEFAULT_GREY)
    kind = getattr(visual, "kind", None)
    if kind == "vertex":
        vc = trimesh.visual.color.to_float(np.asarray(visual.vertex_colors))[:, :3]
        return no_uv, -1, vc[geom.faces].mean(1)
    if kind == "face":
        return no_uv, -1, trimesh.visual.color.to_float(np.asarray(visual.face_colors))[:, :3]
    return no_uv, -1, np.full(3, DEFAULT_GREY)


def _read_scene(path: Path) -> trimesh.Scene:
    if not path.exists():
        raise SceneLoadError(f"cannot load scene {path}: file not found")
    if not path.is_file():
        raise SceneLoadError(f"cannot load scene {path}: not a file")
    suffix = path.suffix.lower()
    if suffix not in (".glb", ".gltf", ".obj", ".ply"):
        raise SceneLoadError(f"cannot load scene {path}: unsupported format {suffix!r} (use .glb, .gltf, .obj or .ply)")
    try:
        scene = trimesh.load(str(path), force="scene", process=False)
    except Exception as exc:  # trimesh raises many types for corrupt files
        raise SceneLoadError(f"cannot load scene {path}: unreadable {suffix} file ({type(exc).__name__}: {exc})") from exc
    if not isinstance(scene, trimesh.Scene):
        raise SceneLoadError(f"cannot load scene {path}: trimesh returned {type(scene).__name__}, not a scene")
    return scene


def read_scene_extras(path: str | Path) -> dict[str, Any] | None:
    """The ``rnr_viz`` extras block of a ``.glb`` written by :func:`save_scene_glb`, read from the file's JSON chunk
    alone (no geometry or textures decoded); None for any other or unreadable file."""
    import struct

    try:
        with open(path, "rb") as f:
            magic, _, _ = struct.unpack("<4sII", f.read(12))
            length, kind = struct.unpack("<I4s", f.read(8))
            if magic != b"glTF" or kind != b"JSON":
                return None
            doc = json.loads(f.read(length))
        scene = doc["scenes"][doc.get("scene", 0)]
        extras = scene.get("extras", {}).get("rnr_viz")
    except (OSError, struct.error, ValueError, KeyError, IndexError, TypeError, AttributeError):
        return None
    return extras if isinstance(extras, dict) else None


def load_scene(path: str | Path, up_axis: Literal["y", "z"] = "y", texture_size: int = 256) -> SceneMesh:
    """Read a ``.glb/.gltf/.obj/.ply`` mesh into a :class:`SceneMesh` in our Y-up world frame.

    Node transforms are applied and all triangle geometries concatenated. Colour per geometry, first available of:
    base colour texture + UVs (resampled to ``texture_size`` and stacked, identical images stored once), material
    base colour factor, vertex colours (averaged per face), face colours, else grey 0.7. Files written by
    :func:`save_scene_glb` get back their name, floor height, exact tints and metadata; for other files the floor is
    detected (:func:`detect_floor_y`) and the name is the file's stem.

    Args:
        path: the mesh file.
        up_axis: the file's up axis: "y" (glTF / Habitat) or "z" (converted with (x, y, z) -> (x, z, -y)).
        texture_size: side of the stacked square textures, pixels.

    Raises:
        SceneLoadError: missing, unreadable or empty file, or no usable floor.
    """
    if up_axis not in ("y", "z"):
        raise ValueError(f"up_axis must be 'y' or 'z', got {up_axis!r}")
    if texture_size < 1:
        raise ValueError(f"texture_size must be positive, got {texture_size}")
    path = Path(path)
    scene = _read_scene(path)
    ours = scene.metadata.get("rnr_viz") if isinstance(scene.metadata.get("rnr_viz"), dict) else None
    tints = ours.get("tints", {}) if ours else {}
    parts = _Parts(texture_size)
    for node in scene.graph.nodes_geometry:
        transform, geom_name = scene.graph[node]
        geom = scene.geometry[geom_name]
        if not isinstance(geom, trimesh.Trimesh) or len(geom.faces) == 0:
            continue
        exact = np.asarray(tints[geom_name], np.float64) if geom_name in tints else None
        uv, tex, color = _geometry_colours(geom, parts, exact)
        vertices = trimesh.transformations.transform_points(np.asarray(geom.vertices, np.float64), transform)
        parts.add(vertices, np.asarray(geom.faces), uv, tex, color)
    if not parts.faces:
        raise SceneLoadError(f"cannot load scene {path}: it contains no triangles")
    vertices = np.concatenate(parts.vertices)
    if up_axis == "z":
        vertices = (vertices.astype(np.float64) @ _R_YUP_FROM_ZUP.T).astype(np.float32)
    faces = np.concatenate(parts.faces).astype(np.int32)
    if not np.isfinite(vertices).all():
        raise SceneLoadError(f"cannot load scene {path}: vertex positions are not finite")
    textures = np.stack(parts.textures) if parts.textures else np.zeros((0, texture_size, texture_size, 3), np.uint8)
    if ours is not None and up_axis == "y" and "floor_y" in ours:
        floor_y = float(ours["floor_y"])
    else:
        other = "z" if up_axis == "y" else "y"
        hint = f" (read with up_axis={up_axis!r}; if the file is {other.upper()}-up, load it with up_axis={other!r})"
        floor_y = detect_floor_y(vertices, faces, where=str(path), hint=hint)
    return SceneMesh(
        vertices=vertices,
        faces=faces,
        face_uv=np.concatenate(parts.uv),
        face_texture=np.concatenate(parts.tex),
        face_color=np.clip(np.concatenate(parts.color), 0.0, 1.0).astype(np.float32),
        textures=textures,
        floor_y=floor_y,
        name=str(ours.get("name", path.stem)) if ours else path.stem,
        metadata=dict(ours.get("metadata") or {}) if ours else {},
    )


def detect_floor_y(vertices: Float[np.ndarray, "V 3"], faces: np.ndarray, where: str = "mesh", hint: str = "") -> float:
    """Height of the lowest large up-facing surface (rule in the module docstring).

    Args:
        vertices: positions, Y up, metres.
        faces: triangle vertex indices.
        where: what to call the mesh in error messages.
        hint: appended to error messages.

    Raises:
        SceneLoadError: when no height qualifies; the message gives the largest candidate found.
    """
    tri = vertices.astype(np.float64)[faces]
    cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    double_area = np.linalg.norm(cross, axis=1)
    area = 0.5 * double_area
    total = float(area.sum())
    ny = np.divide(cross[:, 1], double_area, out=np.zeros_like(double_area), where=double_area > 0)
    up = ny >= FLOOR_COS
    up_area = float(area[up].sum())
    if up_area <= 0.0:
        raise SceneLoadError(f"{where} has no usable floor: no up-facing surface at all{hint}")
    heights = tri[up, :, 1].mean(1)
    lo = heights.min()
    bins = np.floor((heights - lo) / FLOOR_BIN).astype(np.int64)
    hist = np.bincount(bins, weights=area[up])
    window = np.convolve(np.pad(hist, 1), np.ones(3), mode="valid")  # bin i plus its neighbours
    need = max(FLOOR_MIN_AREA, FLOOR_MIN_UP_FRACTION * up_area, FLOOR_MIN_TOTAL_FRACTION * total)
    ok = np.flatnonzero(window >= need)
    if ok.size == 0:
        best = int(window.argmax())
        raise SceneLoadError(
            f"{where} has no usable floor: the largest horizontal up-facing surface has {window[best]:.2f} m^2 "
            f"at height {lo + (best + 0.5) * FLOOR_BIN:.2f} m, less than the {need:.2f} m^2 required "
            f"(>= {FLOOR_MIN_AREA} m^2, >= {FLOOR_MIN_UP_FRACTION:.0%} of up-facing area {up_area:.2f} m^2, "
            f">= {FLOOR_MIN_TOTAL_FRACTION:.0%} of total area {total:.2f} m^2){hint}")
    i = int(ok[0])
    sel = (bins >= i - 1) & (bins <= i + 1)
    h, a = heights[sel], area[up][sel]
    order = np.argsort(h)
    cum = np.cumsum(a[order])
    return float(h[order][np.searchsorted(cum, 0.5 * cum[-1])])
