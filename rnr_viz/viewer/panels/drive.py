"""Drive panel: move the agent by hand (the simulator's MOVE_FORWARD / TURN_* actions) and read its step and pose.

The buttons drive the ``manual`` agent through the shared loop (the app switches to it when another agent runs).
The panel owns its handles; the app reads and writes them only through :class:`DrivePanel`'s methods.
"""

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import viser

from rnr_viz.scene.types import Action
from rnr_viz.viewer.records import StepRecord

HOTKEYS: dict[Action, str] = {Action.MOVE_FORWARD: "I", Action.TURN_LEFT: "J", Action.TURN_RIGHT: "L"}
"""Drive hotkeys (W/A/S/D and the arrows already move viser's camera)."""
RESET_HOTKEY = "R"
"""Reset hotkey (with Shift, so it is not hit by accident)."""


@dataclass
class DrivePanel:
    """Handles of the drive panel, with typed accessors."""

    forward: viser.GuiButtonHandle
    turn_left: viser.GuiButtonHandle
    turn_right: viser.GuiButtonHandle
    stop: viser.GuiButtonHandle
    step_number: viser.GuiNumberHandle
    collided: viser.GuiCheckboxHandle
    pose_text: viser.GuiTextHandle

    @property
    def step(self) -> int:
        """The step count the page shows."""
        return int(self.step_number.value)

    @property
    def buttons(self) -> dict[Action, viser.GuiButtonHandle]:
        """The action buttons by action."""
        return {Action.MOVE_FORWARD: self.forward, Action.TURN_LEFT: self.turn_left,
                Action.TURN_RIGHT: self.turn_right, Action.STOP: self.stop}

    def show(self, rec: StepRecord) -> None:
        """Show a record's step, collision flag and ground-truth pose (call inside ``server.atomic()``)."""
        self.step_number.value = rec.step
        self.collided.value = bool(rec.collided)
        p = rec.gt_pose
        self.pose_text.value = f"x {p.x:.2f}, z {p.z:.2f} m, yaw {np.degrees(p.yaw):+.0f}°"


def build_drive_panel(
    server: viser.ViserServer, on_action: Callable[[Action], None], on_reset: Callable[[], None]
) -> DrivePanel:
    """Add the drive controls to the current GUI container.

    Args:
        server: the viser server.
        on_action: called with the action of a pressed button or hotkey (in viser's callback thread).
        on_reset: called by the Shift+R hotkey (restart the episode).
    """
    gui = server.gui
    gui.add_markdown(f"Keys: **{HOTKEYS[Action.MOVE_FORWARD]}** forward, **{HOTKEYS[Action.TURN_LEFT]}** / "
                     f"**{HOTKEYS[Action.TURN_RIGHT]}** turn, **Shift+{RESET_HOTKEY}** restart")
    forward = gui.add_button("Forward", icon=viser.Icon.ARROW_UP, hint="MOVE_FORWARD 0.25 m")
    turn_left = gui.add_button("Turn left", icon=viser.Icon.ROTATE_2, hint="TURN_LEFT 10 deg")
    turn_right = gui.add_button("Turn right", icon=viser.Icon.ROTATE_CLOCKWISE_2, hint="TURN_RIGHT 10 deg")
    stop = gui.add_button("Stop here", icon=viser.Icon.PLAYER_STOP, color="gray", hint="STOP: end the episode")
    step_number = gui.add_number("Step", 0, disabled=True)
    collided = gui.add_checkbox("Collided", False, disabled=True, hint="The last step hit an obstacle")
    pose_text = gui.add_text("Pose", "", disabled=True, hint="Ground-truth pose in the world frame (+Y up)")
    panel = DrivePanel(forward, turn_left, turn_right, stop, step_number, collided, pose_text)
    for action, button in panel.buttons.items():
        button.on_click(lambda _, a=action: on_action(a))
    for action, key in HOTKEYS.items():
        label = action.name.replace("_", " ").capitalize()
        command = gui.add_command(label, description="Drive the agent", hotkey=key)  # type: ignore[arg-type]
        command.on_trigger(lambda _, a=action: on_action(a))
    command = gui.add_command("Restart episode", hotkey=RESET_HOTKEY, modifier="shift")
    command.on_trigger(lambda _: on_reset())
    return panel
