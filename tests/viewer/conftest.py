"""Viewer test fixtures: a randomly initialised RNR-Map (tests never need trained weights) and a box-room app."""

from collections.abc import Iterator

import pytest
import torch
import viser

from rnr_viz.geometry.transforms import Pose2D
from rnr_viz.model import RNRMap
from rnr_viz.scene.types import SceneMesh
from rnr_viz.viewer.app import AppConfig, build_app
from rnr_viz.viewer.controller import RnrVizApp
from rnr_viz.viewer.localization import random_query_localizer

FREE_START = Pose2D(2.8, 4.0, 0.0)
"""A box-room pose with > 2 m of free floor ahead (looking -Z, the obstacle lies at x < 1.6)."""


@pytest.fixture(scope="session")
def rnr_model() -> RNRMap:
    torch.set_num_threads(1)
    torch.manual_seed(0)
    return RNRMap().eval()


def record_notifications(a: RnrVizApp) -> RnrVizApp:
    """Keep every notification the app sends in ``a.notifications`` as (title, body, color), still sending it."""
    a.notifications = []  # type: ignore[attr-defined]
    original = a.notify

    def record(client, title, body, color="red"):
        a.notifications.append((title, body, color))  # type: ignore[attr-defined]
        original(client, title, body, color)

    a.notify = record  # type: ignore[method-assign]
    return a


@pytest.fixture()
def app(box_room: SceneMesh, rnr_model: RNRMap, tmp_path) -> Iterator[RnrVizApp]:
    a = build_app(AppConfig(port=0, seed=0, agent="manual", episodes=tmp_path / "none.json.gz"),
                  scene=box_room, model=rnr_model,
                  localizer=random_query_localizer(rnr_model))
    record_notifications(a)
    a.reset(FREE_START)
    yield a
    a.stop()


def click(handle: viser.GuiButtonHandle) -> None:
    """Run a button's registered callbacks as a browser click would (viser has no public 'click' helper)."""
    callbacks = list(handle._impl.update_cb)
    assert callbacks, f"button {handle.label!r} has no callback"
    for cb in callbacks:
        cb(viser.GuiEvent(client=None, client_id=None, target=handle))
