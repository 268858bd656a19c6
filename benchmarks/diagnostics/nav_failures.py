"""Failure modes of a navigation run, from its per-episode JSONL (``python -m rnr_viz.eval`` rows).

Successes (Habitat rule), STOPs away from the goal (with their final distances), and timeouts split by the closest
Euclidean approach to the goal during the episode (``min_euclidean``; rows written before that field existed are
counted apart): a timeout that came within 1 m passed its goal without recognising it, one that never came within
2 m did not find it. Per path type, then overall.

python benchmarks/diagnostics/nav_failures.py RUN.episodes.jsonl"""
import math
import sys
from pathlib import Path

import numpy as np

from rnr_viz.tasks.compare import load_rows


def describe(rows: list) -> str:
    ok = [r for r in rows if r.success_habitat > 0]
    false_stop = [r for r in rows if r.stopped and r.success_habitat == 0]
    timeout = [r for r in rows if not r.stopped]
    known = [r for r in timeout if not math.isnan(r.min_euclidean)]
    out = [f"n {len(rows)}: success {len(ok)} ({100 * len(ok) / max(len(rows), 1):.1f} %), "
           f"STOP away from the goal {len(false_stop)}, timeout {len(timeout)}"]
    if false_stop:
        d = np.array([r.final_euclidean for r in false_stop])
        out.append(f"  false STOPs: final distance median {np.median(d):.2f} m, range {d.min():.2f}-{d.max():.2f} m")
    if known:
        m = np.array([r.min_euclidean for r in known])
        out.append(f"  timeouts with the closest approach recorded ({len(known)} of {len(timeout)}): median "
                   f"{np.median(m):.2f} m; within 1 m {(m <= 1.0).sum()}, 1-2 m {((m > 1.0) & (m <= 2.0)).sum()}, "
                   f"> 2 m {(m > 2.0).sum()}")
    return "\n".join(out)


def main() -> None:
    rows = load_rows(Path(sys.argv[1]))
    for pt in sorted({r.path_type for r in rows}):
        print(f"[{pt}] " + describe([r for r in rows if r.path_type == pt]))
    print("[overall] " + describe(rows))


if __name__ == "__main__":
    main()
