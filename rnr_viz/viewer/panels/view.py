"""View panel: what the 3-D view shows (ceiling, ground-truth path) and a button that re-centres the camera."""

from collections.abc import Callable
from dataclasses import dataclass

import viser

from rnr_viz.viewer.state import AppState


@dataclass
class ViewPanel:
    """Handles of the view panel."""

    show_ceiling: viser.GuiCheckboxHandle
    show_gt_path: viser.GuiCheckboxHandle
    recenter: viser.GuiButtonHandle


def build_view_panel(
    server: viser.ViserServer,
    state: AppState,
    on_change: Callable[[], None],
    on_recenter: Callable[[viser.ClientHandle | None], None],
    has_ceiling: bool,
) -> ViewPanel:
    """Add the view controls to the current GUI container.

    Args:
        server: the viser server.
        state: the app state; the checkboxes write its ``settings`` under ``state.lock``.
        on_change: called after a setting changed (redraws).
        on_recenter: called with the clicking client to put its camera above the agent.
        has_ceiling: whether the scene has ceiling faces (the checkbox is disabled otherwise).
    """
    with state.lock:
        settings = state.settings
    show_ceiling = server.gui.add_checkbox("Show ceiling", settings.show_ceiling, disabled=not has_ceiling,
                                           hint="Ceiling faces are hidden so the rooms are visible from above")
    show_gt_path = server.gui.add_checkbox("Ground-truth path", settings.show_gt_path)
    recenter = server.gui.add_button("View from above", icon=viser.Icon.CAMERA, color="gray")
    panel = ViewPanel(show_ceiling, show_gt_path, recenter)

    def changed(_: viser.GuiEvent) -> None:
        with state.lock:
            state.update_settings(show_ceiling=bool(show_ceiling.value), show_gt_path=bool(show_gt_path.value))
        on_change()

    show_ceiling.on_update(changed)
    show_gt_path.on_update(changed)
    recenter.on_click(lambda event: on_recenter(event.client))
    return panel
