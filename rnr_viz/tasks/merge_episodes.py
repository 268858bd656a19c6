"""Concatenate episode files (habitat-lab json.gz) into one, keeping the first file's episodes first.

``python -m rnr_viz.tasks.merge_episodes A.json.gz B.json.gz [...] --prefixes "" s1_ --out OUT.json.gz``

Used to grow a test set without changing the episodes already evaluated: generate more with another ``--seed``
(``python -m rnr_viz.tasks.make_episodes --split test --per-split 100 --seed 1 --out B.json.gz``), merge behind the
existing file, and ``python -m rnr_viz.eval --per-split N`` (first N per split, in file order) then takes the old
episodes before the new ones, so an evaluation's stored rows (resumed by episode id) stay valid. Episode ids must be
unique after prefixing; an episode whose start and goal repeat one already kept is dropped (and counted).
"""

import argparse
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

from rnr_viz.tasks.episodes import Episode, count_by_split, load_episodes, save_episodes


def _key(ep: Episode) -> tuple:
    """Scene, start and goal (rounded to a millimetre / milliradian): what makes two episodes the same task."""
    return (ep.scene_id, *(round(v, 3) for v in (ep.start.x, ep.start.z, ep.start.yaw, ep.goal.x, ep.goal.z,
                                                  ep.goal.yaw)))


def merge_episodes(files: Sequence[list[Episode]], prefixes: Sequence[str]) -> tuple[list[Episode], int]:
    """The episodes of every list in order, ids prefixed per list; returns (episodes, duplicates dropped).

    Raises:
        ValueError: prefixes do not match the lists, or two kept episodes share an id.
    """
    if len(prefixes) != len(files):
        raise ValueError(f"{len(prefixes)} prefixes for {len(files)} episode lists")
    out: list[Episode] = []
    ids: set[str] = set()
    tasks: set[tuple] = set()
    dropped = 0
    for eps, prefix in zip(files, prefixes):
        for ep in eps:
            if _key(ep) in tasks:
                dropped += 1
                continue
            new = replace(ep, episode_id=f"{prefix}{ep.episode_id}")
            if new.episode_id in ids:
                raise ValueError(f"episode id {new.episode_id!r} appears twice: give the files different --prefixes")
            ids.add(new.episode_id)
            tasks.add(_key(ep))
            out.append(new)
    return out, dropped


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m rnr_viz.tasks.merge_episodes", description=__doc__.splitlines()[0])
    ap.add_argument("files", nargs="+", type=Path, help="episode files, in the order their episodes are kept")
    ap.add_argument("--prefixes", nargs="+", default=None, help="id prefix per file (default: none for every file)")
    ap.add_argument("--out", type=Path, required=True)
    a = ap.parse_args(argv)
    prefixes = a.prefixes if a.prefixes is not None else [""] * len(a.files)
    eps, dropped = merge_episodes([load_episodes(f) for f in a.files], [p.strip() for p in prefixes])
    save_episodes(eps, a.out)
    counts = ", ".join(f"{k} {v}" for k, v in sorted(count_by_split(eps).items()))
    print(f"{len(eps)} episodes -> {a.out} ({counts}; {dropped} duplicates dropped)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
