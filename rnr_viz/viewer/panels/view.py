"""View panel: what the 3-D view shows (ceiling, paths, floor layers, plan, novel views) and a re-centre button."""

from collections.abc import Callable
from dataclasses import dataclass, fields

import viser

from rnr_viz.viewer.state import AppState, ViewSettings

LABELS: dict[str, tuple[str, str]] = {
    "show_ceiling": ("Show ceiling", "Ceiling faces are hidden so the rooms are visible from above"),
    "show_gt_path": ("Ground-truth path", "Green"),
    "show_odom_path": ("Odometry path", "Orange: dead-reckoned from the (noisy) odometry"),
    "show_est_path": ("Estimated path", "Blue: the agent's tracked pose (agents with a tracker)"),
    "show_latent_layer": ("Latent PCA on floor", "The RNR-Map's PCA colours laid on the floor (map frame)"),
    "show_heatmap_layer": ("Heatmap on floor", "The last localization heatmap laid on the floor"),
    "show_plan": ("Graph and path", "The agent's Voronoi graph, chosen node and path (agents that plan)"),
    "novel_views": ("Novel views", "Render the RNR-Map and the ground truth from your camera (CPU heavy)"),
}
"""Checkbox label and hint per boolean ViewSettings field."""


@dataclass
class ViewPanel:
    """Handles of the view panel."""

    boxes: dict[str, viser.GuiCheckboxHandle]
    recenter: viser.GuiButtonHandle

    @property
    def show_ceiling(self) -> viser.GuiCheckboxHandle:
        return self.boxes["show_ceiling"]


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
    boxes = {}
    for f in fields(ViewSettings):
        if f.name in LABELS:
            label, hint = LABELS[f.name]
            boxes[f.name] = server.gui.add_checkbox(label, bool(getattr(settings, f.name)), hint=hint,
                                                    disabled=f.name == "show_ceiling" and not has_ceiling)
    recenter = server.gui.add_button("View from above", icon=viser.Icon.CAMERA, color="gray")
    panel = ViewPanel(boxes, recenter)

    def changed(_: viser.GuiEvent) -> None:
        with state.lock:
            state.update_settings(**{name: bool(box.value) for name, box in boxes.items()})
        on_change()

    for box in boxes.values():
        box.on_update(changed)
    recenter.on_click(lambda event: on_recenter(event.client))
    return panel
