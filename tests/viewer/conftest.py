"""Viewer test fixtures: a randomly initialised RNR-Map (tests never need trained weights) and a box-room app."""

from collections.abc import Iterator

import pytest
import torch

from rnr_viz.model import RNRMap
from rnr_viz.scene.types import SceneMesh
from rnr_viz.viewer.app import AppConfig, build_app
from rnr_viz.viewer.controller import RnrVizApp
from rnr_viz.viewer.localization import random_query_localizer

from viewertools import FREE_START, record_notifications


@pytest.fixture(scope="session")
def rnr_model() -> RNRMap:
    torch.set_num_threads(1)
    torch.manual_seed(0)
    return RNRMap().eval()


@pytest.fixture()
def app(box_room: SceneMesh, rnr_model: RNRMap, tmp_path) -> Iterator[RnrVizApp]:
    a = build_app(AppConfig(port=0, seed=0, agent="manual", episodes=tmp_path / "none.json.gz"),
                  scene=box_room, model=rnr_model,
                  localizer=random_query_localizer(rnr_model))
    record_notifications(a)
    a.reset(FREE_START)
    yield a
    a.stop()
