"""An animated GIF of one evaluated episode: goal image | current view | top-down map, one frame per step.

``python -m rnr_viz.tasks.episode_gif --agent rnr --episode-id apt_3000_4 --out docs/episodes/success.gif``

The top-down panel (world frame, north = -Z up) shows the scene's navigable area (light), the ground-truth path
(blue), the agent's estimated path (orange), its graph nodes (grey) and current target (magenta), the goal camera
(red) and the agent (green arrow). It runs the same loop as ``python -m rnr_viz.eval`` (:func:`step_episode`), with
the same simulator seeding, so the GIF shows the very episode whose row is in the results JSONL.
"""

import zlib
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
from jaxtyping import UInt8

from rnr_viz.geometry.transforms import Pose2D

TILE = 256
"""Side of each panel, pixels."""


@dataclass(frozen=True)
class GifConfig:
    """Which episode to film."""

    episode_id: str
    """Episode id (e.g. apt_3000_4) in ``episodes``."""
    agent: str = "rnr"
    """Agent name, a key of ``rnr_viz.eval.AGENTS``."""
    episodes: Path = Path("episodes/test.json.gz")
    """Episode file."""
    out: Path = Path("docs/episodes/episode.gif")
    """Output GIF."""
    noise: bool = False
    """Actuation and odometry noise."""
    seed: int = 0
    """Evaluation seed (as ``python -m rnr_viz.eval --seed``)."""
    max_steps: int = 500
    """Step limit."""
    every: int = 2
    """Keep every n-th step as a frame (the last one always)."""
    fps: float = 12.0
    """Frames per second of the GIF."""


class TopDown:
    """World-to-pixel mapping and background of the top-down panel: a square around ``focus_xz`` (all given points
    plus ``margin`` metres), or the whole navigable area when no focus is given."""

    def __init__(self, navigable: np.ndarray, origin_xz: np.ndarray, res: float, size: int = TILE,
                 focus_xz: np.ndarray | None = None, margin: float = 3.0) -> None:
        rows, cols = np.nonzero(navigable)
        if len(rows) == 0:
            raise ValueError("the scene has no navigable cell")
        if focus_xz is not None:
            f = (np.asarray(focus_xz, np.float64).reshape(-1, 2) - origin_xz) / res  # (x, z) in cells
            lo, hi = f.min(0) - margin / res, f.max(0) + margin / res
            half = (hi - lo).max() / 2
            mid = (lo + hi) / 2
            c0, r0 = np.floor(mid - half).astype(int)
            c1, r1 = np.ceil(mid + half).astype(int) + 1
        else:
            pad = 10
            r0, r1, c0, c1 = rows.min() - pad, rows.max() + pad + 1, cols.min() - pad, cols.max() + pad + 1
        padded = np.pad(navigable, 1000, constant_values=False)  # windows may leave the grid
        crop = padded[r0 + 1000:r1 + 1000, c0 + 1000:c1 + 1000]
        self.scale = size / max(crop.shape)
        self.lo_xz = origin_xz + np.array([c0, r0]) * res
        self.res = res
        bg = np.where(crop[..., None], np.uint8(215), np.uint8(45)).repeat(3, 2)
        canvas = np.full((size, size, 3), 30, np.uint8)
        h, w = int(round(crop.shape[0] * self.scale)), int(round(crop.shape[1] * self.scale))
        canvas[:h, :w] = cv2.resize(bg, (w, h), interpolation=cv2.INTER_NEAREST)
        self.background = canvas

    def px(self, xz: np.ndarray) -> np.ndarray:
        """World (x, z) -> integer pixel (u, v), (..., 2)."""
        return np.round((np.asarray(xz) - self.lo_xz) / self.res * self.scale).astype(np.int32)


def draw_frame(top: TopDown, goal_rgb: np.ndarray, rgb: np.ndarray, gt_xz: list, est_xz: list, pose: Pose2D,
               goal: Pose2D, nodes_xz: np.ndarray | None, target_xz: np.ndarray | None, caption: str
               ) -> UInt8[np.ndarray, "H W 3"]:
    """One RGB frame: goal image | current view | top-down map, with a caption bar."""
    m = top.background.copy()
    if nodes_xz is not None and len(nodes_xz):
        for p in top.px(nodes_xz):
            cv2.circle(m, tuple(int(v) for v in p), 2, (150, 150, 150), -1)
    for pts, col in ((gt_xz, (40, 90, 230)), (est_xz, (255, 150, 30))):
        if len(pts) > 1:
            cv2.polylines(m, [top.px(np.asarray(pts)).reshape(-1, 1, 2)], False, col, 2)
    if target_xz is not None:
        cv2.drawMarker(m, tuple(int(v) for v in top.px(target_xz)), (230, 0, 230), cv2.MARKER_TILTED_CROSS, 10, 2)
    g = top.px(goal.xz)
    cv2.circle(m, tuple(int(v) for v in g), 6, (230, 30, 30), 2)
    a = top.px(pose.xz)
    tip = top.px(pose.xz + 0.6 * pose.forward_xz())
    cv2.arrowedLine(m, tuple(int(v) for v in a), tuple(int(v) for v in tip), (30, 200, 30), 2, tipLength=0.4)
    tiles = [cv2.resize(goal_rgb, (TILE, TILE), interpolation=cv2.INTER_NEAREST),
             cv2.resize(rgb, (TILE, TILE), interpolation=cv2.INTER_NEAREST), m]
    body = np.concatenate(tiles, 1)
    bar = np.full((28, body.shape[1], 3), 255, np.uint8)
    cv2.putText(bar, caption, (6, 19), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1, cv2.LINE_AA)
    return np.concatenate([bar, body], 0)


def film(cfg: GifConfig) -> tuple[Path, dict[str, float]]:
    """Run the episode and write the GIF; returns the path and the final measures."""
    import imageio.v2 as imageio

    from rnr_viz.eval import AGENTS, EvalConfig, SimulatorPool
    from rnr_viz.tasks.episodes import load_episodes
    from rnr_viz.tasks.measures import default_measures
    from rnr_viz.tasks.runner import step_episode

    eps = {e.episode_id: e for e in load_episodes(cfg.episodes)}
    if cfg.episode_id not in eps:
        raise ValueError(f"episode {cfg.episode_id!r} is not in {cfg.episodes}")
    ep = eps[cfg.episode_id]
    ecfg = EvalConfig(agent=cfg.agent, episodes=cfg.episodes, noise=cfg.noise, seed=cfg.seed, max_steps=cfg.max_steps)
    sim = SimulatorPool(ecfg).get(ep.scene_id)
    sim.reseed([cfg.seed, zlib.crc32(ep.episode_id.encode())])
    agent = AGENTS[cfg.agent].make(sim, ecfg)
    grid = sim.nav_grid
    top = TopDown(grid.navigable, np.asarray(grid.origin_xz), grid.res, focus_xz=np.stack([ep.start.xz, ep.goal.xz]))
    goal_rgb, _ = sim.observe(ep.goal)
    start = ep.start
    gt, est, frames = [start.xz.copy()], [start.xz.copy()], []
    measures = default_measures(max_steps=cfg.max_steps)
    last = None
    for rec in step_episode(sim, agent, ep, measures, cfg.max_steps):
        last = rec
        gt.append(sim.pose.xz.copy())
        view = getattr(agent, "view", None)
        nodes = target = None
        if view is not None:
            est.append(start.compose(view.pose).xz)
            nodes = start.apply(np.asarray(view.nodes_xz)) if len(view.nodes_xz) else None
            target = None if view.target_xz is None else start.apply(np.asarray(view.target_xz))
        if rec.step % cfg.every == 0 or rec.done:
            mode = getattr(view, "mode", "")
            cap = (f"{cfg.agent} {ep.episode_id} ({ep.split})  step {rec.step}  {mode}  "
                   f"dist {rec.measures['distance_to_goal']:.2f} m")
            if rec.done:
                ok = "SUCCESS" if rec.measures["success_habitat"] > 0 else "FAILURE"
                cap = f"{ok}: {cap}"
            frames.append(draw_frame(top, goal_rgb, rec.obs.rgb, gt, est, sim.pose, ep.goal, nodes, target, cap))
    assert last is not None
    frames += [frames[-1]] * int(cfg.fps)  # hold the last frame for a second
    cfg.out.parent.mkdir(parents=True, exist_ok=True)
    imageio.mimsave(cfg.out, frames, duration=1.0 / cfg.fps, loop=0)
    return cfg.out, dict(last.measures)


def main(argv: list[str] | None = None) -> None:
    import tyro

    cfg = tyro.cli(GifConfig, args=argv, prog="python -m rnr_viz.tasks.episode_gif")
    path, m = film(cfg)
    print(f"wrote {path}: success_habitat {m['success_habitat']:.0f}, spl {m['spl_habitat']:.2f}, "
          f"final distance {m['distance_to_goal']:.2f} m")


if __name__ == "__main__":
    main()
