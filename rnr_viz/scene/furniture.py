"""Triangle assembly for the procedural apartments: a mesh builder, furniture assemblies and their placement.

Furniture is what makes RNR-Map's indoor views distinctive and its navigation non-trivial: beds, sofas, tables with
thin legs, shelves with books, wardrobes, kitchen counters, bath fixtures, plants and lamps, all built from boxes,
cylinders and spheres in a local frame (width ``w`` along the wall, depth ``d`` away from it, back at z = 0) and
rotated by multiples of 90 degrees onto a wall of a room.
"""

from dataclasses import dataclass, field

import numpy as np

from rnr_viz.scene.layout import Rect

Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class Part:
    """One primitive of an assembly, local frame."""

    kind: str
    """``box`` (a = lo corner, b = hi corner), ``cyl`` (a = centre (x, y0, z), b = (radius, y1, 0)), ``sphere``
    (a = centre, b = (radius, 0, 0))."""
    a: Vec3
    b: Vec3
    role: str
    """Material role looked up in the assembly palette (``wood``, ``fabric``, ``accent``, ``metal``, ``stone``) or
    ``plain`` for an untextured part."""
    color: Vec3 = (1.0, 1.0, 1.0)
    """Extra colour multiplier (or the colour itself for ``plain``), in [0, 1]."""


@dataclass
class MeshBuilder:
    """Accumulates triangles with per-face material name, tint and UVs (world-space, period = material period)."""

    periods: dict[str, float]
    """Material name -> world size of one texture repeat, metres."""
    tris: list[np.ndarray] = field(default_factory=list)
    uvs: list[np.ndarray] = field(default_factory=list)
    mats: list[list[str | None]] = field(default_factory=list)
    colors: list[np.ndarray] = field(default_factory=list)

    def add(self, tri: np.ndarray, mat: str | None, color: Vec3, offset: tuple[float, float] = (0.0, 0.0),
            uv: np.ndarray | None = None) -> None:
        """Add triangles (N, 3, 3); UVs default to a projection on the dominant plane of each face."""
        tri = np.asarray(tri, np.float32).reshape(-1, 3, 3)
        if uv is None:
            uv = world_uv(tri, self.periods.get(mat, 1.0) if mat else 1.0, offset)
        self.tris.append(tri)
        self.uvs.append(np.asarray(uv, np.float32).reshape(-1, 3, 2))
        self.mats.append([mat] * len(tri))
        self.colors.append(np.tile(np.clip(np.asarray(color, np.float32), 0, 1), (len(tri), 1)))

    def quad(self, p: np.ndarray, normal: Vec3, mat: str | None, color: Vec3, offset=(0.0, 0.0), uv=None) -> None:
        """Add a planar quad with corners ``p`` (4, 3) in order, wound so its normal points along ``normal``."""
        p = np.asarray(p, np.float32)
        tri = np.stack([p[[0, 1, 2]], p[[0, 2, 3]]])
        if np.dot(np.cross(p[1] - p[0], p[2] - p[0]), normal) < 0:
            tri = tri[:, ::-1]
            uv = None if uv is None else np.asarray(uv)[:, ::-1]
        self.add(tri, mat, color, offset, uv)

    def box(self, lo: Vec3, hi: Vec3, mat: str | None, color: Vec3, offset=(0.0, 0.0), bottom: bool = False) -> None:
        """An axis-aligned box with outward normals (bottom face only when ``bottom``)."""
        tris = box_tris(np.asarray(lo, np.float32), np.asarray(hi, np.float32))
        self.add(tris if bottom else tris[2:], mat, color, offset)

    def cylinder(self, c: Vec3, r: float, y1: float, mat: str | None, color: Vec3, n: int = 12) -> None:
        """A vertical cylinder from ``c`` (centre of the bottom, y = c[1]) to height ``y1``, with a top cap."""
        a = np.linspace(0, 2 * np.pi, n + 1)
        ring = np.stack([c[0] + r * np.cos(a), np.zeros_like(a), c[2] + r * np.sin(a)], 1)
        lo, hi = ring.copy(), ring.copy()
        lo[:, 1], hi[:, 1] = c[1], y1
        side = np.concatenate([np.stack([lo[:-1], hi[1:], lo[1:]], 1), np.stack([lo[:-1], hi[:-1], hi[1:]], 1)])
        centre = np.array([c[0], y1, c[2]])
        top = np.stack([np.tile(centre, (n, 1)), hi[1:], hi[:-1]], 1)
        self.add(np.concatenate([side, top]), mat, color)

    def sphere(self, c: Vec3, r: float, mat: str | None, color: Vec3, n: int = 10) -> None:
        """A UV sphere of ``n`` segments and ``n // 2`` rings."""
        th = np.linspace(0, np.pi, n // 2 + 1)
        ph = np.linspace(0, 2 * np.pi, n + 1)
        T, P = np.meshgrid(th, ph, indexing="ij")
        pts = np.stack([np.sin(T) * np.cos(P), np.cos(T), np.sin(T) * np.sin(P)], -1) * r + np.asarray(c)
        a, b, cc, d = pts[:-1, :-1], pts[1:, :-1], pts[1:, 1:], pts[:-1, 1:]
        tri = np.concatenate([np.stack([a, cc, b], -2).reshape(-1, 3, 3), np.stack([a, d, cc], -2).reshape(-1, 3, 3)])
        area = np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
        self.add(tri[area > 1e-10], mat, color)


def box_tris(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """12 outward-wound triangles (6 faces: bottom, top, -x, +x, -z, +z) of an axis-aligned box."""
    x0, y0, z0 = lo
    x1, y1, z1 = hi
    q = np.array([
        [[x0, y0, z0], [x1, y0, z0], [x1, y0, z1], [x0, y0, z1]],
        [[x0, y1, z0], [x0, y1, z1], [x1, y1, z1], [x1, y1, z0]],
        [[x0, y0, z0], [x0, y0, z1], [x0, y1, z1], [x0, y1, z0]],
        [[x1, y0, z0], [x1, y1, z0], [x1, y1, z1], [x1, y0, z1]],
        [[x0, y0, z0], [x0, y1, z0], [x1, y1, z0], [x1, y0, z0]],
        [[x0, y0, z1], [x1, y0, z1], [x1, y1, z1], [x0, y1, z1]],
    ], np.float32)
    return np.concatenate([q[:, [0, 1, 2]], q[:, [0, 2, 3]]], 0)[np.array([0, 6, 1, 7, 2, 8, 3, 9, 4, 10, 5, 11])]


def world_uv(tri: np.ndarray, period: float, offset: tuple[float, float]) -> np.ndarray:
    """UVs (N, 3, 2) from world positions on each face's dominant plane: u horizontal, v = height (texel rows go down as v goes up)."""
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    axis = np.abs(n).argmax(1)
    u = np.where((axis == 0)[:, None], tri[..., 2], tri[..., 0])
    v = np.where((axis == 1)[:, None], tri[..., 2], tri[..., 1])
    return np.stack([u / period + offset[0], v / period + offset[1]], -1)


# ---- placement -------------------------------------------------------------------------------------------------

SIDES = ("z0", "z1", "x0", "x1")
"""Room walls by which interior coordinate they bound."""


def footprint(side: str, interior: Rect, along: float, w: float, d: float) -> Rect:
    """World footprint of a (w x d) item with its back on wall ``side`` starting ``along`` metres along it."""
    x0, z0, x1, z1 = interior
    if side == "z0":
        return (x0 + along, z0, x0 + along + w, z0 + d)
    if side == "z1":
        return (x0 + along, z1 - d, x0 + along + w, z1)
    if side == "x0":
        return (x0, z0 + along, x0 + d, z0 + along + w)
    return (x1 - d, z0 + along, x1, z0 + along + w)


def to_world(side: str, fp: Rect, w: float, d: float, x: float, z: float) -> tuple[float, float]:
    """Local (x along the wall, z away from it) to world (x, z) for an item with footprint ``fp`` on ``side``."""
    X0, Z0 = fp[0], fp[1]
    if side == "z0":
        return X0 + x, Z0 + z
    if side == "z1":
        return X0 + w - x, Z0 + d - z
    if side == "x0":
        return X0 + z, Z0 + w - x
    return X0 + d - z, Z0 + x


def emit(b: MeshBuilder, parts: list[Part], palette: dict[str, tuple[str | None, Vec3]], side: str, fp: Rect,
         w: float, d: float, offset: tuple[float, float]) -> None:
    """Transform an assembly's parts onto its footprint and add them to the builder."""
    for p in parts:
        mat, tint = palette.get(p.role, (None, (0.8, 0.8, 0.8))) if p.role != "plain" else (None, (1.0, 1.0, 1.0))
        col = tuple(np.asarray(tint) * np.asarray(p.color))
        if p.kind == "box":
            ax, az = to_world(side, fp, w, d, p.a[0], p.a[2])
            bx, bz = to_world(side, fp, w, d, p.b[0], p.b[2])
            b.box((min(ax, bx), p.a[1], min(az, bz)), (max(ax, bx), p.b[1], max(az, bz)), mat, col, offset)
        elif p.kind == "cyl":
            cx, cz = to_world(side, fp, w, d, p.a[0], p.a[2])
            b.cylinder((cx, p.a[1], cz), p.b[0], p.b[1], mat, col)
        else:
            cx, cz = to_world(side, fp, w, d, p.a[0], p.a[2])
            b.sphere((cx, p.a[1], cz), p.b[0], mat, col)


def rect_gap(a: Rect, b: Rect) -> float:
    """Distance between two rectangles (negative when they overlap)."""
    dx = max(a[0] - b[2], b[0] - a[2])
    dz = max(a[1] - b[3], b[1] - a[3])
    return max(dx, dz) if (dx < 0 or dz < 0) else float(np.hypot(dx, dz))


def inside(fp: Rect, room: Rect, margin: float = 0.0) -> bool:
    return (fp[0] >= room[0] + margin - 1e-6 and fp[1] >= room[1] + margin - 1e-6
            and fp[2] <= room[2] - margin + 1e-6 and fp[3] <= room[3] - margin + 1e-6)


# ---- furnishing a room -----------------------------------------------------------------------------------------

ROOM_ITEMS: dict[str, list[tuple[str, str, float]]] = {
    "living": [("sofa", "wall", 1.0), ("tv_stand", "wall", 0.9), ("coffee_table", "center", 0.9), ("shelf", "wall", 0.8),
               ("armchair", "wall", 0.6), ("plant", "corner", 0.9), ("plant", "corner", 0.5), ("floor_lamp", "corner", 0.7),
               ("rug", "center", 0.8)],
    "bedroom": [("bed", "wall", 1.0), ("wardrobe", "wall", 0.9), ("dresser", "wall", 0.5), ("shelf", "wall", 0.4),
                ("plant", "corner", 0.6), ("rug", "center", 0.5), ("desk", "wall", 0.3)],
    "kitchen": [("counter", "wall", 1.0), ("fridge", "wall", 1.0), ("dining_set", "center", 0.8), ("shelf", "wall", 0.3),
                ("plant", "corner", 0.5)],
    "bath": [("bathtub", "wall", 0.9), ("toilet", "wall", 1.0), ("sink", "wall", 1.0), ("plant", "corner", 0.3)],
    "office": [("desk", "wall", 1.0), ("shelf", "wall", 1.0), ("shelf", "wall", 0.6), ("plant", "corner", 0.8),
               ("armchair", "wall", 0.5), ("floor_lamp", "corner", 0.6), ("rug", "center", 0.4)],
    "dining": [("dining_set", "center", 1.0), ("dresser", "wall", 0.9), ("shelf", "wall", 0.6), ("plant", "corner", 0.9),
               ("plant", "corner", 0.6), ("floor_lamp", "corner", 0.4)],
    "hall": [("console", "wall", 0.8), ("plant", "corner", 0.8), ("console", "wall", 0.4), ("plant", "corner", 0.4)],
}
"""Room type -> furniture wish list: (assembly kind, placement mode, probability)."""


EXTRA_ITEMS: list[tuple[str, str, float]] = [("plant", "corner", 0.8), ("shelf", "wall", 0.7), ("armchair", "wall", 0.6),
                                             ("dresser", "wall", 0.6), ("floor_lamp", "corner", 0.6), ("plant", "corner", 0.6)]
"""Extra wishes for large rooms (one more per 6 m^2 above 16 m^2)."""


def _wall_len(side: str, r: Rect) -> float:
    return (r[2] - r[0]) if side in ("z0", "z1") else (r[3] - r[1])


def _depth_room(side: str, r: Rect) -> float:
    return (r[3] - r[1]) if side in ("z0", "z1") else (r[2] - r[0])


def _fits(fp: Rect, side: str | None, room: Rect, zones: list[Rect], placed: list[dict], walkway: float) -> bool:
    if not inside(fp, room):
        return False
    if any(rect_gap(fp, z) < 0.0 for z in zones):
        return False
    for p in placed:
        same_wall = side is not None and p["side"] == side
        if rect_gap(fp, tuple(p["footprint"])) < (0.04 if same_wall else walkway):
            return False
    if side is None:
        return min(fp[0] - room[0], fp[1] - room[1], room[2] - fp[2], room[3] - fp[3]) >= walkway
    front = {"z0": room[3] - fp[3], "z1": fp[1] - room[1], "x0": room[2] - fp[2], "x1": fp[0] - room[0]}[side]
    return front >= walkway + 0.1


def _try_place(rng: np.random.Generator, mode: str, w: float, d: float, room: Rect, zones: list[Rect],
               placed: list[dict], walkway: float) -> tuple[str | None, str, Rect] | None:
    """(wall side or None, transform side, footprint) of a free spot, or None after 30 tries."""
    for _ in range(30):
        if mode == "center":
            rot = "x0" if (room[3] - room[1]) > (room[2] - room[0]) else "z0"
            fw, fd = (d, w) if rot == "x0" else (w, d)
            cx = (room[0] + room[2]) / 2 + rng.uniform(-0.4, 0.4)
            cz = (room[1] + room[3]) / 2 + rng.uniform(-0.4, 0.4)
            fp = (cx - fw / 2, cz - fd / 2, cx + fw / 2, cz + fd / 2)
            side = None
            if _fits(fp, side, room, zones, placed, walkway):
                return None, rot, fp
            continue
        side = SIDES[int(rng.integers(4))]
        L = _wall_len(side, room)
        if w > L - 0.04:
            continue
        along = rng.uniform(0.02, L - w - 0.02)
        if mode == "corner" and rng.random() < 0.8:
            along = 0.02 if rng.random() < 0.5 else L - w - 0.02
        fp = footprint(side, room, along, w, d)
        if _fits(fp, side, room, zones, placed, walkway):
            return side, side, fp
    return None


def _build(rng: np.random.Generator, kind: str, room: Rect, attempt: int):
    from rnr_viz.scene import assemblies as asm

    if kind == "bed" and attempt >= 3:
        return asm.bed(rng, single=True)
    if kind == "rug":
        return asm.rug(rng, (room[2] - room[0]) * rng.uniform(0.4, 0.6), (room[3] - room[1]) * rng.uniform(0.4, 0.6))
    if kind == "counter":
        return asm.counter(rng, float(rng.uniform(1.8, 3.2)))
    return asm.BUILDERS[kind](rng)


def furnish_room(b: MeshBuilder, rng: np.random.Generator, room_id: int, room_type: str, room: Rect,
                 zones: list[Rect], palette_fn, walkway: float, dropped: set[str]) -> list[dict]:
    """Place the room's wish list; returns one record per placed assembly (also the dropped ones, flagged).

    Args:
        b: mesh builder receiving the triangles.
        rng: generator (the same draws happen whether or not pieces are dropped, so repairs change nothing else).
        room_id, room_type: the room.
        room: interior rectangle, metres.
        zones: furniture-free rectangles (door clearances).
        palette_fn: ``rng -> {role: (material or None, tint)}``.
        walkway: minimum gap between pieces on different walls, metres.
        dropped: ids (``"<room>:<k>"``) of pieces to leave out.
    """
    placed: list[dict] = []
    records: list[dict] = []
    items = list(ROOM_ITEMS[room_type])
    area = (room[2] - room[0]) * (room[3] - room[1])
    if room_type != "hall" and area > 16.0:
        items += EXTRA_ITEMS[: int((area - 16.0) // 6) + 1]
    for k, (kind, mode, prob) in enumerate(items):
        if rng.random() > prob:
            continue
        for attempt in range(6 if prob >= 1.0 else 1):
            w, d, h, parts = _build(rng, kind, room, attempt)
            palette = palette_fn(rng)
            offset = tuple(rng.uniform(0, 1, 2))
            if kind == "rug":
                cx, cz = (room[0] + room[2]) / 2, (room[1] + room[3]) / 2
                spot = (None, "z0", (cx - w / 2, cz - d / 2, cx + w / 2, cz + d / 2))
            else:
                spot = _try_place(rng, mode, w, d, room, zones, placed, walkway)
            if spot is not None:
                break
        if spot is None:
            continue
        side, rot, fp = spot
        rec = {"id": f"{room_id}:{k}", "kind": kind, "room": room_id, "footprint": [round(float(v), 4) for v in fp],
               "height": round(float(h), 4), "side": side, "dropped": f"{room_id}:{k}" in dropped}
        records.append(rec)
        if kind != "rug":
            placed.append(rec)
        if not rec["dropped"]:
            emit(b, parts, palette, rot, fp, w, d, offset)
    return records
