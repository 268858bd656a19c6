"""Query panel: upload a query image (RGB, RGB-D PNG, or RGB + 16-bit depth PNG), or capture one by clicking the
floor; localize it on the current map and make it the navigation goal."""

from dataclasses import dataclass
from typing import Protocol

import viser


class QueryActions(Protocol):
    def upload_query(self, name: str, content: bytes, client: viser.ClientHandle | None) -> None: ...
    def localize_query(self, client: viser.ClientHandle | None) -> None: ...
    def query_as_goal(self, client: viser.ClientHandle | None) -> None: ...


@dataclass
class QueryPanel:
    """Handles of the query panel."""

    upload: viser.GuiUploadButtonHandle
    click_capture: viser.GuiCheckboxHandle
    localize: viser.GuiButtonHandle
    as_goal: viser.GuiButtonHandle
    status: viser.GuiMarkdownHandle

    @property
    def capture_on_click(self) -> bool:
        return bool(self.click_capture.value)


def build_query_panel(server: viser.ViserServer, actions: QueryActions, localizer_note: str) -> QueryPanel:
    """Add the query controls to the current GUI container; ``localizer_note`` says whether F_loc is loaded."""
    gui = server.gui
    gui.add_markdown("PNG/JPEG. RGB-D: 4-channel PNG (depth = A/255·10 m) or an RGB image followed by a 16-bit "
                     "PNG named `*depth*` in mm.")
    upload = gui.add_upload_button("Upload query", icon=viser.Icon.UPLOAD, mime_type="image/*",
                                   hint="PNG or JPEG; resized to 128x128")
    click_capture = gui.add_checkbox("Click floor to capture", False,
                                     hint="Click the floor in the 3-D view: a query view is rendered there, facing "
                                          "the way your camera looks")
    localize = gui.add_button("Localize on map", icon=viser.Icon.TARGET, color="gray")
    as_goal = gui.add_button("Use as goal", icon=viser.Icon.FLAG, color="gray",
                             hint="Start an episode from here with this query as the goal image")
    status = gui.add_markdown(localizer_note)
    upload.on_upload(lambda e: actions.upload_query(upload.value.name, upload.value.content, e.client))
    localize.on_click(lambda e: actions.localize_query(e.client))
    as_goal.on_click(lambda e: actions.query_as_goal(e.client))
    return QueryPanel(upload, click_capture, localize, as_goal, status)
