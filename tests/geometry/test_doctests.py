"""The ``>>>`` examples in the geometry modules run and hold."""

import doctest

import pytest

import rnr_viz.geometry.camera
import rnr_viz.geometry.grid
import rnr_viz.geometry.transforms


@pytest.mark.parametrize("module", [rnr_viz.geometry.camera, rnr_viz.geometry.grid, rnr_viz.geometry.transforms])
def test_doctests(module) -> None:
    result = doctest.testmod(module)
    assert result.attempted > 0 and result.failed == 0
