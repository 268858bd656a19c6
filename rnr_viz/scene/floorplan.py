"""Top-down floor plans of scenes (rooms, doors, furniture, navigable area) for docs and for checking generated houses.

Orientation follows the navigation grid: +X to the right, +Z down (image rows grow with +Z), seen from above.
CLI: ``python -m rnr_viz.scene.floorplan SCENE.glb --out plan.png [--up-axis y]`` or ``--seed N``.
"""

import argparse
from pathlib import Path

import cv2
import numpy as np
from jaxtyping import UInt8

from rnr_viz.scene.types import SceneMesh

NAVIGABLE = (236, 240, 232)
FLOOR = (200, 200, 200)
OBSTACLE = (96, 96, 104)
WALL = (40, 40, 48)
DOOR = (230, 60, 40)
FURNITURE = (150, 120, 90)
RUG = (214, 200, 170)


def _to_px(xz: np.ndarray, origin: np.ndarray, ppm: float) -> np.ndarray:
    return np.round((np.asarray(xz, np.float64) - origin) * ppm).astype(np.int32)


def draw_floorplan(mesh: SceneMesh, grid=None, px_per_m: float = 40.0) -> UInt8[np.ndarray, "H W 3"]:
    """Render a floor plan as an RGB image.

    Args:
        mesh: the scene; room / door / furniture outlines come from ``mesh.metadata`` when the generator wrote them.
        grid: its :class:`~rnr_viz.scene.navigability.NavGrid` (built here when None).
        px_per_m: image scale, pixels per metre.

    Returns:
        (H, W, 3) uint8 image, +X right and +Z down.
    """
    from rnr_viz.scene.navigability import build_nav_grid

    if px_per_m <= 0:
        raise ValueError(f"px_per_m must be > 0, got {px_per_m}")
    grid = grid if grid is not None else build_nav_grid(mesh)
    R, C = grid.shape
    origin = np.asarray(grid.origin_xz, np.float64)
    W, H = int(np.ceil(C * grid.res * px_per_m)), int(np.ceil(R * grid.res * px_per_m))
    cells = np.zeros((R, C, 3), np.uint8)
    cells[:] = 255
    cells[grid.floor] = FLOOR
    cells[grid.obstacle] = OBSTACLE
    cells[grid.navigable] = NAVIGABLE
    img = cv2.resize(cells, (W, H), interpolation=cv2.INTER_NEAREST)
    img = np.concatenate([img, np.full((40, W, 3), 255, np.uint8)], 0)
    meta = mesh.metadata or {}
    for f in meta.get("furniture", []):
        x0, z0, x1, z1 = f["footprint"]
        p, q = _to_px((x0, z0), origin, px_per_m), _to_px((x1, z1), origin, px_per_m)
        if f["kind"] == "rug":
            cv2.rectangle(img, tuple(p.tolist()), tuple(q.tolist()), RUG, 1)
        else:
            cv2.rectangle(img, tuple(p.tolist()), tuple(q.tolist()), FURNITURE, 1)
    for r in meta.get("rooms", []):
        poly = _to_px(np.asarray(r["polygon"]), origin, px_per_m)
        cv2.polylines(img, [poly.reshape(-1, 1, 2)], True, WALL, 2)
        c = poly.mean(0).astype(int)
        label = r["name"].replace("_0", "")
        (tw, th), _ = cv2.getTextSize(label, cv2.FONT_HERSHEY_SIMPLEX, 0.4, 1)
        cv2.putText(img, label, (int(c[0] - tw / 2), int(c[1] + th / 2)), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (20, 20, 90), 1, cv2.LINE_AA)
    t = float(meta.get("wall_thickness", 0.12))
    for d in meta.get("doors", []):
        cx, cz = d["center"]
        hw = d["width"] / 2
        a, b = ((cx - t, cz - hw), (cx + t, cz + hw)) if d["axis"] == "x" else ((cx - hw, cz - t), (cx + hw, cz + t))
        cv2.rectangle(img, tuple(_to_px(a, origin, px_per_m).tolist()), tuple(_to_px(b, origin, px_per_m).tolist()), DOOR, -1)
    _scale_bar(img, px_per_m)
    return img


def _scale_bar(img: np.ndarray, ppm: float) -> None:
    h = img.shape[0]
    length = 1.0 if img.shape[1] < 8 * ppm else 5.0
    x0, y = 10, h - 14
    cv2.line(img, (x0, y), (x0 + int(length * ppm), y), (0, 0, 0), 3)
    cv2.putText(img, f"{length:g} m", (x0 + int(length * ppm) + 6, y + 5), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1, cv2.LINE_AA)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description="Draw a scene's floor plan as a PNG (+X right, +Z down).")
    p.add_argument("scene", nargs="?", help="scene file (.glb/.gltf/.obj/.ply)")
    p.add_argument("--seed", type=int, help="generate procedural apartment SEED in memory instead of loading a file")
    p.add_argument("--out", required=True, help="output PNG")
    p.add_argument("--up-axis", default="y", help="up axis of the file (y or z), default y")
    p.add_argument("--px-per-m", type=float, default=40.0)
    a = p.parse_args(argv)
    if (a.scene is None) == (a.seed is None):
        p.error("give either SCENE or --seed")
    if a.seed is not None:
        from rnr_viz.scene.procedural import generate_apartment

        mesh = generate_apartment(a.seed)
    else:
        from rnr_viz.scene.mesh_io import load_scene

        mesh = load_scene(a.scene, up_axis=a.up_axis)
    img = draw_floorplan(mesh, px_per_m=a.px_per_m)
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(out), cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
    print(f"wrote {out} ({img.shape[1]}x{img.shape[0]} px)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
