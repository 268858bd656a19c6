"""Tests of the floor-plan drawing."""

import numpy as np

from rnr_viz.scene.boxroom import make_box_room
from rnr_viz.scene.floorplan import draw_floorplan, main
from rnr_viz.scene.procedural import generate_apartment


def test_floorplan_box_room_without_metadata():
    img = draw_floorplan(make_box_room(), px_per_m=20)
    assert img.dtype == np.uint8 and img.ndim == 3 and img.shape[2] == 3
    assert img.shape[0] >= 5 * 20 and img.shape[1] >= 4 * 20
    assert len(np.unique(img.reshape(-1, 3), axis=0)) > 3


def test_floorplan_apartment_and_cli(tmp_path):
    mesh = generate_apartment(23)
    img = draw_floorplan(mesh, px_per_m=30)
    door = np.all(img == np.array([230, 60, 40], np.uint8), -1)
    assert door.sum() > 50  # doors are drawn
    out = tmp_path / "plan.png"
    assert main(["--seed", "23", "--out", str(out), "--px-per-m", "20"]) == 0
    assert out.stat().st_size > 1000
