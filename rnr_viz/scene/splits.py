"""Train / val / test scene splits of procedural apartments (disjoint seed ranges) and a CLI that caches them.

RNR-Map trains and evaluates on disjoint Gibson houses; here disjoint seed ranges play that role.
CLI: ``python -m rnr_viz.scene.splits --split train|val|test|all --out cache/scenes [--limit N] [--workers 2]``.
"""

import argparse
import os
import statistics
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

SPLITS: dict[str, range] = {"train": range(1000, 1064), "val": range(2000, 2012), "test": range(3000, 3012)}
"""Seeds of each split: 64 train, 12 val, 12 test scenes."""
DEFAULT_ROOT = "cache/scenes"
CHUNK = 4
"""Scenes per worker task (they share one texture bank)."""


def split_seeds(split: str) -> list[int]:
    """Seeds of a split (``train``, ``val`` or ``test``)."""
    if split not in SPLITS:
        raise ValueError(f"unknown split {split!r}; choose from {sorted(SPLITS)}")
    return list(SPLITS[split])


def _seed_of(split: str, index_or_seed: int) -> int:
    seeds = split_seeds(split)
    if index_or_seed in SPLITS[split]:
        return index_or_seed
    if 0 <= index_or_seed < len(seeds):
        return seeds[index_or_seed]
    raise ValueError(f"{index_or_seed} is neither an index (0..{len(seeds) - 1}) nor a seed of split {split!r}")


def _generate(seed: int, path: Path, bank=None) -> dict:
    from rnr_viz.scene.mesh_io import save_scene_glb
    from rnr_viz.scene.procedural import generate_apartment

    t0 = time.perf_counter()
    mesh = generate_apartment(seed, bank=bank)
    gen = time.perf_counter() - t0
    tmp = path.with_name(f"{path.stem}.{os.getpid()}.tmp.glb")  # per process: workers may regenerate one scene at once
    save_scene_glb(mesh, tmp)
    tmp.replace(path)
    st = mesh.metadata["stats"]
    return {"seed": seed, "triangles": st["num_triangles"], "navigable_m2": st["navigable_area_m2"], "seconds": gen,
            "mb": path.stat().st_size / 1e6}


def _generate_chunk(jobs: list[tuple[int, Path]]) -> list[dict]:
    """Generate several scenes sharing one texture bank (built once per chunk)."""
    from rnr_viz.scene.textures import TextureBank

    bank = TextureBank()
    return [_generate(seed, path, bank) for seed, path in jobs]


def scene_path(split: str, index_or_seed: int, root: str | Path = DEFAULT_ROOT) -> Path:
    """Path of ``<root>/<split>/apt_<seed>.glb``, generating the scene first if the file is missing.

    Args:
        split: ``train``, ``val`` or ``test``.
        index_or_seed: index into the split (0-based) or one of its seeds.
        root: cache folder.
    """
    seed = _seed_of(split, index_or_seed)
    path = Path(root) / split / f"apt_{seed}.glb"
    if path.exists():
        stale = stale_reason(path, seed)
        if stale is None:
            return path
        print(f"{path}: {stale}; regenerating it", file=sys.stderr, flush=True)
    path.parent.mkdir(parents=True, exist_ok=True)
    _generate(seed, path)
    return path


def stale_reason(path: Path, seed: int) -> str | None:
    """Why the cached scene ``path`` is not what ``generate_apartment(seed)`` makes now (None: it is current).

    A cache keyed by file name alone served scenes of an earlier generator long after the generator changed (two of
    the test split's episode files' scenes were such leftovers), so the file's own record is checked: its seed and
    :data:`~rnr_viz.scene.procedural.GENERATOR_VERSION`.
    """
    from rnr_viz.scene.mesh_io import read_scene_extras
    from rnr_viz.scene.procedural import GENERATOR_VERSION

    extras = read_scene_extras(path)
    if extras is None:
        return "not a scene file written by rnr_viz"
    meta = extras.get("metadata") or {}
    if meta.get("seed") != seed:
        return f"made from seed {meta.get('seed')}, not {seed}"
    version = meta.get("generator_version")
    if version != GENERATOR_VERSION:
        return f"made by generator version {version} (current: {GENERATOR_VERSION})"
    return None


def main(argv: list[str] | None = None) -> int:
    from tqdm import tqdm

    p = argparse.ArgumentParser(description="Generate and cache the procedural apartment splits as .glb files.")
    p.add_argument("--split", default="all", choices=[*SPLITS, "all"])
    p.add_argument("--out", default=DEFAULT_ROOT)
    p.add_argument("--limit", type=int, default=None, help="at most N scenes per split")
    p.add_argument("--workers", type=int, default=2)
    a = p.parse_args(argv)
    jobs = []
    for split in (list(SPLITS) if a.split == "all" else [a.split]):
        for seed in split_seeds(split)[: a.limit]:
            path = Path(a.out) / split / f"apt_{seed}.glb"
            if not path.exists() or stale_reason(path, seed) is not None:
                path.parent.mkdir(parents=True, exist_ok=True)
                jobs.append((seed, path))
    print(f"{len(jobs)} scenes to generate into {a.out} (current files are kept, stale ones regenerated)")
    rows = []
    chunks = [jobs[i:i + CHUNK] for i in range(0, len(jobs), CHUNK)]
    with ProcessPoolExecutor(max(1, a.workers)) as pool, tqdm(total=len(jobs), unit="scene") as bar:
        for out in pool.map(_generate_chunk, chunks):
            rows += out
            bar.update(len(out))
    if rows:
        med = lambda k: statistics.median(r[k] for r in rows)  # noqa: E731
        print(f"scenes {len(rows)} | triangles median {med('triangles'):.0f} (min {min(r['triangles'] for r in rows)}, "
              f"max {max(r['triangles'] for r in rows)}) | navigable m^2 median {med('navigable_m2'):.1f} "
              f"(min {min(r['navigable_m2'] for r in rows):.1f}, max {max(r['navigable_m2'] for r in rows):.1f}) | "
              f"s/scene median {med('seconds'):.2f} (max {max(r['seconds'] for r in rows):.2f}) | "
              f"file MB median {med('mb'):.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
