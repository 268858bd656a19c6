"""Floor plans of the procedural apartments: axis-aligned rooms along a corridor spine, and the doors between them.

Part of the scene substitute for Gibson houses (RNR-Map's navigation environments): a corridor (the hall) runs
through the flat; rooms line both sides of it, a living block closes one end, optionally a room closes the other;
some bedrooms have an en-suite bath reachable only through them (detours). Rectangles are wall centre lines: a
room's walkable interior is its rectangle shrunk by half the wall thickness.
"""

from dataclasses import dataclass, replace

import numpy as np

Rect = tuple[float, float, float, float]
"""(x0, z0, x1, z1), metres, x0 < x1, z0 < z1."""


@dataclass(frozen=True)
class Room:
    """One room of the plan."""

    id: int
    type: str
    """bedroom, living, kitchen, bath, office, dining or hall."""
    name: str
    rect: Rect
    """Wall centre-line rectangle, metres."""


@dataclass(frozen=True)
class Door:
    """An open doorway in the wall between two rooms."""

    center: tuple[float, float]
    """(x, z) of the doorway centre on the wall centre line, metres."""
    width: float
    """Clear opening width, metres."""
    axis: str
    """``x`` if the wall is a line x = const (one walks through along x), else ``z``."""
    rooms: tuple[int, int]
    """Ids of the two rooms it connects."""


@dataclass(frozen=True)
class LayoutParams:
    """What the plan sampler needs from the apartment config."""

    num_rooms: tuple[int, int]
    """Inclusive range of rooms besides the hall."""
    door_width: tuple[float, float]
    """Door width range, metres."""
    wall_thickness: float
    """Wall thickness, metres."""
    floor_area: tuple[float, float]
    """Accepted interior floor area, m^2."""


WIDTHS = {"bath": (1.9, 2.6), "bedroom": (3.0, 4.4), "office": (2.6, 3.6), "kitchen": (2.8, 4.0), "dining": (3.0, 4.0)}
"""Room width along the corridor by type, metres."""


def interior(rect: Rect, t: float) -> Rect:
    """A wall rectangle shrunk by half the wall thickness ``t``."""
    return (rect[0] + t / 2, rect[1] + t / 2, rect[2] - t / 2, rect[3] - t / 2)


def _door_on(rng: np.random.Generator, p: LayoutParams, axis: str, coord: float, span: tuple[float, float],
             rooms: tuple[int, int], margin: float = 0.15) -> Door:
    """A door on the wall line ``axis = coord`` placed somewhere in ``span`` (leaving ``margin`` to the corners)."""
    lo, hi = span[0] + p.wall_thickness / 2 + margin, span[1] - p.wall_thickness / 2 - margin
    w = min(rng.uniform(*p.door_width), hi - lo)
    if w < p.door_width[0] - 1e-9:
        raise ValueError("wall too short for a door")
    c = rng.uniform(lo + w / 2, hi - w / 2)
    return Door((coord, c) if axis == "x" else (c, coord), round(float(w), 4), axis, rooms)


def _room_types(rng: np.random.Generator, n: int) -> list[str]:
    extras = rng.choice(["bedroom", "bedroom", "office", "bath", "dining"], size=max(n - 4, 0)).tolist()
    return ["living", "kitchen", "bath", "bedroom", *extras]


def _split_bands(rng: np.random.Generator, slots: list[dict]) -> tuple[list[dict], list[dict]]:
    order = list(rng.permutation(len(slots)))
    top: list[dict] = []
    bot: list[dict] = []
    for i in order:
        s = slots[i]
        (top if sum(x["w"] for x in top) <= sum(x["w"] for x in bot) else bot).append(s)
    return top, bot


def _sample(rng: np.random.Generator, p: LayoutParams) -> tuple[list[Room], list[Door]]:
    types = _room_types(rng, int(rng.integers(p.num_rooms[0], p.num_rooms[1] + 1)))
    kitchen_in_end = bool(rng.random() < 0.5)
    band = [t for t in types if t != "living" and not (kitchen_in_end and t == "kitchen")]
    ensuite = "bath" in band and "bedroom" in band and len(band) >= 3 and rng.random() < 0.5
    if ensuite:
        band.remove("bath")
    slots = [{"type": t, "w": rng.uniform(*WIDTHS[t]), "ensuite": False} for t in band]
    if ensuite:
        next(s for s in slots if s["type"] == "bedroom")["ensuite"] = True
    far = None
    cand = [s for s in slots if s["type"] in ("bedroom", "office", "dining") and not s["ensuite"]]
    if len(slots) >= 4 and cand and rng.random() < 0.5:
        far = cand[0]
        slots.remove(far)
    top, bot = _split_bands(rng, slots)
    cw = rng.uniform(1.35, 1.8)
    d_top, d_bot = rng.uniform(3.2, 4.8, size=2)
    if any(s["ensuite"] for s in top):
        d_top = max(d_top, 5.2)
    if any(s["ensuite"] for s in bot):
        d_bot = max(d_bot, 5.2)
    depth = d_top + cw + d_bot
    length = max(sum(s["w"] for s in top), sum(s["w"] for s in bot))
    live_len = rng.uniform(4.0, 6.0)
    rooms: list[Room] = []
    doors: list[Door] = []

    def add(t: str, rect: Rect) -> int:
        rooms.append(Room(len(rooms), t, f"{t}_{sum(r.type == t for r in rooms)}", tuple(round(float(v), 4) for v in rect)))
        return len(rooms) - 1

    hall = add("hall", (live_len, d_top, live_len + length, d_top + cw))
    corr_span = (d_top, d_top + cw)
    if kitchen_in_end:
        dk = rng.uniform(2.6, d_top)
        kit = add("kitchen", (0.0, 0.0, live_len, dk))
        liv = add("living", (0.0, dk, live_len, depth))
        doors.append(_door_on(rng, p, "z", dk, (0.0, live_len), (kit, liv)))
    else:
        liv = add("living", (0.0, 0.0, live_len, depth))
    doors.append(_door_on(rng, p, "x", live_len, corr_span, (liv, hall), margin=0.08))
    for side, lst in (("top", top), ("bot", bot)):
        scale = length / sum(s["w"] for s in lst)
        x = live_len
        for s in lst:
            x1 = x + s["w"] * scale
            z0, z1 = (0.0, d_top) if side == "top" else (d_top + cw, depth)
            zc = d_top if side == "top" else d_top + cw
            if s["ensuite"]:
                db = rng.uniform(1.9, 2.2)
                zb = z0 + db if side == "top" else z1 - db
                bath = add("bath", (x, z0, x1, zb) if side == "top" else (x, zb, x1, z1))
                rid = add(s["type"], (x, zb, x1, z1) if side == "top" else (x, z0, x1, zb))
                doors.append(_door_on(rng, p, "z", zb, (x, x1), (bath, rid)))
            else:
                rid = add(s["type"], (x, z0, x1, z1))
            doors.append(_door_on(rng, p, "z", zc, (x, x1), (rid, hall)))
            if (s["type"] in ("kitchen", "dining") and not kitchen_in_end and not s["ensuite"]
                    and abs(x - live_len) < 1e-6 and rng.random() < 0.7):
                doors.append(_door_on(rng, p, "x", live_len, (z0, z1), (rid, liv)))
            x = x1
    if far is not None:
        fid = add(far["type"], (live_len + length, 0.0, live_len + length + max(far["w"], 3.0), depth))
        doors.append(_door_on(rng, p, "x", live_len + length, corr_span, (hall, fid), margin=0.08))
    return rooms, doors


def _transform(rooms: list[Room], doors: list[Door], flip_x: bool, flip_z: bool, swap: bool) -> tuple[list[Room], list[Door]]:
    x_max = max(r.rect[2] for r in rooms)
    z_max = max(r.rect[3] for r in rooms)

    def pt(x: float, z: float) -> tuple[float, float]:
        x, z = (x_max - x if flip_x else x), (z_max - z if flip_z else z)
        return (z, x) if swap else (x, z)

    out_r = []
    for r in rooms:
        (ax, az), (bx, bz) = pt(r.rect[0], r.rect[1]), pt(r.rect[2], r.rect[3])
        out_r.append(replace(r, rect=(min(ax, bx), min(az, bz), max(ax, bx), max(az, bz))))
    out_d = [replace(d, center=pt(*d.center), axis=({"x": "z", "z": "x"}[d.axis] if swap else d.axis)) for d in doors]
    return out_r, out_d


def floor_area(rooms: list[Room], t: float) -> float:
    """Total interior floor area, m^2."""
    return float(sum((r[2] - r[0]) * (r[3] - r[1]) for r in (interior(x.rect, t) for x in rooms)))


def sample_layout(rng: np.random.Generator, p: LayoutParams, max_tries: int = 100) -> tuple[list[Room], list[Door]]:
    """Sample a plan whose interior floor area lies in ``p.floor_area``; randomly mirrored / rotated by 90 deg.

    Raises:
        RuntimeError: no plan met the area range in ``max_tries`` samples.
    """
    for _ in range(max_tries):
        try:
            rooms, doors = _sample(rng, p)
        except ValueError:
            continue
        if p.floor_area[0] <= floor_area(rooms, p.wall_thickness) <= p.floor_area[1]:
            flips = rng.random(3) < 0.5
            return _transform(rooms, doors, bool(flips[0]), bool(flips[1]), bool(flips[2]))
    raise RuntimeError(f"no floor plan with area in {p.floor_area} m^2 after {max_tries} tries")


def door_sides(door: Door, t: float) -> tuple[tuple[float, float], tuple[float, float]]:
    """Two floor points 0.3 m beyond the wall faces on either side of a doorway, (x, z)."""
    off = t / 2 + 0.3
    cx, cz = door.center
    if door.axis == "x":
        return (cx - off, cz), (cx + off, cz)
    return (cx, cz - off), (cx, cz + off)


def room_at(rooms: list[Room], xz: tuple[float, float], t: float) -> int | None:
    """Id of the room whose interior contains the point, or None (inside a wall or outside the flat)."""
    for r in rooms:
        x0, z0, x1, z1 = interior(r.rect, t)
        if x0 < xz[0] < x1 and z0 < xz[1] < z1:
            return r.id
    return None
