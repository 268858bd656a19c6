"""Data flows one way (scene -> observation -> map -> localization -> navigation -> UI): only the viewer imports viser,
and no library layer imports the viewer."""

import subprocess
import sys

import pytest

LAYERS = ["rnr_viz.geometry", "rnr_viz.scene", "rnr_viz.model", "rnr_viz.navigation", "rnr_viz.tasks",
          "rnr_viz.training", "rnr_viz.eval", "rnr_viz.bench"]
MODULES = {
    "rnr_viz.scene": ["simulator", "procedural", "renderer", "mesh_io", "navigability", "floorplan", "splits"],
    "rnr_viz.model": ["rnr_map", "localizer", "tracker", "stopper", "query", "latent_map"],
    "rnr_viz.navigation": ["agent", "planner", "voronoi", "exploration", "occupancy", "last_mile", "frontier"],
    "rnr_viz.tasks": ["episodes", "measures", "runner", "agents"],
    "rnr_viz.training": ["data", "train_autoencoder", "train_localizer", "train_stopper"],
}


@pytest.mark.parametrize("layer", LAYERS)
def test_library_layers_do_not_import_the_ui(layer: str) -> None:
    mods = [layer] + [f"{layer}.{m}" for m in MODULES.get(layer, [])]
    code = ("import sys\n" + "".join(f"import {m}\n" for m in mods) +
            "bad = sorted(m for m in sys.modules if m == 'viser' or m.startswith(('viser.', 'rnr_viz.viewer')))\n"
            "print(','.join(bad))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "", f"{layer} pulled in {out.stdout.strip()}"
