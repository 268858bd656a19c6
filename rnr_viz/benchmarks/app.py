"""Benchmark of the viser app's loop: ``python -m rnr_viz.bench app [--steps 100] [--agent rnr] [--scene PATH]``.

Builds the full app headless (server on a free port, no browser), starts the first test episode of the scene and
ticks the agent through the app's own ``step_once`` (shared loop + RNR-Map integration + PCA + every panel and 3-D
node redrawn + the map render at the agent's pose on its worker), restarting episodes as they end. Reports start-up
time (``build_app`` to the first episode drawn), agent steps per second and per-module milliseconds.
"""

import argparse
import statistics
import time
from pathlib import Path

from rnr_viz.benchmarks.common import format_table, save_results

REPO = Path(__file__).resolve().parents[2]


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=100, help="agent steps to time")
    p.add_argument("--agent", default="rnr", help="agent name (rnr: the RNR-Map agent with shipped weights)")
    p.add_argument("--scene", type=Path, default=REPO / "cache" / "scenes" / "test" / "apt_3000.glb")
    p.add_argument("--weights", type=Path, default=None, help="RNR-Map checkpoint (default: the app's search)")
    p.add_argument("--out", type=Path, default=None, help="results folder (default benchmarks/results)")
    a = p.parse_args(argv)

    from rnr_viz.viewer.app import AppConfig, build_app

    t0 = time.perf_counter()
    app = build_app(AppConfig(scene=a.scene, port=0, agent=a.agent, weights=a.weights))
    startup_s = time.perf_counter() - t0
    try:
        app.render_worker.idle(30.0)
        renders0 = app.render_worker.jobs_run
        step_s, timings = [], []
        t_start = time.perf_counter()
        for _ in range(a.steps):
            with app.state.lock:
                if app.state.session.done:
                    app.restart()
                before = app.state.step
            t = time.perf_counter()
            app.step_once(from_play=True)  # as the play loop calls it (plot redrawn at most once a second)
            step_s.append(time.perf_counter() - t)
            if app.state.step != before + 1:  # never time a step that was not taken
                raise RuntimeError(f"step_once did not advance the episode (step {before} -> {app.state.step})")
            timings.append(app.state.live.timings_ms)
        total = time.perf_counter() - t_start
        app.render_worker.idle(30.0)
        map_renders = app.render_worker.jobs_run - renders0
    finally:
        app.stop()
    modules = sorted({k for t in timings for k in t})
    per_module = {k: statistics.median([t[k] for t in timings if k in t]) for k in modules}
    results = {"startup_s": startup_s, "steps": a.steps, "steps_per_s": a.steps / total,
               "step_ms_median": 1e3 * statistics.median(step_s), "map_renders_per_s": map_renders / total,
               "module_ms_median": per_module, "scene": str(a.scene), "agent": a.agent}
    rows = [{"metric": "start-up (build_app + first episode), s", "value": startup_s},
            {"metric": "agent steps/s (all panels updating)", "value": a.steps / total},
            {"metric": "median step incl. drawing, ms", "value": 1e3 * statistics.median(step_s)},
            {"metric": "map renders at the agent's pose /s", "value": map_renders / total}]
    rows += [{"metric": f"  {k}, median ms", "value": v} for k, v in per_module.items()]
    save_results("app", vars(a), results, format_table(rows), out_dir=a.out)
    return results
