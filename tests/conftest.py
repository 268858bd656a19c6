"""Shared pytest fixtures."""

import pytest

from rnr_viz.scene.boxroom import make_box_room
from rnr_viz.scene.types import SceneMesh


@pytest.fixture(scope="session")
def box_room() -> SceneMesh:
    """The default box room (do not mutate it: it is shared by the whole session)."""
    return make_box_room()
