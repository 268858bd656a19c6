"""Furniture assemblies of the procedural apartments as lists of primitives in a local frame.

Each builder takes a seeded generator and returns ``(w, d, h, parts)``: width along the wall, depth away from it
(back at z = 0), overall height (metres) and :class:`~rnr_viz.scene.furniture.Part` primitives.
"""

from collections.abc import Callable

import numpy as np

from rnr_viz.scene.furniture import Part

Assembly = tuple[float, float, float, list[Part]]
G = np.random.Generator


BOOK_COLOURS = [(0.7, 0.15, 0.12), (0.15, 0.3, 0.6), (0.2, 0.5, 0.25), (0.85, 0.75, 0.3), (0.9, 0.88, 0.8),
                (0.35, 0.2, 0.15), (0.5, 0.2, 0.5), (0.1, 0.1, 0.12), (0.85, 0.45, 0.2), (0.4, 0.6, 0.7)]
"""A small palette (the glb writer groups faces by colour, so few distinct colours keep files small)."""


def _legs(w: float, d: float, h: float, t: float, role: str, inset: float = 0.04) -> list[Part]:
    xs, zs = (inset, w - inset - t), (inset, d - inset - t)
    return [Part("box", (x, 0.0, z), (x + t, h, z + t), role) for x in xs for z in zs]


def table(r: G, w: float, d: float, h: float = 0.75) -> Assembly:
    parts = [Part("box", (0.0, h - 0.04, 0.0), (w, h, d), "wood"), *_legs(w, d, h - 0.04, 0.045, "wood")]
    return w, d, h, parts


def chair_parts(x: float, z: float, flip: bool) -> list[Part]:
    """A 0.44 x 0.44 chair whose back is at low z (or high z if ``flip``), origin (x, z)."""
    s = 0.44
    parts = [Part("box", (x, 0.43, z), (x + s, 0.47, z + s), "accent"), *[
        Part("box", (x + p.a[0], 0.0, z + p.a[2]), (x + p.b[0], 0.43, z + p.b[2]), "wood")
        for p in _legs(s, s, 0.43, 0.035, "wood", 0.02)]]
    zb = (z + s - 0.04, z + s) if flip else (z, z + 0.04)
    parts.append(Part("box", (x, 0.47, zb[0]), (x + s, 0.9, zb[1]), "wood"))
    return parts


def dining_set(r: G) -> Assembly:
    w, d = r.uniform(1.2, 1.8), r.uniform(0.8, 0.95)
    _, _, _, top = table(r, w, d)
    n = 2 if w < 1.5 else 3
    parts = [Part("box", (p.a[0], p.a[1], p.a[2] + 0.5), (p.b[0], p.b[1], p.b[2] + 0.5), p.role) for p in top]
    for i in range(n):
        x = (i + 0.5) * w / n - 0.22
        parts += chair_parts(x, 0.0, False) + chair_parts(x, d + 0.56, True)
    return w, d + 1.0, 0.9, parts


def bed(r: G, single: bool = False) -> Assembly:
    """A bed with headboard, mattress, blanket and pillows, with a nightstand and lamp on each side unless ``single``."""
    bw = 0.95 if single else float(r.choice([0.95, 1.4, 1.6, 1.8]))
    L, ns = r.uniform(2.0, 2.15), (0.0 if single else 0.45)
    w = bw + 2 * ns
    hb = r.uniform(0.9, 1.2)
    parts = [
        Part("box", (ns, 0.0, 0.0), (ns + bw, hb, 0.07), "wood"),
        Part("box", (ns, 0.0, 0.07), (ns + bw, 0.32, L), "wood"),
        Part("box", (ns + 0.03, 0.32, 0.09), (ns + bw - 0.03, 0.55, L - 0.02), "plain", (0.93, 0.92, 0.9)),
        Part("box", (ns + 0.02, 0.55, 0.75), (ns + bw - 0.02, 0.58, L), "fabric"),
    ]
    n_p = 1 if bw < 1.2 else 2
    for i in range(n_p):
        x = ns + 0.06 + i * (bw - 0.12) / n_p
        parts.append(Part("box", (x + 0.02, 0.55, 0.12), (x + (bw - 0.12) / n_p - 0.02, 0.68, 0.5), "plain", (0.97, 0.97, 0.95)))
    if not single:
        for x in (0.0, ns + bw + 0.0):
            parts.append(Part("box", (x + 0.02, 0.0, 0.02), (x + ns - 0.02, 0.5, 0.42), "wood", (0.85, 0.85, 0.85)))
        parts += lamp_parts(0.22, 0.22, 0.5)
    return w, L, hb, parts


def lamp_parts(x: float, z: float, y: float) -> list[Part]:
    return [Part("cyl", (x, y, z), (0.025, y + 0.3, 0), "metal"),
            Part("cyl", (x, y + 0.22, z), (0.12, y + 0.42, 0), "plain", (0.98, 0.9, 0.7))]


def floor_lamp(r: G) -> Assembly:
    parts = [Part("cyl", (0.2, 0.0, 0.2), (0.16, 0.03, 0), "metal"), Part("cyl", (0.2, 0.0, 0.2), (0.018, 1.5, 0), "metal"),
             Part("cyl", (0.2, 1.35, 0.2), (0.2, 1.62, 0), "plain", (0.98, 0.92, 0.75))]
    return 0.4, 0.4, 1.62, parts


def sofa(r: G, w: float | None = None) -> Assembly:
    w = w or r.uniform(1.8, 2.5)
    d, arm = r.uniform(0.85, 0.95), 0.16
    parts = [Part("box", (0, 0, 0), (w, 0.42, d), "fabric", (0.85, 0.85, 0.85)),
             Part("box", (0, 0.42, 0), (w, 0.85, 0.2), "fabric"),
             Part("box", (0, 0.42, 0), (arm, 0.62, d), "fabric"), Part("box", (w - arm, 0.42, 0), (w, 0.62, d), "fabric")]
    n = max(1, int((w - 2 * arm) // 0.7))
    cw = (w - 2 * arm) / n
    for i in range(n):
        parts.append(Part("box", (arm + i * cw + 0.01, 0.42, 0.2), (arm + (i + 1) * cw - 0.01, 0.52, d - 0.02), "fabric", (1.05, 1.05, 1.05)))
    return w, d, 0.85, parts


def armchair(r: G) -> Assembly:
    return sofa(r, r.uniform(0.8, 0.95))


def shelf(r: G, books: bool = True) -> Assembly:
    w, d, h = r.uniform(0.8, 1.6), r.uniform(0.28, 0.35), r.uniform(1.6, 2.0)
    t, n = 0.025, int(r.integers(4, 6))
    parts = [Part("box", (0, 0, 0), (t, h, d), "wood"), Part("box", (w - t, 0, 0), (w, h, d), "wood"),
             Part("box", (t, 0, 0), (w - t, h, 0.015), "wood", (0.8, 0.8, 0.8))]
    step = (h - t) / n
    for i in range(n + 1):
        y = i * step
        parts.append(Part("box", (t, y, 0.015), (w - t, y + t, d), "wood"))
        if books and i < n and r.random() < 0.85:
            x = t + r.uniform(0.0, 0.15)
            while x < w - t - 0.06:
                bw, bh = r.uniform(0.025, 0.06), min(r.uniform(0.6, 0.9) * step, step - t - 0.01)
                col = BOOK_COLOURS[int(r.integers(len(BOOK_COLOURS)))]
                parts.append(Part("box", (x, y + t, 0.03), (min(x + bw, w - t), y + t + bh, d - r.uniform(0.02, 0.06)), "plain", col))
                x += bw + (r.uniform(0.05, 0.3) if r.random() < 0.08 else 0.002)
    return w, d, h, parts


def wardrobe(r: G) -> Assembly:
    w, d, h = r.uniform(1.0, 2.0), 0.6, r.uniform(2.0, 2.2)
    n = 2 if w < 1.5 else 3
    parts = [Part("box", (0, 0.0, 0), (w, h, d), "wood"), Part("box", (0, 0.0, 0), (w, 0.08, d + 0.005), "plain", (0.2, 0.2, 0.2))]
    for i in range(1, n):
        x = i * w / n
        parts.append(Part("box", (x - 0.005, 0.1, d), (x + 0.005, h - 0.02, d + 0.006), "plain", (0.15, 0.15, 0.15)))
        parts.append(Part("box", (x - 0.06, 1.0, d), (x - 0.04, 1.25, d + 0.03), "metal"))
    return w, d, h, parts


def dresser(r: G, depth: float = 0.45) -> Assembly:
    w, h = r.uniform(0.8, 1.5), r.uniform(0.75, 0.9)
    parts = [Part("box", (0, 0, 0), (w, h, depth), "wood")]
    for k in range(1, 4):
        y = k * h / 4
        parts.append(Part("box", (0.02, y - 0.006, depth), (w - 0.02, y + 0.006, depth + 0.006), "plain", (0.2, 0.18, 0.15)))
    return w, depth, h, parts


def tv_stand(r: G) -> Assembly:
    w, _, h, parts = dresser(r, 0.42)
    tw = min(w - 0.1, r.uniform(0.9, 1.3))
    x0 = (w - tw) / 2
    parts += [Part("box", (w / 2 - 0.1, h, 0.1), (w / 2 + 0.1, h + 0.05, 0.3), "plain", (0.1, 0.1, 0.1)),
              Part("box", (x0, h + 0.05, 0.17), (x0 + tw, h + 0.05 + tw * 0.58, 0.22), "plain", (0.06, 0.06, 0.07))]
    return w, 0.42, h + 0.05 + tw * 0.58, parts


def desk(r: G) -> Assembly:
    w, d = r.uniform(1.1, 1.5), r.uniform(0.6, 0.7)
    _, _, _, parts = table(r, w, d)
    parts += [Part("box", (w * 0.3, 0.75, 0.08), (w * 0.7, 0.77, 0.25), "plain", (0.1, 0.1, 0.1)),
              Part("box", (w * 0.32, 0.77, 0.12), (w * 0.68, 1.1, 0.15), "plain", (0.08, 0.08, 0.1))]
    parts += lamp_parts(w - 0.15, 0.15, 0.75)
    parts += chair_parts(w / 2 - 0.22, d + 0.08, True)
    return w, d + 0.55, 1.17, parts


def counter(r: G, w: float) -> Assembly:
    d, h = 0.62, 0.9
    parts = [Part("box", (0, 0.08, 0), (w, h - 0.04, d - 0.02), "wood"), Part("box", (0, 0, 0), (w, 0.08, d - 0.06), "plain", (0.2, 0.2, 0.2)),
             Part("box", (0, h - 0.04, 0), (w, h, d), "stone")]
    sx = r.uniform(0.2, w - 0.8)
    parts.append(Part("box", (sx, h, 0.12), (sx + 0.5, h + 0.01, 0.5), "metal", (0.8, 0.8, 0.85)))
    if w > 1.6:
        hx = sx + 0.65 if sx + 1.3 < w else sx - 0.75
        parts.append(Part("box", (hx, h, 0.05), (hx + 0.6, h + 0.015, 0.6), "plain", (0.08, 0.08, 0.08)))
    for k in range(1, int(w / 0.6)):
        parts.append(Part("box", (k * w / int(w / 0.6) - 0.004, 0.1, d - 0.02), (k * w / int(w / 0.6) + 0.004, h - 0.06, d - 0.014), "plain", (0.2, 0.2, 0.2)))
    parts.append(Part("box", (0, 1.45, 0), (w, 2.15, 0.35), "wood"))
    return w, d, 2.15, parts


def fridge(r: G) -> Assembly:
    w, d, h = r.uniform(0.6, 0.72), 0.66, r.uniform(1.75, 1.95)
    parts = [Part("box", (0, 0, 0), (w, h, d), "plain", (0.9, 0.9, 0.92)),
             Part("box", (0.02, h * 0.62, d), (w - 0.02, h * 0.62 + 0.01, d + 0.005), "plain", (0.3, 0.3, 0.3)),
             Part("box", (w - 0.08, h * 0.3, d), (w - 0.06, h * 0.55, d + 0.04), "metal")]
    return w, d, h, parts


def bathtub(r: G) -> Assembly:
    w, d, h, rim = r.uniform(1.5, 1.7), r.uniform(0.7, 0.8), 0.55, 0.07
    white = (0.96, 0.96, 0.97)
    parts = [Part("box", (0, 0, 0), (w, 0.25, d), "plain", white),
             Part("box", (rim, 0.25, rim), (w - rim, 0.4, d - rim), "plain", (0.7, 0.82, 0.9)),
             Part("box", (0, 0, 0), (rim, h, d), "plain", white), Part("box", (w - rim, 0, 0), (w, h, d), "plain", white),
             Part("box", (rim, 0, 0), (w - rim, h, rim), "plain", white), Part("box", (rim, 0, d - rim), (w - rim, h, d), "plain", white)]
    return w, d, h, parts


def toilet(r: G) -> Assembly:
    white = (0.95, 0.95, 0.96)
    parts = [Part("box", (0.02, 0.0, 0.0), (0.42, 0.8, 0.18), "plain", white),
             Part("cyl", (0.22, 0.0, 0.42), (0.17, 0.4, 0), "plain", white),
             Part("box", (0.05, 0.4, 0.22), (0.39, 0.43, 0.62), "plain", (0.98, 0.98, 0.98))]
    return 0.44, 0.64, 0.8, parts


def sink(r: G) -> Assembly:
    w = r.uniform(0.6, 0.9)
    parts = [Part("box", (0, 0, 0), (w, 0.8, 0.45), "wood"), Part("box", (0, 0.8, 0), (w, 0.85, 0.48), "stone"),
             Part("box", (w / 2 - 0.2, 0.85, 0.1), (w / 2 + 0.2, 0.86, 0.4), "plain", (0.9, 0.92, 0.95)),
             Part("box", (0.05, 1.2, 0.0), (w - 0.05, 1.85, 0.02), "plain", (0.75, 0.82, 0.86))]
    return w, 0.48, 1.85, parts


def plant(r: G) -> Assembly:
    pr, ph, fr = r.uniform(0.13, 0.2), r.uniform(0.28, 0.45), r.uniform(0.25, 0.4)
    s = 2 * max(pr, fr) + 0.02
    c = s / 2
    green = tuple(np.array([0.25, 0.5, 0.2]) * r.uniform(0.7, 1.2, 3))
    parts = [Part("cyl", (c, 0.0, c), (pr, ph, 0), "accent", (0.9, 0.75, 0.6)),
             Part("sphere", (c, ph + fr * 0.8, c), (fr, 0, 0), "plain", green)]
    if r.random() < 0.5:
        parts.append(Part("sphere", (c, ph + fr * 1.9, c), (fr * 0.7, 0, 0), "plain", green))
    return s, s, ph + fr * 2.6, parts


def coffee_table(r: G) -> Assembly:
    return table(r, r.uniform(0.9, 1.3), r.uniform(0.5, 0.7), 0.42)


def console(r: G) -> Assembly:
    return dresser(r, 0.32)


def rug(r: G, w: float, d: float) -> Assembly:
    return w, d, 0.012, [Part("box", (0, 0.0, 0), (w, 0.012, d), "fabric", tuple(r.uniform(0.6, 1.0, 3)))]


BUILDERS: dict[str, Callable[[G], Assembly]] = {
    "bed": bed, "sofa": sofa, "armchair": armchair, "shelf": shelf, "wardrobe": wardrobe, "dresser": dresser,
    "tv_stand": tv_stand, "desk": desk, "fridge": fridge, "bathtub": bathtub, "toilet": toilet, "sink": sink,
    "plant": plant, "floor_lamp": floor_lamp, "coffee_table": coffee_table, "dining_set": dining_set, "console": console,
}
"""Assembly kind -> builder (``counter`` and ``rug`` take a size and are called directly)."""
