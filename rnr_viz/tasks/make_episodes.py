"""CLI: generate NRNS-rule image-goal episodes over a scene split and save them in habitat-lab's layout.

``python -m rnr_viz.tasks.make_episodes --split test --per-split 100 --out episodes/test.json.gz --seed 0``

The per-split target is spread evenly over the split's scenes (``scene.splits``; missing scenes are generated and
cached). A scene that cannot fill its share of a split (e.g. too few long straight paths) passes the deficit on to
the scenes that could, for up to ``passes`` rounds. The follower runs on a render-free simulator with noise off.
"""

import dataclasses
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rnr_viz.tasks.episodes import SPLITS, Episode, count_by_split, generate_episodes, save_episodes


@dataclass(frozen=True)
class MakeEpisodesConfig:
    """Episode generation settings."""

    split: str = "test"
    """Scene split: train, val or test."""
    per_split: int = 100
    """Episodes per NRNS split (six splits), over all scenes."""
    out: Path | None = None
    """Output .json.gz (default: episodes/<split>.json.gz)."""
    seed: int = 0
    """Base seed; each scene and pass gets its own stream from (seed, scene seed, pass)."""
    scene_root: str = "cache/scenes"
    """Cache folder of the generated scenes."""
    max_scenes: int | None = None
    """Use only the first N scenes of the split."""
    tries_per_episode: int = 30
    """Start-point budget per requested episode (rejection sampling)."""
    passes: int = 3
    """Rounds of redistributing unfilled quotas to other scenes."""


def spread(total: int, n: int) -> list[int]:
    """``total`` split into ``n`` near-equal non-negative parts, larger parts first."""
    if n <= 0:
        raise ValueError(f"need at least one scene, got {n}")
    base, extra = divmod(total, n)
    return [base + (1 if i < extra else 0) for i in range(n)]


def _load_sim(path: Path):
    from rnr_viz.scene.mesh_io import load_scene
    from rnr_viz.scene.simulator import SimConfig, Simulator

    return Simulator(load_scene(path), SimConfig(), render=False)


def _redistribute(deficit: dict[str, int], quotas: list[dict[str, int]], got: list[dict[str, int]]) -> list[dict]:
    """New per-scene quotas covering ``deficit``, given to scenes that met their previous quota for that split."""
    new = [dict.fromkeys(SPLITS, 0) for _ in quotas]
    for split, missing in deficit.items():
        able = [i for i, (q, g) in enumerate(zip(quotas, got)) if q[split] > 0 and g[split] >= q[split]]
        for i, extra in zip(able, spread(missing, len(able)) if able else []):
            new[i][split] = extra
    return new


def make_episodes(cfg: MakeEpisodesConfig) -> tuple[list[Episode], dict]:
    """Generate the episodes of ``cfg.split``; returns them and a report (counts, seconds per scene)."""
    from tqdm import tqdm

    from rnr_viz.scene.splits import scene_path, split_seeds

    seeds = split_seeds(cfg.split)[: cfg.max_scenes]
    parts = spread(cfg.per_split, len(seeds))
    quotas = [dict.fromkeys(SPLITS, q) for q in parts]
    per_scene: list[list[Episode]] = [[] for _ in seeds]
    sims: dict[int, object] = {}
    seconds = [0.0] * len(seeds)
    for pass_ in range(cfg.passes):
        got = [dict.fromkeys(SPLITS, 0) for _ in seeds]
        todo = [i for i, q in enumerate(quotas) if sum(q.values()) > 0]
        for i in tqdm(todo, desc=f"{cfg.split} pass {pass_ + 1}", unit="scene"):
            t0 = time.perf_counter()
            path = scene_path(cfg.split, seeds[i], cfg.scene_root)
            if i not in sims:
                sims[i] = _load_sim(path)
            sim = sims[i]
            rng = np.random.default_rng([cfg.seed, seeds[i], pass_])
            n = sum(quotas[i].values())
            eps = generate_episodes(sim, path.as_posix(), rng, quotas[i], cfg.tries_per_episode * n + 20)
            got[i] = count_by_split(eps)
            per_scene[i] += eps
            seconds[i] += time.perf_counter() - t0
        deficit = {s: sum(q[s] - g[s] for q, g in zip(quotas, got)) for s in SPLITS}
        deficit = {s: d for s, d in deficit.items() if d > 0}
        if not deficit:
            break
        quotas = _redistribute(deficit, quotas, got)
    episodes = []
    for i, eps in enumerate(per_scene):
        stem = f"apt_{seeds[i]}"
        episodes += [dataclasses.replace(e, episode_id=f"{stem}_{k}") for k, e in enumerate(eps)]
    report = {"counts": count_by_split(episodes), "scenes": len(seeds), "seconds_per_scene": seconds,
              "seconds": sum(seconds)}
    return episodes, report


def main(cfg: MakeEpisodesConfig) -> int:
    t0 = time.perf_counter()
    episodes, report = make_episodes(cfg)
    out = cfg.out or Path("episodes") / f"{cfg.split}.json.gz"
    save_episodes(episodes, out)
    for split, n in report["counts"].items():
        print(f"{split:16s} {n:5d}" + ("" if n >= cfg.per_split else f"  (short of {cfg.per_split})"))
    print(f"{len(episodes)} episodes from {report['scenes']} scenes -> {out} ({out.stat().st_size / 1e3:.1f} kB) "
          f"in {time.perf_counter() - t0:.1f} s (generation {report['seconds']:.1f} s, "
          f"{report['seconds'] / max(1, report['scenes']):.1f} s per scene)")
    return 0


if __name__ == "__main__":
    import tyro

    raise SystemExit(main(tyro.cli(MakeEpisodesConfig)))
