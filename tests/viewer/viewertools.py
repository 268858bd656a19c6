"""Helpers shared by the viewer tests (a plain module: test files import it by this unique name, never from
``conftest``, whose module name collides with ``tests/browser/conftest.py`` when both folders are collected)."""

import viser

from rnr_viz.geometry.transforms import Pose2D
from rnr_viz.viewer.controller import RnrVizApp

FREE_START = Pose2D(2.8, 4.0, 0.0)
"""A box-room pose with > 2 m of free floor ahead (looking -Z, the obstacle lies at x < 1.6)."""


def record_notifications(a: RnrVizApp) -> RnrVizApp:
    """Keep every notification the app sends in ``a.notifications`` as (title, body, color), still sending it."""
    a.notifications = []  # type: ignore[attr-defined]
    original = a.notify

    def record(client, title, body, color="red"):
        a.notifications.append((title, body, color))  # type: ignore[attr-defined]
        original(client, title, body, color)

    a.notify = record  # type: ignore[method-assign]
    return a


def click(handle: viser.GuiButtonHandle) -> None:
    """Run a button's registered callbacks as a browser click would (viser has no public 'click' helper)."""
    callbacks = list(handle._impl.update_cb)
    assert callbacks, f"button {handle.label!r} has no callback"
    for cb in callbacks:
        cb(viser.GuiEvent(client=None, client_id=None, target=handle))
