"""Procedural apartments: the stand-in for the Gibson houses RNR-Map navigates (image-goal navigation scenes).

``generate_apartment(seed)`` builds a textured :class:`~rnr_viz.scene.types.SceneMesh`: a corridor plan of 4-9
rooms plus a hall (``scene.layout``), walls with thickness and doorways with lintels, per-room wall and floor
materials (``scene.textures``), framed wall pictures, furniture assemblies (``scene.assemblies``), then validates
navigability (largest component, doors passable, area) and repairs or resamples deterministically.
"""

import time
import zlib
from dataclasses import asdict, dataclass

import numpy as np

from rnr_viz.scene import layout as lay
from rnr_viz.scene.furniture import MeshBuilder, furnish_room
from rnr_viz.scene.pictures_walls import build_doors, build_walls, place_pictures
from rnr_viz.scene.textures import TextureBank
from rnr_viz.scene.types import SceneMesh

GENERATOR_VERSION: int = 1
"""Version of the generated geometry. Bump it with any change that moves a wall, door or piece of furniture of some
seed: ``scene.splits.scene_path`` regenerates every cached scene of another version, and
``tests/scene/test_procedural.py`` pins a fingerprint of one seed so that such a change cannot go unnoticed. (Episode
files and training trajectories made from the old scenes must then be regenerated too: check an episode file with
``python -m rnr_viz.tasks.check_episodes``.)"""


@dataclass(frozen=True)
class ApartmentConfig:
    """Parameters of the apartment generator."""

    num_rooms: tuple[int, int] = (4, 9)
    """Inclusive range of rooms besides the hall (so 5-10 spaces in all)."""
    ceiling_height: tuple[float, float] = (2.5, 3.0)
    """Ceiling height range, metres."""
    door_width: tuple[float, float] = (0.8, 1.0)
    """Doorway clear width range, metres."""
    door_height: tuple[float, float] = (2.0, 2.1)
    """Doorway height range (underside of the lintel), metres."""
    wall_thickness: float = 0.12
    """Wall thickness, metres."""
    floor_area: tuple[float, float] = (85.0, 300.0)
    """Accepted interior floor area of a sampled plan, m^2."""
    navigable_area: tuple[float, float] = (60.0, 250.0)
    """Accepted navigable area after furnishing, m^2."""
    min_largest_component: float = 0.9
    """Smallest accepted share of the navigable floor in its largest connected component."""
    door_clear_depth: float = 1.0
    """Depth of the furniture-free zone on both sides of every door, metres."""
    door_clear_extra: float = 0.4
    """Width of that zone beyond the door width, metres."""
    walkway: float = 0.55
    """Minimum gap between furniture pieces that do not share a wall, metres."""
    pictures_per_room: tuple[int, int] = (1, 3)
    """Inclusive range of framed pictures per room."""
    picture_cell: int = 128
    """Side of one picture in the picture atlas (4 per texture), pixels."""
    texture_size: int = 256
    """Texture side S, pixels."""
    max_attempts: int = 6
    """Layouts tried (with derived seeds) before giving up."""


@dataclass
class Plan:
    """Everything decided before triangles are emitted (kept for repair passes)."""

    rooms: list[lay.Room]
    doors: list[lay.Door]
    height: float
    door_h: float
    floor_mat: dict[int, tuple[str, tuple]]
    wall_mat: dict[int, tuple[str, tuple]]


FLOORS = {"bath": ("tiles", "checker", "stone"), "kitchen": ("tiles", "checker", "stone", "planks"),
          "bedroom": ("carpet", "planks", "chevron", "basket"), "hall": ("planks", "stone", "tiles", "chevron")}
WALLS = {"bath": ("subway", "plaster", "dots"), "kitchen": ("subway", "plaster", "brick", "plaid"),
         "hall": ("plaster", "panel", "stripes", "brick")}
DEFAULT_FLOORS = ("planks", "chevron", "basket", "carpet", "stone")
DEFAULT_WALLS = ("plaster", "stripes", "damask", "dots", "brick", "panel", "zigzag", "plaid")


def derived_seed(seed: int, attempt: int) -> int:
    """Seed of retry ``attempt`` (attempt 0 is the seed itself)."""
    return seed if attempt == 0 else zlib.crc32(f"apartment:{seed}:{attempt}".encode())


def tint(rng: np.random.Generator, style: str) -> tuple[float, float, float]:
    """A random tint in [0, 1]^3: near-grey for ``neutral`` materials, a soft hue for ``colour`` ones."""
    if style == "neutral":
        return tuple(float(v) for v in np.clip(rng.uniform(0.82, 1.0) + rng.uniform(-0.05, 0.05, 3), 0, 1))
    hue = rng.uniform(0.72, 1.0, 3)
    return tuple(float(v) for v in np.clip(hue / hue.max() * rng.uniform(0.85, 1.0), 0, 1))


def _materials(rng: np.random.Generator, rooms: list[lay.Room], bank: TextureBank) -> tuple[dict, dict]:
    floors, walls = {}, {}
    for r in rooms:
        for table, default, kind, out in ((FLOORS, DEFAULT_FLOORS, "floor", floors), (WALLS, DEFAULT_WALLS, "wall", walls)):
            names = bank.names(kind, table.get(r.type, default))
            name = names[int(rng.integers(len(names)))]
            out[r.id] = (name, tint(rng, bank.materials[name].tint))
    return floors, walls


def sample_plan(rng: np.random.Generator, cfg: ApartmentConfig, bank: TextureBank) -> Plan:
    """Floor plan, heights and materials of one apartment."""
    params = lay.LayoutParams(cfg.num_rooms, cfg.door_width, cfg.wall_thickness, cfg.floor_area)
    rooms, doors = lay.sample_layout(rng, params)
    height = round(float(rng.uniform(*cfg.ceiling_height)), 3)
    door_h = round(float(rng.uniform(*cfg.door_height)), 3)
    floors, walls = _materials(rng, rooms, bank)
    return Plan(rooms, doors, height, door_h, floors, walls)


def generate_apartment(seed: int, cfg: ApartmentConfig = ApartmentConfig(), bank: TextureBank | None = None) -> SceneMesh:
    """A validated, furnished, textured apartment, deterministic from ``seed``.

    Args:
        seed: scene seed (any int >= 0).
        cfg: generator parameters.
        bank: texture bank to reuse across calls (built on demand otherwise; its pixels depend only on its seed).

    Raises:
        ValueError: a negative seed.
        RuntimeError: no layout passed validation within ``cfg.max_attempts`` derived seeds.
    """
    if seed < 0:
        raise ValueError(f"seed must be >= 0, got {seed}")
    t0 = time.perf_counter()
    bank = bank or TextureBank(cfg.texture_size)
    log = []
    for attempt in range(cfg.max_attempts):
        s = derived_seed(seed, attempt)
        rng = np.random.default_rng(s)
        plan = sample_plan(rng, cfg, bank)
        mesh, meta = build_scene(plan, rng, cfg, bank, dropped=set())
        report = validate(mesh, plan, meta, cfg)
        repairs = 0
        while report["repairable"] and repairs < 3:
            meta["dropped"] = sorted(set(meta["dropped"]) | set(report["offenders"]))
            mesh, meta = build_scene(plan, np.random.default_rng(s), cfg, bank, dropped=set(meta["dropped"]))
            report = validate(mesh, plan, meta, cfg)
            repairs += 1
        log.append({"attempt": attempt, "seed": s, "ok": report["ok"], "reason": report["reason"], "repairs": repairs})
        if report["ok"]:
            meta.update(seed=seed, generator_version=GENERATOR_VERSION, effective_seed=s, attempts=log,
                        config=_jsonable(asdict(cfg)))
            meta["stats"].update(report["stats"], generation_time_s=round(time.perf_counter() - t0, 4))
            mesh.metadata = meta
            mesh.name = f"apt_{seed}"
            return mesh
    raise RuntimeError(f"apartment seed {seed}: no valid layout in {cfg.max_attempts} attempts: {log}")


def _palette_fn(bank: TextureBank):
    woods, fabrics, stones = bank.names("furniture", ("wood",)), bank.names("furniture", ("fabric",)), bank.names("furniture", ("marble",))

    def palette(rng: np.random.Generator) -> dict:
        pick = lambda names: names[int(rng.integers(len(names)))]  # noqa: E731
        wood, fab, acc, stone = pick(woods), pick(fabrics), pick(fabrics + woods), pick(stones)
        return {"wood": (wood, tint(rng, "neutral")), "fabric": (fab, tint(rng, "colour")),
                "accent": (acc, tint(rng, bank.materials[acc].tint)), "stone": (stone, tint(rng, "neutral")),
                "metal": (None, (0.62, 0.62, 0.64))}

    return palette


def door_zones(plan: Plan, room: lay.Room, cfg: ApartmentConfig) -> list[lay.Rect]:
    """Furniture-free rectangles inside ``room`` in front of each of its doors."""
    t, depth = cfg.wall_thickness, cfg.door_clear_depth
    zones = []
    for d in plan.doors:
        if room.id not in d.rooms:
            continue
        half = (d.width + cfg.door_clear_extra) / 2
        cx, cz = d.center
        if d.axis == "x":
            zones.append((cx - t / 2 - depth, cz - half, cx + t / 2 + depth, cz + half))
        else:
            zones.append((cx - half, cz - t / 2 - depth, cx + half, cz + t / 2 + depth))
    return zones


def build_scene(plan: Plan, rng: np.random.Generator, cfg: ApartmentConfig, bank: TextureBank,
                dropped: set[str]) -> tuple[SceneMesh, dict]:
    """Emit the triangles of a plan (walls, doors, furniture minus ``dropped``, pictures) and its metadata."""
    periods = {n: m.period_m for n, m in bank.materials.items()}
    b = MeshBuilder(periods)
    t = cfg.wall_thickness
    build_walls(b, rng, plan, t)
    build_doors(b, plan, t)
    palette = _palette_fn(bank)
    furniture = []
    for room in plan.rooms:
        inner = lay.interior(room.rect, t)
        furniture += furnish_room(b, rng, room.id, room.type, inner, door_zones(plan, room, cfg), palette,
                                  cfg.walkway, dropped)
    pictures, atlas = place_pictures(b, rng, plan, furniture, bank, cfg)
    mesh = _to_mesh(b, bank, atlas, cfg.texture_size)
    meta = {
        "generator": "rnr_viz.scene.procedural", "ceiling_height": plan.height, "door_height": plan.door_h,
        "wall_thickness": t,
        "rooms": [{"id": r.id, "name": r.name, "type": r.type, "rect": list(r.rect),
                   "interior": [round(v, 4) for v in lay.interior(r.rect, t)],
                   "polygon": _poly(lay.interior(r.rect, t)),
                   "floor_material": plan.floor_mat[r.id][0], "wall_material": plan.wall_mat[r.id][0]} for r in plan.rooms],
        "doors": [{"center": [round(v, 4) for v in d.center], "width": d.width, "height": plan.door_h, "axis": d.axis,
                   "orientation": "wall along z (pass along x)" if d.axis == "x" else "wall along x (pass along z)",
                   "rooms": list(d.rooms)} for d in plan.doors],
        "furniture": [f for f in furniture if not f["dropped"]],
        "dropped": sorted(dropped),
        "pictures": pictures,
        "stats": {"num_triangles": mesh.num_faces, "num_rooms": sum(r.type != "hall" for r in plan.rooms),
                  "floor_area_m2": round(lay.floor_area(plan.rooms, t), 3),
                  "num_furniture": sum(not f["dropped"] for f in furniture), "num_pictures": len(pictures)},
    }
    return mesh, meta


def _poly(r: lay.Rect) -> list[list[float]]:
    return [[round(r[0], 4), round(r[1], 4)], [round(r[2], 4), round(r[1], 4)], [round(r[2], 4), round(r[3], 4)],
            [round(r[0], 4), round(r[3], 4)]]


def _to_mesh(b: MeshBuilder, bank: TextureBank, atlas: list[np.ndarray], size: int) -> SceneMesh:
    tris = np.concatenate(b.tris)
    mats = [m for ms in b.mats for m in ms]
    used = sorted({m for m in mats if m is not None and not m.startswith("atlas:")})
    index = {m: i for i, m in enumerate(used)}
    index.update({f"atlas:{k}": len(used) + k for k in range(len(atlas))})
    stack = [bank.texture(m) for m in used] + atlas
    return SceneMesh(
        vertices=tris.reshape(-1, 3).astype(np.float32),
        faces=np.arange(len(tris) * 3, dtype=np.int32).reshape(-1, 3),
        face_uv=np.concatenate(b.uvs).astype(np.float32),
        face_texture=np.array([index[m] if m is not None else -1 for m in mats], np.int32),
        face_color=np.concatenate(b.colors).astype(np.float32),
        textures=np.stack(stack) if stack else np.zeros((0, size, size, 3), np.uint8),
        floor_y=0.0, name="apartment",
    )


def _jsonable(d: dict) -> dict:
    return {k: list(v) if isinstance(v, tuple) else v for k, v in d.items()}


def _door_problems(grid, plan: Plan, main: int, t: float) -> tuple[list[int], list[str]]:
    """Indices of doors not in the main navigable component, and reasons for doors that open into the void."""
    blocked, void = [], []
    for i, d in enumerate(plan.doors):
        rc = grid.world_to_cell(np.asarray(d.center, np.float64))
        ok = bool(grid.in_bounds(rc)) and grid.component[rc[0], rc[1]] == main
        if not ok:
            blocked.append(i)
        a, b = (lay.room_at(plan.rooms, p, t) for p in lay.door_sides(d, t))
        if a is None or b is None or {a, b} != set(d.rooms):
            void.append(f"door {i} at {d.center} joins {a} and {b}, expected {d.rooms}")
    return blocked, void


def _offenders(grid, meta: dict, plan: Plan, blocked: list[int], main: int) -> list[str]:
    """Furniture to drop: pieces near a blocked door or touching a small navigable component."""
    pieces = [f for f in meta["furniture"] if f["kind"] != "rug"]
    out = set()
    for i in blocked:
        cx, cz = plan.doors[i].center
        out |= {f["id"] for f in pieces if _near(f["footprint"], cx, cz, 0.8)}
    small = np.argwhere((grid.component > 0) & (grid.component != main))
    if len(small):
        pts = grid.cell_to_world(small[:: max(1, len(small) // 400)])
        for f in pieces:
            x0, z0, x1, z1 = f["footprint"]
            m = 0.35
            if np.any((pts[:, 0] > x0 - m) & (pts[:, 0] < x1 + m) & (pts[:, 1] > z0 - m) & (pts[:, 1] < z1 + m)):
                out.add(f["id"])
    return sorted(out)


def _near(fp: list[float], x: float, z: float, r: float) -> bool:
    return fp[0] - r < x < fp[2] + r and fp[1] - r < z < fp[3] + r


def validate(mesh: SceneMesh, plan: Plan, meta: dict, cfg: ApartmentConfig) -> dict:
    """Navigability checks of a built apartment.

    Returns:
        ``ok``, ``reason``, ``repairable`` (dropping ``offenders`` may fix it) and ``stats`` (navigable area of the
        largest component in m^2, its share of all navigable cells, geodesic extent in metres).
    """
    from rnr_viz.scene.navigability import build_nav_grid

    grid = build_nav_grid(mesh, keep_largest=False)
    counts = np.bincount(grid.component.ravel())
    counts[0] = 0
    main = int(counts.argmax())
    frac = float(counts[main] / max(counts.sum(), 1))
    area = float(counts[main] * grid.res**2)
    blocked, void = _door_problems(grid, plan, main, cfg.wall_thickness)
    stats = {"navigable_area_m2": round(area, 3), "largest_component_frac": round(frac, 4),
             "navigable_all_components_m2": round(float(counts.sum() * grid.res**2), 3)}
    reasons = []
    if void:
        reasons.append("; ".join(void))
    if frac < cfg.min_largest_component:
        reasons.append(f"largest component {frac:.3f} < {cfg.min_largest_component}")
    if blocked:
        reasons.append(f"doors {blocked} not in the main component")
    if not cfg.navigable_area[0] <= area <= cfg.navigable_area[1]:
        reasons.append(f"navigable area {area:.1f} m^2 outside {cfg.navigable_area}")
    offenders = _offenders(grid, meta, plan, blocked, main) if (blocked or frac < cfg.min_largest_component) else []
    repairable = bool(reasons) and not void and bool(offenders) and set(offenders) - set(meta["dropped"]) != set()
    if not reasons:
        stats["geodesic_extent_m"] = round(_geodesic_extent(grid, main), 3)
    return {"ok": not reasons, "reason": "; ".join(reasons) or "ok", "repairable": repairable,
            "offenders": offenders, "stats": stats}


def _geodesic_extent(grid, main: int) -> float:
    """A lower bound of the navigable set's geodesic diameter (two fast-marching sweeps), metres."""
    from rnr_viz.scene.navigability import geodesic_distance_field

    cells = np.argwhere(grid.component == main)
    start = grid.cell_to_world(cells[len(cells) // 2])
    field = np.where(grid.component == main, geodesic_distance_field(grid, start), -1.0)
    far = np.unravel_index(np.argmax(np.where(np.isfinite(field), field, -1)), field.shape)
    field = geodesic_distance_field(grid, grid.cell_to_world(np.array(far)))
    return float(np.max(np.where((grid.component == main) & np.isfinite(field), field, 0.0)))
