"""Occupancy from a rendered depth image of the box room: walls occupied, floor in between free."""

import numpy as np
import pytest

from rnr_viz.geometry.camera import Intrinsics
from rnr_viz.geometry.transforms import Pose2D
from rnr_viz.navigation.occupancy import FREE, OCCUPIED, UNSEEN, OccupancyConfig, OccupancyMap, inflate


@pytest.fixture(scope="module")
def box_view():
    from rnr_viz.scene.boxroom import make_box_room
    from rnr_viz.scene.renderer import Renderer

    mesh = make_box_room((4.0, 5.0), obstacle=None)
    K = Intrinsics.from_hfov(128, 128, 90.0)
    pose_world = Pose2D(2.0, 4.0, 0.0)  # looks along -Z towards the wall z = 0, 4 m away
    depth = Renderer(mesh, K).render(pose_world.camera_matrix(0.0)).depth
    return K, pose_world, depth


def test_wall_occupied_floor_free(box_view):
    K, pose_world, depth = box_view
    occ = OccupancyMap(OccupancyConfig(max_range=6.0))
    occ.update(depth, K, Pose2D.identity())  # map frame anchored at the camera pose
    st = occ.state()
    # the far wall z_world = 0 is 4 m ahead: map z_m = -4 (row 320 - 80), columns within +-1.5 m
    wall = occ.xz_to_cell(np.array([[x, -4.0] for x in np.linspace(-1.5, 1.5, 13)]))
    assert all((st[r - 1: r + 2, c - 1: c + 2] == OCCUPIED).any() for r, c in wall)
    # floor between the agent and the wall is free, including the 1.25 m the camera cannot see below it
    floor = occ.xz_to_cell(np.array([[0.0, -z] for z in np.arange(0.2, 3.7, 0.25)]))
    assert all(st[r, c] == FREE for r, c in floor)
    # behind the agent and beyond the wall: unseen
    r, c = occ.xz_to_cell(np.array([0.0, 1.0]))
    assert st[r, c] == UNSEEN
    r, c = occ.xz_to_cell(np.array([0.0, -4.6]))
    assert st[r, c] == UNSEEN


def test_side_walls_and_pose(box_view):
    K, pose_world, depth = box_view
    occ = OccupancyMap()
    occ.update(depth, K, Pose2D(0.0, 0.0, np.pi / 2))  # agent looks along map -X
    st = occ.state()
    r, c = occ.xz_to_cell(np.array([-2.0, 0.0]))
    assert st[r, c] == FREE
    r, c = occ.xz_to_cell(np.array([-4.0, 0.0]))
    assert (st[r - 1: r + 2, c - 1: c + 2] == OCCUPIED).any()


def test_blocked_and_inflate():
    occ = OccupancyMap()
    occ.mark_blocked(np.array([1.0, 1.0]), radius=0.05)
    r, c = occ.xz_to_cell(np.array([1.0, 1.0]))
    assert occ.state()[r, c] == OCCUPIED
    big = inflate(occ.occupied(), 0.15, 0.05)
    assert big[r + 4, c] and not big[r + 5, c]  # 1 cell disc + 3 cells of inflation


def test_bad_input():
    with pytest.raises(ValueError):
        OccupancyMap().update(np.zeros((10, 10)), Intrinsics.from_hfov(128, 128), Pose2D.identity())
