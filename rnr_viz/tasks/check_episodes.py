"""CLI: check an episode file against the scenes as this checkout builds them.

``python -m rnr_viz.tasks.check_episodes episodes/test.json.gz [--out benchmarks/results/episodes_check_test.json]``

An episode file stores poses and geodesic distances measured on the scenes it was generated from. When the scene a
checkout builds differs (a cached scene from another generator version, another environment), episodes can start off
the navigable grid (the evaluation skips them) or their geodesic distance (SPL's ``l``) can be off. This check rebuilds
each scene's navigability grid and, per episode, tests the start and goal and recomputes the geodesic; it prints one
row per scene and saves every finding, so a result table can say which episodes it could not run and why.
"""

import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from rnr_viz.tasks.episodes import Episode, load_episodes

GEODESIC_RTOL: float = 0.02
"""Relative geodesic difference above which an episode is reported as changed (grid cells are 5 cm: a few cells of
difference on a 3-10 m path is below 2 %)."""


@dataclass(frozen=True)
class EpisodeCheck:
    """What one episode looks like on this checkout's scene."""

    episode_id: str
    scene_id: str
    start_navigable: bool
    goal_navigable: bool
    geodesic_stored: float
    geodesic_here: float
    """Recomputed start-goal geodesic (inf: unreachable; nan: start or goal off the grid)."""

    @property
    def geodesic_rel_diff(self) -> float:
        if not np.isfinite(self.geodesic_here):
            return float("inf")
        return abs(self.geodesic_here - self.geodesic_stored) / max(self.geodesic_stored, 1e-6)

    @property
    def ok(self) -> bool:
        return self.start_navigable and self.goal_navigable and self.geodesic_rel_diff <= GEODESIC_RTOL


@dataclass
class SceneReport:
    """Per-scene summary of :class:`EpisodeCheck` rows."""

    scene_id: str
    episodes: int = 0
    start_off_grid: list[str] = field(default_factory=list)
    goal_off_grid: list[str] = field(default_factory=list)
    geodesic_changed: list[str] = field(default_factory=list)
    """Ids whose start and goal are navigable but whose geodesic differs by more than ``GEODESIC_RTOL``."""
    geodesic_rel_diff_median: float = 0.0
    geodesic_rel_diff_max: float = 0.0

    @property
    def ok(self) -> bool:
        return not (self.start_off_grid or self.goal_off_grid or self.geodesic_changed)


def check_episode(sim, episode: Episode) -> EpisodeCheck:
    """Start / goal navigability and the geodesic on ``sim``'s grid (a render-free simulator is enough)."""
    start = np.array([episode.start.x, episode.start.z])
    goal = np.array([episode.goal.x, episode.goal.z])
    s_ok, g_ok = bool(sim.is_navigable(start)), bool(sim.is_navigable(goal))
    geo = float(sim.geodesic_distance(start, goal)) if s_ok and g_ok else float("nan")
    return EpisodeCheck(episode.episode_id, episode.scene_id, s_ok, g_ok, float(episode.geodesic_distance), geo)


def summarise(checks: list[EpisodeCheck]) -> list[SceneReport]:
    """One :class:`SceneReport` per scene, in first-seen order."""
    reports: dict[str, SceneReport] = {}
    diffs: dict[str, list[float]] = {}
    for c in checks:
        r = reports.setdefault(c.scene_id, SceneReport(c.scene_id))
        r.episodes += 1
        if not c.start_navigable:
            r.start_off_grid.append(c.episode_id)
        if not c.goal_navigable:
            r.goal_off_grid.append(c.episode_id)
        if c.start_navigable and c.goal_navigable:
            d = c.geodesic_rel_diff
            diffs.setdefault(c.scene_id, []).append(d)
            if d > GEODESIC_RTOL:
                r.geodesic_changed.append(c.episode_id)
    for sid, r in reports.items():
        d = diffs.get(sid, [])
        finite = [x for x in d if np.isfinite(x)]
        r.geodesic_rel_diff_median = float(np.median(finite)) if finite else float("nan")
        r.geodesic_rel_diff_max = float(max(d)) if d else float("nan")
    return list(reports.values())


def check_file(path: str | Path) -> tuple[list[EpisodeCheck], list[SceneReport]]:
    """Check every episode of ``path`` (scenes resolved as the evaluation resolves them)."""
    from rnr_viz.eval import resolve_scene
    from rnr_viz.scene.mesh_io import load_scene
    from rnr_viz.scene.simulator import SimConfig, Simulator

    episodes = load_episodes(path)
    sims: dict[str, object] = {}
    checks = []
    for ep in episodes:
        if ep.scene_id not in sims:
            sims[ep.scene_id] = Simulator(load_scene(resolve_scene(ep.scene_id)), SimConfig(), render=False)
        checks.append(check_episode(sims[ep.scene_id], ep))
    return checks, summarise(checks)


def format_table(reports: list[SceneReport]) -> str:
    rows = ["| scene | episodes | start off grid | goal off grid | geodesic changed > 2 % | geodesic diff median / max |",
            "| --- | --- | --- | --- | --- | --- |"]
    for r in reports:
        rows.append(f"| {Path(r.scene_id).stem} | {r.episodes} | {len(r.start_off_grid)} | {len(r.goal_off_grid)} | "
                    f"{len(r.geodesic_changed)} | {100 * r.geodesic_rel_diff_median:.2f} % / "
                    f"{100 * r.geodesic_rel_diff_max:.2f} % |")
    n = sum(r.episodes for r in reports)
    bad = sum(len(set(r.start_off_grid) | set(r.goal_off_grid) | set(r.geodesic_changed)) for r in reports)
    rows.append(f"{n} episodes, {bad} not as stored ({sum(len(r.start_off_grid) for r in reports)} cannot start)")
    return "\n".join(rows)


def _finite_or_none(obj):
    """``obj`` with every non-finite float replaced by None (strict JSON)."""
    if isinstance(obj, float):
        return obj if np.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _finite_or_none(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite_or_none(v) for v in obj]
    return obj


@dataclass(frozen=True)
class CheckConfig:
    """Check an episode file against this checkout's scenes."""

    episodes: Path
    """Episode file (.json.gz, habitat-lab layout)."""
    out: Path | None = None
    """Report JSON (default: benchmarks/results/episodes_check_<file stem>.json)."""


def main(cfg: CheckConfig) -> int:
    from rnr_viz.benchmarks.common import git_sha, machine_info

    t0 = time.perf_counter()
    checks, reports = check_file(cfg.episodes)
    table = format_table(reports)
    print(table)
    stem = Path(cfg.episodes).name.split(".")[0]
    out = cfg.out or Path("benchmarks/results") / f"episodes_check_{stem}.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    rows = [{**asdict(c), "geodesic_rel_diff": c.geodesic_rel_diff, "ok": c.ok} for c in checks]
    payload = {"episodes": str(cfg.episodes), "time": time.strftime("%Y-%m-%dT%H:%M:%S"), "git": git_sha(), "machine": machine_info(),
               "geodesic_rtol": GEODESIC_RTOL, "seconds": time.perf_counter() - t0,
               "scenes": [{**asdict(r), "ok": r.ok} for r in reports], "table": table,
               "not_ok": [r for r in rows if not r["ok"]]}
    out.write_text(json.dumps(_finite_or_none(payload), indent=1, allow_nan=False))
    print(f"-> {out} ({time.perf_counter() - t0:.1f} s)")
    return 0 if all(r.ok for r in reports) else 1


if __name__ == "__main__":
    import tyro

    raise SystemExit(main(tyro.cli(CheckConfig)))
