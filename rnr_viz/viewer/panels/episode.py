"""Episode panel: agent, scene and episode pickers; play / pause / step / restart; speed; noise and ablation switches.

Every control calls one method of the injected :class:`EpisodeActions` (the app), which changes ``AppState`` under
its lock and redraws; the panel only reflects state back through :meth:`EpisodePanel.show_agent`.
"""

from dataclasses import dataclass
from typing import Protocol

import viser

from rnr_viz.tasks.episodes import SPLITS
from rnr_viz.viewer.agents import ABLATIONS

RANDOM_SPLIT = "random"
SPLIT_OPTIONS: tuple[str, ...] = (*SPLITS, RANDOM_SPLIT)
"""The six NRNS splits plus random episodes in the current scene."""
MAX_SPEED_SPS = 30.0


class EpisodeActions(Protocol):
    """What the episode panel asks the app to do."""

    def select_agent(self, name: str) -> None: ...
    def select_scene(self, key: str) -> None: ...
    def select_episode(self, split: str, index: int) -> None: ...
    def play(self) -> None: ...
    def pause(self) -> None: ...
    def step_once(self) -> None: ...
    def restart(self) -> None: ...
    def set_speed(self, steps_per_s: float) -> None: ...
    def set_noise(self, actuation: bool, odometry: bool) -> None: ...
    def set_ablation(self, name: str, on: bool) -> None: ...


@dataclass
class EpisodePanel:
    """Handles of the episode panel."""

    agent: viser.GuiDropdownHandle
    scene: viser.GuiDropdownHandle
    split: viser.GuiDropdownHandle
    index: viser.GuiNumberHandle
    play: viser.GuiButtonHandle
    pause: viser.GuiButtonHandle
    step: viser.GuiButtonHandle
    restart: viser.GuiButtonHandle
    speed: viser.GuiSliderHandle
    actuation_noise: viser.GuiCheckboxHandle
    odometry_noise: viser.GuiCheckboxHandle
    ablations: dict[str, viser.GuiCheckboxHandle]
    status: viser.GuiMarkdownHandle
    updating: bool = False
    """True while the app moves the controls (their callbacks then do nothing)."""

    def show_selection(self, agent: str, split: str, index: int) -> None:
        """Reflect the running agent and episode without firing the callbacks."""
        self.updating = True
        try:
            if self.agent.value != agent:
                self.agent.value = agent
            if self.split.value != split:
                self.split.value = split
            if int(self.index.value) != index:
                self.index.value = index
        finally:
            self.updating = False

    def show_agent(self, supported: dict[str, bool], playing: bool, manual: bool, n_split: int) -> None:
        """Reflect the agent's ablation support, the play state and the split size."""
        for name, box in self.ablations.items():
            box.disabled = name not in supported
            if name in supported:
                box.value = supported[name]
        self.play.disabled = playing or manual
        self.pause.disabled = not playing
        self.index.max = max(0, n_split - 1) if n_split else 10_000


def build_episode_panel(
    server: viser.ViserServer, actions: EpisodeActions, agents: list[str], agent: str, scenes: list[str], scene: str,
    split: str, noise: tuple[bool, bool], speed: float,
) -> EpisodePanel:
    """Add the episode controls to the current GUI container (arguments are the initial values)."""
    gui = server.gui
    agent_dd = gui.add_dropdown("Agent", agents, initial_value=agent,
                                hint="manual: drive with the buttons; oracle / random / rnr: press Play or Step")
    scene_dd = gui.add_dropdown("Scene", scenes, initial_value=scene, hint="Shipped, generated test/val or --scene mesh")
    split_dd = gui.add_dropdown("Split", SPLIT_OPTIONS, initial_value=split, hint="NRNS split of the test episodes")
    index = gui.add_number("Episode", 0, min=0, step=1, hint="Index within the split (random: seed offset)")
    play = gui.add_button("Play", icon=viser.Icon.PLAYER_PLAY)
    pause = gui.add_button("Pause", icon=viser.Icon.PLAYER_PAUSE, color="gray", disabled=True)
    step = gui.add_button("Step", icon=viser.Icon.PLAYER_TRACK_NEXT, color="gray", hint="One action of the agent")
    restart = gui.add_button("Restart", icon=viser.Icon.REFRESH, color="gray", hint="Restart this episode")
    speed_sl = gui.add_slider("Speed (steps/s)", 1.0, MAX_SPEED_SPS, 1.0, speed)
    act_cb = gui.add_checkbox("Actuation noise", noise[0], hint="ANS motion noise on the body")
    odo_cb = gui.add_checkbox("Odometry noise", noise[1], hint="ANS noise on the reported odometry")
    abl = {name: gui.add_checkbox(label.split(" (")[0], True, disabled=True,
                                  hint=f"{label}; disabled: the current agent has no such switch")
           for name, label in ABLATIONS.items()}
    status = gui.add_markdown("")
    panel = EpisodePanel(agent_dd, scene_dd, split_dd, index, play, pause, step, restart, speed_sl, act_cb, odo_cb,
                         abl, status)
    def guarded(fn):
        return lambda _: None if panel.updating else fn()

    agent_dd.on_update(guarded(lambda: actions.select_agent(str(agent_dd.value))))
    scene_dd.on_update(guarded(lambda: actions.select_scene(str(scene_dd.value))))
    split_dd.on_update(guarded(lambda: actions.select_episode(str(split_dd.value), 0)))
    index.on_update(guarded(lambda: actions.select_episode(str(split_dd.value), int(index.value))))
    play.on_click(lambda _: actions.play())
    pause.on_click(lambda _: actions.pause())
    step.on_click(lambda _: actions.step_once())
    restart.on_click(lambda _: actions.restart())
    speed_sl.on_update(lambda _: actions.set_speed(float(speed_sl.value)))
    act_cb.on_update(lambda _: actions.set_noise(bool(act_cb.value), bool(odo_cb.value)))
    odo_cb.on_update(lambda _: actions.set_noise(bool(act_cb.value), bool(odo_cb.value)))
    for name, box in abl.items():
        box.on_update(lambda _, n=name, b=box: actions.set_ablation(n, bool(b.value)))
    return panel
