"""A real screenshot of the viewer page with an agent mid-episode (README / docs), through Debian's headless Chromium.

``python -m rnr_viz.viewer.screenshot [--steps 60] [--agent rnr] [--out docs/screenshots/app_rnr_agent.png]`` builds
the app on the default scene with the real agent (shipped weights), runs ``--steps`` agent steps through the app's
own ``step_once`` (every panel drawn), opens the page in headless Chromium (Playwright, software WebGL), looks at the
explored area from above, shows the Map tab (latent-map PCA, F_loc heatmap, occupancy map with the graph) and saves
a full-page screenshot (also copied to tests/artifacts/). Chromium flags: ``shared/notes/viser-and-browser.md``.
"""

import argparse
import os
import shutil
import time
from pathlib import Path

import numpy as np

from rnr_viz.viewer.panels.images import PCA_LABEL

REPO = Path(__file__).resolve().parents[2]
CHROMIUM = Path(os.environ.get("RNR_CHROMIUM", "/usr/bin/chromium"))
CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
                 "--disable-quic", "--no-first-run", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync"]
JS_MESH_VISIBLE = """(name) => { const m = window.__viserMutable;
  const o = m && m.nodeRefFromName ? m.nodeRefFromName[name] : null; return o != null && o.visible; }"""


def _look_down_at_explored_area(app, client) -> None:
    """Camera above the explored area (the graph nodes and the trajectory), looking down at a steep angle."""
    with app.state.lock:
        recs = app.state.session.recording.records
        pts = [r.gt_pose.xz for r in recs]
        plan = recs[-1].plan
        if plan is not None and plan.nodes_xz is not None:
            pts += list(plan.nodes_xz)
        floor_y = app.state.scene.floor_y
    pts_a = np.asarray(pts)
    centre = 0.5 * (pts_a.min(0) + pts_a.max(0))
    extent = float(np.max(pts_a.max(0) - pts_a.min(0)))
    height = float(np.clip(1.2 * extent + 4.0, 6.5, 12.0))
    target = np.array([centre[0], floor_y, centre[1]])
    with client.atomic():
        client.camera.position = target + np.array([0.0, height, 0.35 * height])
        client.camera.look_at = target


def take(steps: int, agent: str, out: Path, width: int = 1600, height: int = 1000, seed: int = 0) -> Path:
    """Build the app, run ``steps`` agent steps, screenshot the page to ``out``; returns ``out``."""
    from playwright.sync_api import sync_playwright

    from rnr_viz.viewer.app import AppConfig, build_app

    if not CHROMIUM.is_file():
        raise FileNotFoundError(f"Chromium not found at {CHROMIUM} (apt-get install chromium, or set RNR_CHROMIUM)")
    app = build_app(AppConfig(port=0, seed=seed, agent=agent))
    try:
        if app.state.session.agent_name != agent:
            raise RuntimeError(f"agent {agent!r} could not be started: {getattr(app, 'notes', [])}")
        for _ in range(steps):
            app.step_once()
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=str(CHROMIUM), headless=True, args=CHROMIUM_ARGS)
            page = browser.new_context(viewport={"width": width, "height": height}).new_page()
            page.goto(app.url)
            page.wait_for_function("() => !document.body.innerText.includes('Connecting...')", timeout=60_000)
            page.add_style_tag(content=".mantine-Notifications-root { display: none !important; }")
            deadline = time.monotonic() + 20.0
            while not app.server.get_clients() and time.monotonic() < deadline:
                time.sleep(0.05)
            for client in app.server.get_clients().values():
                _look_down_at_explored_area(app, client)
            page.wait_for_function(JS_MESH_VISIBLE, arg="/world/mesh", timeout=60_000)
            page.get_by_role("tab", name="Map").click()
            page.get_by_text(PCA_LABEL, exact=True).wait_for(timeout=20_000)
            page.wait_for_timeout(2500)  # images and the camera move arrive, software WebGL draws
            out.parent.mkdir(parents=True, exist_ok=True)
            page.screenshot(path=str(out))
            browser.close()
    finally:
        app.stop()
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=60, help="agent steps before the screenshot")
    p.add_argument("--agent", default="rnr")
    p.add_argument("--out", type=Path, default=REPO / "docs" / "screenshots" / "app_rnr_agent.png")
    p.add_argument("--seed", type=int, default=0)
    a = p.parse_args(argv)
    t0 = time.perf_counter()
    path = take(a.steps, a.agent, a.out, seed=a.seed)
    artifact = REPO / "tests" / "artifacts" / path.name
    artifact.parent.mkdir(parents=True, exist_ok=True)
    if artifact.resolve() != path.resolve():
        shutil.copyfile(path, artifact)
    print(f"screenshot: {path} (copy: {artifact}; {a.agent}, {a.steps} steps, {time.perf_counter() - t0:.1f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
