"""Drive panel: move the agent by hand and watch its RGB-D observation (the simulator's MOVE_FORWARD / TURN_* actions).

The panel owns its GUI handles; the app reads and writes them only through :class:`DrivePanel`'s methods. Buttons and
hotkeys call the injected ``on_action`` / ``on_reset`` callbacks, which step the simulator under ``state.lock``.
"""

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import viser
from jaxtyping import UInt8

from rnr_viz.scene.types import Action, Observation
from rnr_viz.viewer.colormaps import colorize_depth
from rnr_viz.viewer.state import AppState

HOTKEYS: dict[Action, str] = {Action.MOVE_FORWARD: "I", Action.TURN_LEFT: "J", Action.TURN_RIGHT: "L"}
"""Drive hotkeys (W/A/S/D and the arrows already move viser's camera)."""
RESET_HOTKEY = "R"
"""Reset hotkey (with Shift, so it is not hit by accident)."""
DISPLAY_SIZE = 256
"""Observations are shown at least this many pixels wide (nearest-neighbour upscaling by an integer factor)."""
OBS_PANEL_WIDTH = 290
"""Width of the observation side panel, CSS pixels."""


def _upscale(image: UInt8[np.ndarray, "H W 3"]) -> UInt8[np.ndarray, "h w 3"]:
    """Nearest-neighbour upscale by the smallest integer factor reaching DISPLAY_SIZE (crisp pixels in the page)."""
    k = max(1, -(-DISPLAY_SIZE // image.shape[1]))
    return np.repeat(np.repeat(image, k, axis=0), k, axis=1) if k > 1 else image


@dataclass
class DrivePanel:
    """Handles of the drive panel, with typed accessors."""

    forward: viser.GuiButtonHandle
    turn_left: viser.GuiButtonHandle
    turn_right: viser.GuiButtonHandle
    reset: viser.GuiButtonHandle
    step_number: viser.GuiNumberHandle
    collided: viser.GuiCheckboxHandle
    pose_text: viser.GuiTextHandle
    rgb: viser.GuiImageHandle
    depth: viser.GuiImageHandle
    observation: viser.PanelHandle
    """The side panel holding the two images."""

    @property
    def step(self) -> int:
        """The step count the page shows."""
        return int(self.step_number.value)

    @property
    def buttons(self) -> dict[Action, viser.GuiButtonHandle]:
        """The action buttons by action."""
        return {Action.MOVE_FORWARD: self.forward, Action.TURN_LEFT: self.turn_left, Action.TURN_RIGHT: self.turn_right}

    def show(self, obs: Observation, step: int, depth_max_m: float) -> None:
        """Show an observation and the step count (call inside ``server.atomic()``)."""
        self.rgb.image = _upscale(obs.rgb)
        self.depth.image = _upscale(colorize_depth(obs.depth, depth_max_m))
        self.step_number.value = step
        self.collided.value = bool(obs.collided)
        p = obs.gt_pose
        self.pose_text.value = f"x {p.x:.2f}, z {p.z:.2f} m, yaw {np.degrees(p.yaw):+.0f}°"


def _add_hotkeys(server: viser.ViserServer, on_action: Callable[[Action], None], on_reset: Callable[[], None]) -> None:
    """Register the drive commands (command palette + hotkeys)."""
    for action, key in HOTKEYS.items():
        label = action.name.replace("_", " ").capitalize()
        command = server.gui.add_command(label, description="Drive the agent", hotkey=key)  # type: ignore[arg-type]
        command.on_trigger(lambda _, a=action: on_action(a))
    command = server.gui.add_command("Reset agent", hotkey=RESET_HOTKEY, modifier="shift")
    command.on_trigger(lambda _: on_reset())


def build_drive_panel(
    server: viser.ViserServer,
    state: AppState,
    on_action: Callable[[Action], None],
    on_reset: Callable[[], None],
) -> DrivePanel:
    """Add the drive controls and observation images to the current GUI container.

    Args:
        server: the viser server.
        state: the app state (read for the initial observation).
        on_action: called with the action of a pressed button (in viser's callback thread).
        on_reset: called when "Reset" is pressed.
    """
    gui = server.gui
    gui.add_markdown(f"Keys: **{HOTKEYS[Action.MOVE_FORWARD]}** forward, **{HOTKEYS[Action.TURN_LEFT]}** / "
                     f"**{HOTKEYS[Action.TURN_RIGHT]}** turn, **Shift+{RESET_HOTKEY}** reset")
    forward = gui.add_button("Forward", icon=viser.Icon.ARROW_UP, hint="MOVE_FORWARD 0.25 m")
    turn_left = gui.add_button("Turn left", icon=viser.Icon.ROTATE_2, hint="TURN_LEFT 10 deg")
    turn_right = gui.add_button("Turn right", icon=viser.Icon.ROTATE_CLOCKWISE_2, hint="TURN_RIGHT 10 deg")
    reset = gui.add_button("Reset", icon=viser.Icon.REFRESH, color="gray", hint="Back to the start pose")
    step_number = gui.add_number("Step", 0, disabled=True)
    collided = gui.add_checkbox("Collided", False, disabled=True, hint="The last step hit an obstacle")
    pose_text = gui.add_text("Pose", "", disabled=True, hint="Ground-truth pose in the world frame (+Y up)")
    with state.lock:
        obs, step, depth_max = state.obs, state.step, state.settings.depth_max_m
    observation = gui.add_panel()
    with observation.add_tab("Observation", viser.Icon.CAMERA):
        rgb = gui.add_image(_upscale(obs.rgb), label="RGB", format="png")
        depth = gui.add_image(_upscale(colorize_depth(obs.depth, depth_max)), label=f"Depth (0-{depth_max:g} m)",
                              format="png")
    observation.dock_left()
    observation.set_width(OBS_PANEL_WIDTH)
    panel = DrivePanel(forward, turn_left, turn_right, reset, step_number, collided, pose_text, rgb, depth,
                       observation)
    for action, button in panel.buttons.items():
        button.on_click(lambda _, a=action: on_action(a))
    reset.on_click(lambda _: on_reset())
    _add_hotkeys(server, on_action, on_reset)
    panel.show(obs, step, depth_max)
    return panel
