"""How well the latent score's heatmap points at the goal inside the navigation agent, from ``explore_trace.py`` rows.

    python benchmarks/diagnostics/latent_accuracy.py OUT_COMPACT.jsonl TRACE.jsonl [TRACE.jsonl ...]

Per exploration re-scoring (the agent's nav F_loc heatmap on its map and the goal's m_trg; privileged goal): the
smoothed peak's distance to the goal and to the observed map cell nearest the goal (the nav variant's training
target), whether the goal's own cell is observed, the heatmap mass within 1 m of the peak, the loc F_loc's peak for
comparison (rows that have it), and whether the latent score's best node is nearer the goal than the exploration
score's best node. Writes one compact row per re-scoring and prints the summary.
"""
import json
import sys

import numpy as np

KEYS = ("ep", "t", "peak_d_goal", "peak_d_nav_target", "nav_target_d_goal", "peak_mass1", "loc_peak_d_goal",
        "lat_best_d_goal", "max_expl_d_goal", "agent_d_goal")


def main(out: str, traces: list[str]) -> None:
    rows = [json.loads(line) for p in traces for line in open(p)]
    rows = [{k: r[k] for k in KEYS if k in r} for r in rows if "peak_d_nav_target" in r]
    with open(out, "w") as f:
        for r in rows:
            f.write(json.dumps(r) + "\n")
    col = lambda k: np.array([r.get(k, np.nan) for r in rows], np.float64)  # noqa: E731
    peak_goal, peak_tgt, tgt_goal, mass = col("peak_d_goal"), col("peak_d_nav_target"), col("nav_target_d_goal"), col("peak_mass1")
    lat_best, expl_best, loc_goal = col("lat_best_d_goal"), col("max_expl_d_goal"), col("loc_peak_d_goal")
    seen = tgt_goal < 0.5
    n_eps = len({r["ep"] for r in rows})
    print(f"{len(rows)} re-scorings of {n_eps} episodes")
    print(f"nav heatmap peak within 1 / 2 m of the nav target (observed cell nearest the goal): "
          f"{np.mean(peak_tgt < 1):.3f} / {np.mean(peak_tgt < 2):.3f}; median {np.median(peak_tgt):.2f} m")
    print(f"goal cell observed in {np.mean(seen):.3f} of them; there the nav peak within 1 m of the goal: "
          f"{np.mean(peak_goal[seen] < 1):.3f}")
    for lo, hi in [(0, 0.2), (0.2, 0.3), (0.3, 0.5), (0.5, 0.7), (0.7, 1.01)]:
        s = (mass >= lo) & (mass < hi)
        if s.any():
            print(f"  mass within 1 m of the peak [{lo}, {hi}): n {s.sum()}, peak within 1 m of the nav target "
                  f"{np.mean(peak_tgt[s] < 1):.3f}")
    ok = np.isfinite(lat_best) & np.isfinite(expl_best)
    print(f"latent score's best node nearer the goal than the exploration score's best node: "
          f"{np.mean(lat_best[ok] < expl_best[ok]):.3f} (medians {np.median(lat_best[ok]):.2f} / {np.median(expl_best[ok]):.2f} m)")
    lk = np.isfinite(loc_goal)
    if lk.any():
        print(f"loc F_loc on the same maps ({lk.sum()} re-scorings): peak within 1 / 2 m of the goal "
              f"{np.mean(loc_goal[lk] < 1):.3f} / {np.mean(loc_goal[lk] < 2):.3f}; where the goal cell is observed "
              f"{np.mean(loc_goal[lk & seen] < 1):.3f} (n {int((lk & seen).sum())})")


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2:])
