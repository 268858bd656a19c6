"""The object-change benchmark's changed queries: objects stand in front of the camera and are composited by depth."""

import numpy as np

from rnr_viz.benchmarks.object_change import LEVELS, composite, random_objects
from rnr_viz.geometry.transforms import Pose2D


def _frame(depth_m: float, hw: int = 64) -> tuple[np.ndarray, np.ndarray]:
    rgb = np.full((hw, hw, 3), 7, dtype=np.uint8)
    return rgb, np.full((hw, hw), depth_m, dtype=np.float32)


def test_objects_in_front_replace_exactly_the_pixels_they_cover():
    pose = Pose2D(1.0, -2.0, 0.7)
    rng = np.random.default_rng(3)
    rgb, depth = _frame(10.0)  # a far wall: every object (0.5-3 m ahead) is in front of it
    for level in range(len(LEVELS)):
        objects = random_objects(rng, pose, level)
        out_rgb, out_d, f = composite(rgb, depth, objects, pose)
        changed = out_d < depth
        assert 0.0 < f <= 1.0 and f == changed.mean()
        assert np.all(out_d[changed] > 0) and np.all(out_d[changed] < 4.5)
        assert np.array_equal(out_rgb[~changed], rgb[~changed]) and np.array_equal(out_d[~changed], depth[~changed])


def test_objects_behind_the_seen_surface_change_nothing():
    pose = Pose2D(0.0, 0.0, 0.0)
    rgb, depth = _frame(0.2)  # a surface 0.2 m ahead hides everything placed 0.5 m or further
    objects = random_objects(np.random.default_rng(0), pose, 3)
    out_rgb, out_d, f = composite(rgb, depth, objects, pose)
    assert f == 0.0 and np.array_equal(out_rgb, rgb) and np.array_equal(out_d, depth)
