"""Tests of the viewer's colour maps."""

import numpy as np
import pytest

from rnr_viz.viewer.colormaps import apply_colormap, colorize_depth, colormap_lut


def test_lut_shapes_and_ends() -> None:
    for name in ("turbo", "viridis", "inferno", "magma", "plasma", "gray"):
        lut = colormap_lut(name)
        assert lut.shape == (256, 3) and lut.dtype == np.uint8
    viridis = colormap_lut("viridis")
    assert viridis[0, 2] > viridis[0, 1]  # dark purple-blue start (RGB order, not OpenCV's BGR)
    assert viridis[-1, 0] > 200 and viridis[-1, 1] > 200 and viridis[-1, 2] < 80  # yellow end


def test_depth_invalid_is_black_and_range_clips() -> None:
    depth = np.array([[0.0, 1.0, 10.0, 25.0]], np.float32)
    rgb = colorize_depth(depth, max_depth=10.0)
    assert rgb.shape == (1, 4, 3) and rgb.dtype == np.uint8
    assert (rgb[0, 0] == 0).all()
    np.testing.assert_array_equal(rgb[0, 2], rgb[0, 3])  # beyond max_depth clips to the last colour
    np.testing.assert_array_equal(rgb[0, 2], colormap_lut("turbo")[255])


def test_nan_and_mask_are_invalid() -> None:
    values = np.array([[np.nan, 0.5, 0.5]], np.float32)
    rgb = apply_colormap(values, 0.0, 1.0, "gray", invalid=np.array([[False, False, True]]), invalid_rgb=(1, 2, 3))
    np.testing.assert_array_equal(rgb[0, 0], [1, 2, 3])
    np.testing.assert_array_equal(rgb[0, 1], [128, 128, 128])
    np.testing.assert_array_equal(rgb[0, 2], [1, 2, 3])


def test_bad_input_raises() -> None:
    with pytest.raises(ValueError, match="unknown colour map"):
        colormap_lut("jet")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="vmax"):
        apply_colormap(np.zeros((2, 2)), 1.0, 1.0)
    with pytest.raises(ValueError, match="shape"):
        apply_colormap(np.zeros((2, 2, 2)), 0.0, 1.0)
