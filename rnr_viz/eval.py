"""CLI: evaluate an image-goal agent on an episode file and print the per-split table (RNR-Map Table 1 protocol).

``python -m rnr_viz.eval --agent oracle|random|rnr|rnr_no_latent|rnr_latent_only|rnr_no_track|frontier|rnr_gt_stop
--episodes episodes/test.json.gz [--noise] [--limit N] [--per-split N] [--workers N] [--order interleave] [--out benchmarks/results/eval_<agent>.json]``

Episodes are independent jobs run by an :class:`EpisodeExecutor` (in-process, or a process pool with one
torch thread per worker); each result is appended to ``<out stem>.episodes.jsonl`` as it finishes, and a rerun skips
the episodes already there (``--no-resume`` starts afresh).

The summary (per split) goes to ``--out`` through ``benchmarks.common.save_results``; per-episode results go
next to it as ``<out stem>.episodes.json.gz``. Agents are built by name from :data:`AGENTS` (a later RNR-Map agent
adds one entry). Scenes load lazily, one simulator per scene file, reused across that scene's episodes. :func:`run_one` evaluates one episode from
(episode, config) so a parallel or resumable runner can call it per episode.
"""

import gzip
import zlib
import json
import re
import sys
import time
from collections.abc import Callable, Iterator
from concurrent.futures import ProcessPoolExecutor, as_completed
from typing import Literal, Protocol
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

from rnr_viz.navigation.agent import NavAgentConfig
from rnr_viz.tasks.agents import Agent, GroundTruthStopper, OracleAgent, RandomAgent, RandomConfig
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
    per_split: int | None = None
    """Evaluate only the first N episodes of each split (after ``limit``)."""
    ids_file: Path | None = None
    """Evaluate only the episodes whose ids this text file lists (one per line; after ``limit`` / ``per_split``),
    e.g. the episodes whose outcome two runs disagree on."""
    out: Path | None = None
    """Results JSON (default: benchmarks/results/eval_<agent>[_noise].json)."""
    max_steps: int = 500
    """Step limit per episode."""
    seed: int = 0
    """Seed of the simulator's noise streams and of stochastic agents."""
    render: bool = False
    """Render observations even if the agent does not need images (agents that need them always get them)."""
    workers: int = 1
    """Parallel worker processes (one torch thread each unless ``threads``); 1 runs in this process."""
    threads: int | None = None
    """Torch threads per episode process (default: 1 in each worker process; torch's own default, one per core, when
    ``workers`` is 1). Two evaluations side by side with ``--workers 1`` each want ``--threads 1``, so that together
    they do not run more torch threads than there are cores (2026-12-25, two noise-on runs side by side on the 2-core
    machine: with 2 threads each they finished 1 episode between them in 19 min; with 1 each, a 499-step episode took
    136 s)."""
    order: Literal["file", "interleave"] = "file"
    """Order the episodes still to run are started in: file order, or interleaved (round robin over the splits,
    and within a split over its scenes) so that an interrupted run's results so far cover every split and scene
    evenly. Results do not depend on it (each episode is reseeded by its id) and are reported in file order."""
    resume: bool = True
    """Skip episodes already in the per-episode JSONL (an interrupted run continues); False starts it afresh."""
    jsonl: Path | None = None
    """Per-episode results, appended as episodes finish (default: <out stem>.episodes.jsonl)."""
    weights: Path | None = None
    """RNR-Map autoencoder checkpoint for the rnr / frontier agents (default rnr_viz/weights/autoencoder.pt)."""
    localizer_weights: Path | None = None
    """nav F_loc checkpoint (default rnr_viz/weights/localizer_nav.pt; missing = latent score off, logged)."""
    look_weights: Path | None = None
    """F_loc checkpoint for the latent look's peak and heading (``--nav.latent-look``), e.g.
    rnr_viz/weights/localizer_loc.pt; default: the latent score's (nav) F_loc."""
    stopper_weights: Path | None = None
    """F_stop checkpoint (default rnr_viz/weights/stopper.pt; missing = last mile tried every step, logged)."""
    nav: NavAgentConfig = field(default_factory=NavAgentConfig)
    """Thresholds of the navigation agents (``--nav.*`` flags, e.g. ``--nav.latent-look``); the ablation
    variants then set their own exploration mode on top."""


@dataclass(frozen=True)
class AgentSpec:
    """How to build an agent: ``make(sim, cfg)``, and whether it looks at images (else rendering is skipped)."""

    make: Callable[[object, EvalConfig], Agent]
    needs_images: bool


def _nav_agent(variant: str) -> Callable[[object, EvalConfig], Agent]:
    def make(sim, cfg: EvalConfig) -> Agent:
        from rnr_viz.navigation.nav_factory import make_nav_agent

        return make_nav_agent(variant, cfg.weights, cfg.localizer_weights, cfg.stopper_weights, cfg.noise, cfg.seed,
                              cfg=replace(cfg.nav, episode_steps=cfg.max_steps), look_weights=cfg.look_weights)

    return make


AGENTS: dict[str, AgentSpec] = {
    "oracle": AgentSpec(lambda sim, cfg: OracleAgent(sim), needs_images=False),
    "random": AgentSpec(lambda sim, cfg: RandomAgent(RandomConfig(seed=cfg.seed)), needs_images=False),
    **{name: AgentSpec(_nav_agent(name), needs_images=True)
       for name in ("rnr", "rnr_no_latent", "rnr_latent_only", "rnr_no_track", "frontier")},
    # diagnostic (the paper's "GT Stopper"): the full agent navigating, STOP from the privileged geodesic distance
    "rnr_gt_stop": AgentSpec(lambda sim, cfg: GroundTruthStopper(_nav_agent("rnr")(sim, cfg), sim), needs_images=True),
}
"""Agent factories by name."""


def first_per_split(episodes: list[Episode], n: int | None) -> list[Episode]:
    """The first ``n`` episodes of each split, in file order (all when ``n`` is None)."""
    if n is None:
        return list(episodes)
    if n < 1:
        raise ValueError(f"--per-split must be >= 1, got {n}")
    seen: dict[str, int] = {}
    out = []
    for e in episodes:
        if seen.get(e.split, 0) < n:
            seen[e.split] = seen.get(e.split, 0) + 1
            out.append(e)
    return out


def interleave(episodes: list[Episode]) -> list[Episode]:
    """The same episodes, reordered round robin over the splits (in order of first appearance), each split's own
    sequence round robin over its scenes; within one (split, scene) the file order is kept. Any prefix of the result
    holds about as many episodes of every split, spread over that split's scenes."""
    by_split: dict[str, dict[str, list[Episode]]] = {}
    for e in episodes:
        by_split.setdefault(e.split, {}).setdefault(e.scene_id, []).append(e)
    per_split = [_round_robin(list(scenes.values())) for scenes in by_split.values()]
    return _round_robin(per_split)


def _round_robin(queues: list[list[Episode]]) -> list[Episode]:
    """One item from each queue in turn, skipping emptied queues."""
    out: list[Episode] = []
    for k in range(max((len(q) for q in queues), default=0)):
        out.extend(q[k] for q in queues if k < len(q))
    return out


def select_ids(episodes: list[Episode], ids_file: Path | None) -> list[Episode]:
    """The episodes listed in ``ids_file`` (one id per line, blank lines and ``#`` comments ignored), in episode
    order; all when ``ids_file`` is None. ValueError names ids that are not among ``episodes``."""
    if ids_file is None:
        return list(episodes)
    lines = (ln.split("#", 1)[0].strip() for ln in Path(ids_file).read_text().splitlines())
    wanted = {ln for ln in lines if ln}
    unknown = wanted - {e.episode_id for e in episodes}
    if unknown:
        raise ValueError(f"{ids_file}: {len(unknown)} ids not among the episodes, e.g. {sorted(unknown)[:3]}")
    return [e for e in episodes if e.episode_id in wanted]


def resolve_scene(scene_id: str) -> Path:
    """The scene file of an episode: a split scene ``<root>/<split>/apt_<seed>.glb`` through
    ``scene.splits.scene_path`` (generated when missing, regenerated when made by another generator version); any
    other file as given, else relative to the repository root.

    Raises:
        FileNotFoundError: the file does not exist and is not a split scene.
    """
    path = Path(scene_id)
    m = re.fullmatch(r"apt_(\d+)\.glb", path.name)
    if m is not None:
        from rnr_viz.scene.splits import SPLITS, scene_path

        if path.parent.name in SPLITS and int(m.group(1)) in SPLITS[path.parent.name]:
            root = path.parent.parent if path.is_absolute() else REPO_ROOT / path.parent.parent
            return scene_path(path.parent.name, int(m.group(1)), root)  # regenerated when missing or stale
    for cand in (path, REPO_ROOT / path):
        if cand.exists():
            return cand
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


def prepare_episode(episode: Episode, cfg: EvalConfig, pool: SimulatorPool) -> tuple[object, Agent]:
    """The episode's simulator, reseeded for it (noise independent of episode order), and a fresh agent: what
    :func:`run_one` runs, and what diagnostics that trace an evaluated episode step by step start from."""
    sim = pool.get(episode.scene_id)
    sim.reseed([cfg.seed, zlib.crc32(episode.episode_id.encode())])
    return sim, agent_spec(cfg.agent).make(sim, cfg)


def run_one(episode: Episode, cfg: EvalConfig, pool: SimulatorPool) -> EpisodeResult:
    """Evaluate one episode: fetch its scene's simulator, build a fresh agent, run the shared loop."""
    sim, agent = prepare_episode(episode, cfg, pool)
    return run_episode(sim, agent, episode, max_steps=cfg.max_steps)


@dataclass(frozen=True)
class EpisodeError:
    """An episode that could not be run (e.g. its start pose is not navigable in the scene as generated here):
    reported and left out of the metrics; the other episodes go on (and a resumed run tries it again)."""

    episode_id: str
    error: str


def run_one_safe(episode: Episode, cfg: EvalConfig, pool: SimulatorPool) -> EpisodeResult | EpisodeError:
    """:func:`run_one`, with any exception of that episode turned into an :class:`EpisodeError`."""
    try:
        return run_one(episode, cfg, pool)
    except Exception as e:  # noqa: BLE001 - one bad episode must not end the run
        return EpisodeError(episode.episode_id, f"{type(e).__name__}: {e}")


# ----------------------------------------------------------------------------------------------- parallel, resumable


class EpisodeExecutor(Protocol):
    """Runs independent episode jobs and yields their results as they finish (any order). A cluster engine (e.g. a
    Ray executor calling :func:`run_one` remotely) only has to implement this."""

    def run(self, episodes: list[Episode], cfg: EvalConfig) -> Iterator[EpisodeResult | EpisodeError]: ...


class SerialExecutor:
    """Every episode in this process, in order, on one shared :class:`SimulatorPool`."""

    def run(self, episodes: list[Episode], cfg: EvalConfig) -> Iterator[EpisodeResult | EpisodeError]:
        if cfg.threads is not None:
            import torch

            torch.set_num_threads(cfg.threads)
        pool = SimulatorPool(cfg)
        for e in episodes:
            yield run_one_safe(e, cfg, pool)


_WORKER: dict[str, object] = {}
"""Per-worker-process state (its SimulatorPool), set by the pool initializer; empty in the parent process."""


def _init_worker(cfg: EvalConfig) -> None:
    import torch

    torch.set_num_threads(cfg.threads or 1)
    _WORKER["pool"] = SimulatorPool(cfg)
    _WORKER["cfg"] = cfg


def _run_in_worker(episode: Episode) -> EpisodeResult | EpisodeError:
    return run_one_safe(episode, _WORKER["cfg"], _WORKER["pool"])  # type: ignore[arg-type]


class ProcessExecutor:
    """``concurrent.futures.ProcessPoolExecutor`` with ``workers`` processes, one torch thread each (or
    ``EvalConfig.threads``); each worker keeps its own simulators (scenes load once per worker)."""

    def __init__(self, workers: int) -> None:
        if workers < 1:
            raise ValueError(f"workers must be >= 1, got {workers}")
        self.workers = workers

    def run(self, episodes: list[Episode], cfg: EvalConfig) -> Iterator[EpisodeResult | EpisodeError]:
        with ProcessPoolExecutor(self.workers, initializer=_init_worker, initargs=(cfg,)) as ex:
            futures = [ex.submit(_run_in_worker, e) for e in episodes]
            for f in as_completed(futures):
                yield f.result()


def make_executor(workers: int) -> EpisodeExecutor:
    """SerialExecutor for 1 worker, else a ProcessExecutor."""
    if workers < 1:
        raise ValueError(f"--workers must be >= 1, got {workers}")
    return SerialExecutor() if workers == 1 else ProcessExecutor(workers)


def read_results_jsonl(path: Path) -> list[EpisodeResult]:
    """Results already appended to a per-episode JSONL (missing file: none; a torn last line is ignored)."""
    path = Path(path)
    if not path.is_file():
        return []
    rows = []
    for line in path.read_text().splitlines():
        try:
            rows.append(EpisodeResult(**json.loads(line)))
        except (json.JSONDecodeError, TypeError):
            continue  # a line cut by an interruption
    return rows


def run_resumable(episodes: list[Episode], cfg: EvalConfig, executor: EpisodeExecutor, jsonl: Path,
                  progress: Callable[[int], object] | None = None,
                  errors: list[EpisodeError] | None = None) -> list[EpisodeResult]:
    """Run the episodes not yet in ``jsonl``, appending each result as it finishes; returns all results of
    ``episodes`` (earlier ones included) in episode order. Episodes that fail (:class:`EpisodeError`) are printed
    to stderr, appended to ``errors`` and left out (not written: a resumed run tries them again)."""
    jsonl = Path(jsonl)
    jsonl.parent.mkdir(parents=True, exist_ok=True)
    wanted = {e.episode_id for e in episodes}
    done = {r.episode_id: r for r in read_results_jsonl(jsonl) if r.episode_id in wanted}
    todo = [e for e in episodes if e.episode_id not in done]
    if cfg.order == "interleave":
        todo = interleave(todo)
    if progress is not None and done:
        progress(len(done))
    torn = jsonl.is_file() and jsonl.stat().st_size > 0 and not jsonl.read_bytes().endswith(b"\n")
    with open(jsonl, "a") as f:
        if torn:
            f.write("\n")  # close a line cut by an interruption (it is skipped when read)
        for r in executor.run(todo, cfg):
            if isinstance(r, EpisodeError):
                print(f"episode {r.episode_id} skipped: {r.error}", file=sys.stderr, flush=True)
                if errors is not None:
                    errors.append(r)
                if progress is not None:
                    progress(1)
                continue
            f.write(json.dumps(result_to_dict(r)) + "\n")
            f.flush()
            done[r.episode_id] = r
            if progress is not None:
                progress(1)
    return [done[e.episode_id] for e in episodes if e.episode_id in done]


def main(cfg: EvalConfig) -> dict:
    from tqdm import tqdm

    from rnr_viz.benchmarks.common import save_results

    agent_spec(cfg.agent)
    if cfg.threads is not None and cfg.threads < 1:
        raise ValueError(f"--threads must be >= 1, got {cfg.threads}")
    if cfg.look_weights is not None and not Path(cfg.look_weights).is_file():
        raise FileNotFoundError(f"--look-weights: no F_loc checkpoint at {cfg.look_weights}")
    episodes = select_ids(first_per_split(load_episodes(cfg.episodes)[: cfg.limit], cfg.per_split), cfg.ids_file)
    if not episodes:
        raise ValueError(f"{cfg.episodes}: no episodes to evaluate")
    out = cfg.out or Path("benchmarks/results") / f"eval_{cfg.agent}{'_noise' if cfg.noise else ''}.json"
    jsonl = cfg.jsonl or out.with_name(out.name.removesuffix(".json") + ".episodes.jsonl")
    if not cfg.resume and jsonl.exists():
        jsonl.unlink()
    done_before = len({r.episode_id for r in read_results_jsonl(jsonl)} & {e.episode_id for e in episodes})
    t0 = time.perf_counter()
    errors: list[EpisodeError] = []
    with tqdm(total=len(episodes), desc=f"eval {cfg.agent}", unit="ep") as bar:
        results = run_resumable(episodes, cfg, make_executor(cfg.workers), jsonl, progress=bar.update, errors=errors)
    if not results and errors:
        raise RuntimeError(f"every episode failed, e.g. {errors[0].episode_id}: {errors[0].error}")
    seconds = time.perf_counter() - t0
    table = results_table(results)
    ran = max(1, len(results) - done_before)
    table += (f"\nagent {cfg.agent} | noise {'on' if cfg.noise else 'off'} | {len(results)} episodes "
              f"({done_before} resumed) | {seconds:.1f} s ({seconds / ran:.2f} s per new episode, "
              f"{cfg.workers} workers)")
    if errors:
        table += f"\n{len(errors)} episodes skipped (errors): " + "; ".join(f"{e.episode_id}: {e.error}" for e in errors)
    per_episode = out.with_name(out.name.removesuffix(".json") + ".episodes.json.gz")
    per_episode.parent.mkdir(parents=True, exist_ok=True)
    with gzip.open(per_episode, "wt", encoding="utf-8") as f:
        json.dump([result_to_dict(r) for r in results], f)
    payload = {"summary": evaluate(results), "seconds": seconds, "n_episodes": len(results),
               "resumed_episodes": done_before, "per_episode_file": per_episode.as_posix(),
               "per_episode_jsonl": jsonl.as_posix(), "errors": [asdict(e) for e in errors]}
    config = {k: str(v) if isinstance(v, Path) else v for k, v in asdict(cfg).items()}
    save_results(out.name.removesuffix(".json"), config, payload, table, out_dir=out.parent)
    return payload


def cli(argv: list[str] | None = None) -> int:
    """``python -m rnr_viz.eval``: a bad episode / ids file or agent name prints one error line and returns 2."""
    import tyro

    cfg = tyro.cli(EvalConfig, args=argv)
    try:
        main(cfg)
    except (ValueError, FileNotFoundError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(cli())
