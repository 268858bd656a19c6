"""Timeline panel: step through the recorded steps of the episode, follow the live step, export and load recordings."""

from dataclasses import dataclass
from typing import Protocol

import viser


class TimelineActions(Protocol):
    def show_step(self, index: int | None) -> None: ...
    def export_recording(self, client: viser.ClientHandle | None) -> None: ...
    def load_recording(self, name: str, content: bytes, client: viser.ClientHandle | None) -> None: ...


@dataclass
class TimelinePanel:
    """Handles of the timeline panel."""

    slider: viser.GuiSliderHandle
    follow: viser.GuiCheckboxHandle
    export: viser.GuiButtonHandle
    load: viser.GuiUploadButtonHandle
    updating: bool = False
    """True while the app moves the controls (their callbacks then do nothing)."""

    def show_length(self, n_records: int, index: int | None) -> None:
        """Resize the slider to the recording; move it to ``index`` (None: the last record)."""
        last = max(0, n_records - 1)
        self.slider.max = max(1, last)
        target = last if index is None else index
        self.updating = True
        try:
            if int(self.slider.value) != target:
                self.slider.value = target
            if bool(self.follow.value) != (index is None):
                self.follow.value = index is None
        finally:
            self.updating = False


def build_timeline_panel(server: viser.ViserServer, actions: TimelineActions) -> TimelinePanel:
    """Add the timeline controls to the current GUI container."""
    gui = server.gui
    slider = gui.add_slider("Timeline step", 0, 1, 1, 0, hint="Drag back to inspect an earlier step")
    follow = gui.add_checkbox("Follow live", True, hint="Show the latest step as the agent moves")
    export = gui.add_button("Export episode", icon=viser.Icon.DOWNLOAD, color="gray",
                            hint="Download the recording (.npz: config, steps, map snapshots)")
    load = gui.add_upload_button("Load episode", icon=viser.Icon.UPLOAD, color="gray", mime_type="*/*",
                                 hint="Replay a recording exported earlier")
    panel = TimelinePanel(slider, follow, export, load)

    def slid(_: viser.GuiEvent) -> None:
        if not panel.updating:
            actions.show_step(int(slider.value))

    def followed(_: viser.GuiEvent) -> None:
        if not panel.updating:
            actions.show_step(None if follow.value else int(slider.value))

    slider.on_update(slid)
    follow.on_update(followed)
    export.on_click(lambda e: actions.export_recording(e.client))
    load.on_upload(lambda e: actions.load_recording(load.value.name, load.value.content, e.client))
    return panel
