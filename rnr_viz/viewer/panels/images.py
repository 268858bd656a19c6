"""Image panels (docked beside the 3-D view): observation vs. the RNR-Map's rendering, goal, map PCA, heatmap, plan.

All images are PNG (lossless: heatmaps and PCA colours must not blur). The panel exposes typed setters; nothing else
touches its handles.
"""

from dataclasses import dataclass

import numpy as np
import viser

from rnr_viz.viewer.panel_images import PANEL_SIZE, upscale

PLAN_LABEL = "Occupancy map (agent's: free light, occupied red, unseen grey), graph, node scores, chosen node, path"
"""Label of the plan panel (without an agent occupancy map it shows the navigable area)."""
PCA_LABEL = "Latent map (PCA of observed cells)"
HEATMAP_LABEL = "Localization heatmap (argmax circled)"
PANEL_WIDTH = 330
"""Width of the docked image panel, CSS pixels."""


def side_by_side(a: np.ndarray, b: np.ndarray, gap: int = 4) -> np.ndarray:
    """Two RGB images next to each other (``b`` resized to ``a``'s height by nearest neighbour), with a gap."""
    if b.shape[0] != a.shape[0]:
        k = a.shape[0] / b.shape[0]
        rows = np.minimum((np.arange(a.shape[0]) / k).astype(int), b.shape[0] - 1)
        cols = np.minimum((np.arange(round(b.shape[1] * k)) / k).astype(int), b.shape[1] - 1)
        b = b[rows][:, cols]
    spacer = np.full((a.shape[0], gap, 3), 30, np.uint8)
    return np.concatenate([a, spacer, b], 1)


def blank(h: int = 128, w: int = 128, level: int = 40) -> np.ndarray:
    return np.full((h, w, 3), level, np.uint8)


@dataclass
class ImagesPanel:
    """Handles of the docked image panel."""

    panel: viser.PanelHandle
    rgb_pair: viser.GuiImageHandle
    """Observation | RNR-Map rendering at the agent's (mapping) pose."""
    depth_pair: viser.GuiImageHandle
    goal: viser.GuiImageHandle
    """Goal image | last query image."""
    pca: viser.GuiImageHandle
    heatmap: viser.GuiImageHandle
    plan: viser.GuiImageHandle
    query: viser.GuiImageHandle
    query_heatmap: viser.GuiImageHandle
    agent_tab: viser.GuiTabHandle
    """The Agent tab (the app adds the live numbers and the plot under the images)."""

    def show_goal(self, goal_rgb: np.ndarray, query_rgb: np.ndarray | None) -> None:
        q = query_rgb if query_rgb is not None else blank(*goal_rgb.shape[:2])
        self.goal.image = upscale(side_by_side(goal_rgb, q), PANEL_SIZE)

    def show_observation(self, rgb: np.ndarray, depth_rgb: np.ndarray, render_rgb: np.ndarray | None,
                         render_depth_rgb: np.ndarray | None) -> None:
        r = render_rgb if render_rgb is not None else blank(*rgb.shape[:2])
        d = render_depth_rgb if render_depth_rgb is not None else blank(*rgb.shape[:2])
        self.rgb_pair.image = upscale(side_by_side(rgb, r), PANEL_SIZE)
        self.depth_pair.image = upscale(side_by_side(depth_rgb, d), PANEL_SIZE)

    def show_render(self, rgb: np.ndarray, render_rgb: np.ndarray, depth_rgb: np.ndarray,
                    render_depth_rgb: np.ndarray) -> None:
        """Update only the rendering halves (from the render worker)."""
        self.show_observation(rgb, depth_rgb, render_rgb, render_depth_rgb)


def build_images_panel(server: viser.ViserServer) -> ImagesPanel:
    """Add the docked tabbed image panel (left of the 3-D view)."""
    gui = server.gui
    panel = gui.add_panel()
    with panel.add_tab("Agent", viser.Icon.CAMERA) as agent_tab:
        rgb_pair = gui.add_image(blank(128, 260), label="RGB: observation | RNR-Map render", format="png")
        depth_pair = gui.add_image(blank(128, 260), label="Depth: observation | RNR-Map render", format="png")
        goal = gui.add_image(blank(128, 260), label="Goal image | query image", format="png")
    with panel.add_tab("Map", viser.Icon.MAP_2):
        pca = gui.add_image(upscale(blank(), PANEL_SIZE), label=PCA_LABEL, format="png")
        heatmap = gui.add_image(upscale(blank(), PANEL_SIZE), label=HEATMAP_LABEL, format="png")
        plan = gui.add_image(blank(256, 256), label=PLAN_LABEL, format="png")
    with panel.add_tab("Query", viser.Icon.PHOTO):
        query = gui.add_image(upscale(blank(), 160), label="Query image", format="png")
        query_heatmap = gui.add_image(upscale(blank(), PANEL_SIZE), label="Query heatmap on the map", format="png")
    panel.dock_left()
    panel.set_width(PANEL_WIDTH)
    return ImagesPanel(panel, rgb_pair, depth_pair, goal, pca, heatmap, plan, query, query_heatmap, agent_tab)
