"""Walls, doorways and framed wall pictures of the procedural apartments.

Walls have thickness: every room shows the inner faces of its walls (inset by half the wall thickness from the
centre lines), and every doorway is closed through the wall by two jambs, a lintel soffit at door height and a floor
threshold, with identical white trims on both faces. Pictures are textured quads in frames, packed 4 per texture.
"""

import numpy as np

from rnr_viz.scene import layout as lay
from rnr_viz.scene.furniture import SIDES, MeshBuilder
from rnr_viz.scene.textures import PAINTING_STYLES, PHOTOS, TextureBank

TRIM = (0.93, 0.92, 0.88)
"""Colour of door jambs and trims (all doors alike), [0, 1]."""
CEILING = (0.93, 0.93, 0.92)
"""Ceiling colour (plain, untextured), [0, 1]."""


def side_line(side: str, inner: lay.Rect) -> tuple[str, float, float, float, tuple[float, float, float]]:
    """(axis of the wall line, its coordinate, along-start, along-end, inward normal) of one interior side."""
    x0, z0, x1, z1 = inner
    return {"z0": ("z", z0, x0, x1, (0, 0, 1)), "z1": ("z", z1, x0, x1, (0, 0, -1)),
            "x0": ("x", x0, z0, z1, (1, 0, 0)), "x1": ("x", x1, z0, z1, (-1, 0, 0))}[side]


def side_doors(plan, room: lay.Room, side: str) -> list[lay.Door]:
    """Doors in the wall on ``side`` of ``room``."""
    coord = {"z0": room.rect[1], "z1": room.rect[3], "x0": room.rect[0], "x1": room.rect[2]}[side]
    axis = "z" if side[0] == "z" else "x"
    k = 1 if axis == "z" else 0
    lo, hi = (room.rect[0], room.rect[2]) if axis == "z" else (room.rect[1], room.rect[3])
    return [d for d in plan.doors if d.axis == axis and abs(d.center[k] - coord) < 1e-3 and lo < d.center[1 - k] < hi
            and room.id in d.rooms]


def _wall_quad(axis: str, c: float, a: float, b_: float, y0: float, y1: float) -> np.ndarray:
    if axis == "z":
        return np.array([[a, y0, c], [b_, y0, c], [b_, y1, c], [a, y1, c]])
    return np.array([[c, y0, a], [c, y0, b_], [c, y1, b_], [c, y1, a]])


def build_walls(b: MeshBuilder, rng: np.random.Generator, plan, t: float) -> None:
    """Floors, ceilings and the inner wall faces of every room (split around doorways, lintels above them)."""
    H = plan.height
    for room in plan.rooms:
        x0, z0, x1, z1 = inner = lay.interior(room.rect, t)
        fm, ftint = plan.floor_mat[room.id]
        wm, wtint = plan.wall_mat[room.id]
        b.quad(np.array([[x0, 0, z0], [x1, 0, z0], [x1, 0, z1], [x0, 0, z1]]), (0, 1, 0), fm, ftint, tuple(rng.uniform(0, 1, 2)))
        b.quad(np.array([[x0, H, z0], [x1, H, z0], [x1, H, z1], [x0, H, z1]]), (0, -1, 0), None, CEILING)
        off = tuple(rng.uniform(0, 1, 2))
        for side in SIDES:
            axis, c, a0, a1, n = side_line(side, inner)
            cuts = sorted((d.center[0 if axis == "z" else 1] - d.width / 2, d.center[0 if axis == "z" else 1] + d.width / 2)
                          for d in side_doors(plan, room, side))
            pos = a0
            for lo, hi in cuts:
                b.quad(_wall_quad(axis, c, pos, lo, 0.0, H), n, wm, wtint, off)
                b.quad(_wall_quad(axis, c, lo, hi, plan.door_h, H), n, wm, wtint, off)
                pos = hi
            b.quad(_wall_quad(axis, c, pos, a1, 0.0, H), n, wm, wtint, off)


def build_doors(b: MeshBuilder, plan, t: float) -> None:
    """Jambs, soffit, threshold and trims of every doorway."""
    h, tr = plan.door_h, 0.06
    for d in plan.doors:
        cx, cz = d.center
        a, c = (cz, cx) if d.axis == "x" else (cx, cz)  # along-wall coordinate, wall-line coordinate
        lo, hi, n0, n1 = a - d.width / 2, a + d.width / 2, c - t / 2, c + t / 2

        def P(al: float, y: float, ac: float) -> list[float]:
            return [ac, y, al] if d.axis == "x" else [al, y, ac]

        nrm = lambda s: (0, 0, s) if d.axis == "x" else (s, 0, 0)  # noqa: E731  along-wall direction
        b.quad(np.array([P(lo, 0, n0), P(lo, 0, n1), P(lo, h, n1), P(lo, h, n0)]), nrm(1), None, TRIM)
        b.quad(np.array([P(hi, 0, n0), P(hi, 0, n1), P(hi, h, n1), P(hi, h, n0)]), nrm(-1), None, TRIM)
        b.quad(np.array([P(lo, h, n0), P(hi, h, n0), P(hi, h, n1), P(lo, h, n1)]), (0, -1, 0), None, TRIM)
        b.quad(np.array([P(lo, 0, n0), P(hi, 0, n0), P(hi, 0, n1), P(lo, 0, n1)]), (0, 1, 0), None, (0.55, 0.45, 0.35))
        for face, s in ((n0, -1), (n1, 1)):
            for lo_, hi_, y0, y1 in ((lo - tr, lo, 0, h + tr), (hi, hi + tr, 0, h + tr), (lo, hi, h, h + tr)):
                p, q = P(lo_, y0, face), P(hi_, y1, face + s * 0.015)
                b.box(tuple(np.minimum(p, q)), tuple(np.maximum(p, q)), None, TRIM)


def picture_names(rng: np.random.Generator, n: int) -> list[str]:
    """``n`` distinct picture names: the bundled photos in random order, then procedural paintings."""
    photos = [str(p) for p in rng.permutation(sorted(PHOTOS))]
    paint = [f"paint_{PAINTING_STYLES[int(rng.integers(len(PAINTING_STYLES)))]}_{int(rng.integers(1 << 30))}" for _ in range(n)]
    mixed = photos[: int(rng.integers(2, len(photos) + 1))] + paint
    order = rng.permutation(len(mixed))
    return [mixed[i] for i in order][:n]


def _free(a: float, b_: float, y0: float, blocked: list[tuple[float, float, float]]) -> bool:
    return all(b_ < lo or a > hi or y0 > top for lo, hi, top in blocked)


def _blocked(plan, room: lay.Room, side: str, furniture: list[dict], t: float) -> list[tuple[float, float, float]]:
    """Intervals (along lo, along hi, top height) on a wall that pictures must avoid."""
    k = 0 if side[0] == "z" else 1
    out = [(d.center[k] - d.width / 2 - 0.2, d.center[k] + d.width / 2 + 0.2, 9.0) for d in side_doors(plan, room, side)]
    for f in furniture:
        if f["room"] == room.id and f["side"] == side:
            fp = f["footprint"]
            out.append((fp[k] - 0.05, fp[k + 2] + 0.05, f["height"] + 0.12))
    return out


def place_pictures(b: MeshBuilder, rng: np.random.Generator, plan, furniture: list[dict], bank: TextureBank,
                   cfg) -> tuple[list[dict], list[np.ndarray]]:
    """1-3 distinct framed pictures per room; returns their records and the picture atlas textures."""
    t, cell = cfg.wall_thickness, cfg.picture_cell
    names = picture_names(rng, cfg.pictures_per_room[1] * len(plan.rooms))
    records: list[dict] = []
    cells: list[np.ndarray] = []
    for room in plan.rooms:
        inner = lay.interior(room.rect, t)
        want = int(rng.integers(cfg.pictures_per_room[0], cfg.pictures_per_room[1] + 1))
        placed: dict[str, list] = {s: _blocked(plan, room, s, furniture, t) for s in SIDES}
        got = 0
        for _ in range(60):
            if got == want:
                break
            side = SIDES[int(rng.integers(4))]
            axis, c, a0, a1, n = side_line(side, inner)
            aspect = float(rng.choice([0.75, 1.0, 1.33, 1.5]))
            ph = float(rng.uniform(0.4, 0.75))
            pw = aspect * ph
            yc = float(rng.uniform(1.45, 1.7))
            if a1 - a0 < pw + 0.7 or yc + ph / 2 > plan.height - 0.2:
                continue
            a = float(rng.uniform(a0 + 0.3, a1 - 0.3 - pw))
            if not _free(a - 0.1, a + pw + 0.1, yc - ph / 2 - 0.06, placed[side]):
                continue
            name = names[len(records)]
            _emit_picture(b, side, axis, c, a, pw, ph, yc, n, len(records), cell)
            cells.append(bank.picture(name, cell, aspect))
            placed[side].append((a - 0.1, a + pw + 0.1, 9.0))
            centre = (a + pw / 2, yc, c + 0.033 * (n[0] + n[2]))
            pos = [centre[2], centre[1], centre[0]] if axis == "x" else list(centre)
            records.append({"image": name, "room": room.id, "position": [round(float(v), 4) for v in pos],
                            "size": [round(pw, 4), round(ph, 4)], "normal": list(n)})
            got += 1
    return records, _atlas(cells, cfg.texture_size, cell)


def _emit_picture(b: MeshBuilder, side: str, axis: str, c: float, a: float, pw: float, ph: float, yc: float,
                  n: tuple, index: int, cell: int) -> None:
    s = n[0] + n[2]  # +1 or -1 into the room
    fr, depth = 0.045, 0.03
    y0, y1 = yc - ph / 2, yc + ph / 2
    P = (lambda al, y, off: [c + s * off, y, al]) if axis == "x" else (lambda al, y, off: [al, y, c + s * off])
    p, q = P(a - fr, y0 - fr, 0.0), P(a + pw + fr, y1 + fr, depth)
    b.box(tuple(np.minimum(p, q)), tuple(np.maximum(p, q)), None, (0.25, 0.18, 0.12) if index % 3 else (0.08, 0.08, 0.08))
    # the viewer faces -n: their right is +x on z0, -x on z1, -z on x0, +z on x1
    right_is_plus = side in ("z0", "x1")
    la, ra = (a, a + pw) if right_is_plus else (a + pw, a)
    quad = np.array([P(la, y0, depth + 0.003), P(ra, y0, depth + 0.003), P(ra, y1, depth + 0.003), P(la, y1, depth + 0.003)])
    k = index % 4
    eps = 1.5 / (2 * cell)
    u0, u1 = (k % 2) / 2 + eps, (k % 2 + 1) / 2 - eps
    vt, vb = 1 - (k // 2) / 2 - eps, 1 - (k // 2 + 1) / 2 + eps
    uv = np.array([[u0, vb], [u1, vb], [u1, vt], [u0, vt]])
    tri_uv = np.stack([uv[[0, 1, 2]], uv[[0, 2, 3]]])
    b.quad(quad, n, f"atlas:{index // 4}", (1.0, 1.0, 1.0), uv=tri_uv)


def _atlas(cells: list[np.ndarray], size: int, cell: int) -> list[np.ndarray]:
    """Pack (cell, cell, 3) pictures 4 per (size, size) texture, row-major from the top-left."""
    if size != 2 * cell:
        raise ValueError(f"picture_cell must be texture_size / 2, got {cell} and {size}")
    out = []
    for i in range(0, len(cells), 4):
        tex = np.full((size, size, 3), 128, np.uint8)
        for k, img in enumerate(cells[i:i + 4]):
            r, c = divmod(k, 2)
            tex[r * cell:(r + 1) * cell, c * cell:(c + 1) * cell] = img
        out.append(tex)
    return out
