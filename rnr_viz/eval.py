"""CLI: evaluate an image-goal agent on an episode file and print the per-split table (RNR-Map Table 1 protocol).

``python -m rnr_viz.eval --agent oracle|random --episodes episodes/test.json.gz [--noise] [--limit N]
[--out benchmarks/results/eval_<agent>.json]``

The summary (per split) goes to ``--out`` through ``benchmarks.common.save_results``; per-episode results go
next to it as ``<out stem>.episodes.json.gz``. Agents are built by name from :data:`AGENTS` (a later RNR-Map agent
adds one entry). Scenes load lazily, one simulator per scene file, reused across that scene's episodes. :func:`run_one` evaluates one episode from
(episode, config) so a parallel or resumable runner can call it per episode.
"""

import gzip
import zlib
import json
import re
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

from rnr_viz.tasks.agents import Agent, OracleAgent, RandomAgent, RandomConfig
from rnr_viz.tasks.episodes import Episode, load_episodes
from rnr_viz.tasks.runner import EpisodeResult, evaluate, result_to_dict, results_table, run_episode

REPO_ROOT = Path(__file__).resolve().parents[1]


@dataclass(frozen=True)
class EvalConfig:
    """Evaluation settings."""

    agent: str = "oracle"
    """Agent name, a key of ``AGENTS`` (oracle, random, ...)."""
    episodes: Path = Path("episodes/test.json.gz")
    """Episode file (habitat-lab navigation layout)."""
    noise: bool = False
    """Active Neural SLAM actuation and odometry noise on (the headline setting) or off."""
    limit: int | None = None
    """Evaluate only the first N episodes."""
    out: Path | None = None
    """Results JSON (default: benchmarks/results/eval_<agent>[_noise].json)."""
    max_steps: int = 500
    """Step limit per episode."""
    seed: int = 0
    """Seed of the simulator's noise streams and of stochastic agents."""
    render: bool = False
    """Render observations even if the agent does not need images (agents that need them always get them)."""


@dataclass(frozen=True)
class AgentSpec:
    """How to build an agent: ``make(sim, cfg)``, and whether it looks at images (else rendering is skipped)."""

    make: Callable[[object, EvalConfig], Agent]
    needs_images: bool


AGENTS: dict[str, AgentSpec] = {
    "oracle": AgentSpec(lambda sim, cfg: OracleAgent(sim), needs_images=False),
    "random": AgentSpec(lambda sim, cfg: RandomAgent(RandomConfig(seed=cfg.seed)), needs_images=False),
}
"""Agent factories by name."""


def resolve_scene(scene_id: str) -> Path:
    """The scene file of an episode: as given, else relative to the repository root; a missing split scene
    ``<root>/<split>/apt_<seed>.glb`` is regenerated through ``scene.splits.scene_path``.

    Raises:
        FileNotFoundError: the file does not exist and is not a split scene.
    """
    path = Path(scene_id)
    for cand in (path, REPO_ROOT / path):
        if cand.exists():
            return cand
    m = re.fullmatch(r"apt_(\d+)\.glb", path.name)
    if m is not None:
        from rnr_viz.scene.splits import SPLITS, scene_path

        if path.parent.name in SPLITS:
            root = path.parent.parent if path.is_absolute() else REPO_ROOT / path.parent.parent
            return scene_path(path.parent.name, int(m.group(1)), root)
    raise FileNotFoundError(f"scene {scene_id!r} not found (looked in the working directory and {REPO_ROOT})")


class SimulatorPool:
    """One lazily built simulator per scene file."""

    def __init__(self, cfg: EvalConfig) -> None:
        spec = agent_spec(cfg.agent)
        self.cfg = cfg
        self.render = spec.needs_images or cfg.render
        self._sims: dict[str, object] = {}

    def get(self, scene_id: str):
        if scene_id not in self._sims:
            from rnr_viz.scene.mesh_io import load_scene
            from rnr_viz.scene.simulator import SimConfig, Simulator

            sim_cfg = SimConfig(actuation_noise=self.cfg.noise, odometry_noise=self.cfg.noise, seed=self.cfg.seed)
            self._sims[scene_id] = Simulator(load_scene(resolve_scene(scene_id)), sim_cfg, render=self.render)
        return self._sims[scene_id]


def agent_spec(name: str) -> AgentSpec:
    if name not in AGENTS:
        raise ValueError(f"unknown agent {name!r}; choose from {sorted(AGENTS)}")
    return AGENTS[name]


def run_one(episode: Episode, cfg: EvalConfig, pool: SimulatorPool) -> EpisodeResult:
    """Evaluate one episode: fetch its scene's simulator, build a fresh agent, run the shared loop."""
    sim = pool.get(episode.scene_id)
    sim.reseed([cfg.seed, zlib.crc32(episode.episode_id.encode())])  # noise independent of episode order
    agent = agent_spec(cfg.agent).make(sim, cfg)
    return run_episode(sim, agent, episode, max_steps=cfg.max_steps)


def main(cfg: EvalConfig) -> dict:
    from tqdm import tqdm

    from rnr_viz.benchmarks.common import save_results

    agent_spec(cfg.agent)
    episodes = load_episodes(cfg.episodes)[: cfg.limit]
    if not episodes:
        raise ValueError(f"{cfg.episodes}: no episodes to evaluate")
    pool = SimulatorPool(cfg)
    t0 = time.perf_counter()
    results = [run_one(e, cfg, pool) for e in tqdm(episodes, desc=f"eval {cfg.agent}", unit="ep")]
    seconds = time.perf_counter() - t0
    table = results_table(results)
    table += (f"\nagent {cfg.agent} | noise {'on' if cfg.noise else 'off'} | {len(results)} episodes | "
              f"{seconds:.1f} s ({seconds / len(results):.2f} s per episode)")
    out = cfg.out or Path("benchmarks/results") / f"eval_{cfg.agent}{'_noise' if cfg.noise else ''}.json"
    per_episode = out.with_name(out.name.removesuffix(".json") + ".episodes.json.gz")
    per_episode.parent.mkdir(parents=True, exist_ok=True)
    with gzip.open(per_episode, "wt", encoding="utf-8") as f:
        json.dump([result_to_dict(r) for r in results], f)
    payload = {"summary": evaluate(results), "seconds": seconds, "n_episodes": len(results),
               "per_episode_file": per_episode.as_posix()}
    config = {k: str(v) if isinstance(v, Path) else v for k, v in asdict(cfg).items()}
    save_results(out.name.removesuffix(".json"), config, payload, table, out_dir=out.parent)
    return payload


if __name__ == "__main__":
    import tyro

    main(tyro.cli(EvalConfig))
