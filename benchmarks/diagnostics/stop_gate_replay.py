"""What the STOP gate ``stop_min_ncc`` costs and saves, from one run of the agent as configured.

The gate (``NavAgentConfig.stop_min_ncc``, 0.8) lets a direct-alignment match made at this step verify a STOP only
when its grey-level NCC reaches the threshold; a weaker one counts as a failed look. With a lower threshold T the
agent behaves identically until the first step the shipped gate vetoes a match with NCC >= T: there it STOPs (the
render check is off by default; ``verify_stop`` on). So one run that logs every veto (step, NCC) and the agent's
distances to the goal at that step gives the outcome for every T: the episode ends at the first veto with NCC >= T
(success under both rules from the distances there; a veto happens while the agent turns in place, so the position
and path length after that step's turn are the STOP's), else it ends as it did.

Persistence rules from the same run: each veto also records which goal estimate it belongs to (``estimate``: counts
confirmations and rejections), so "STOP at the K-th veto with NCC >= T on one estimate" has an exact outcome too
(K = 1 is the single threshold); the report prints every (K, T) of ``PERSIST``. Each veto also logs the match's goal
distance and the voter's support for the estimate (``_context``; rows of 2026-12-25 also hold ``latent_gap`` /
``latent_mass``, always None: the agent records an F_loc peak only with ``latent_look`` on).

python benchmarks/diagnostics/stop_gate_replay.py EPISODES.json.gz PER_SPLIT WORKERS OUT.jsonl [--noise] [--ids IDS.txt]

``--ids``: the episodes listed in IDS.txt (one id a line, in that order) instead of the first PER_SPLIT per split.

Resumable (episodes already in OUT are skipped); prints SR / SPL (NRNS and Habitat rules) per threshold, overall and
per path type, and the episodes each threshold gains and loses.
"""
import functools
import json
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from rnr_viz.conventions import MAX_EPISODE_STEPS, SUCCESS_DISTANCE

THRESHOLDS = (0.5, 0.55, 0.6, 0.65, 0.7, 0.75, 0.8)
PERSIST = (2, 3, 5)


@functools.lru_cache(maxsize=None)
def _pool(noise: bool):
    """One SimulatorPool per worker process (scenes load once)."""
    from rnr_viz.eval import EvalConfig, SimulatorPool

    return SimulatorPool(EvalConfig(agent="rnr", noise=noise))


def _context(agent) -> dict:
    """What else the agent knows at a veto (for rules beyond NCC): the match's goal distance and the voter's support
    for the estimate."""
    support = None if agent.goal_est is None else int(agent.voter.support(agent.goal_est))
    return {"match_distance": float(agent.last_ok_distance), "support": support}


def run(args: tuple[str, str, bool]) -> dict:
    import torch

    from rnr_viz.eval import EvalConfig, prepare_episode
    from rnr_viz.tasks.episodes import load_episodes
    from rnr_viz.tasks.measures import default_measures
    from rnr_viz.tasks.runner import step_episode

    torch.set_num_threads(1)
    episode_file, episode_id, noise = args
    ep = next(e for e in load_episodes(episode_file) if e.episode_id == episode_id)
    cfg = EvalConfig(agent="rnr", episodes=Path(episode_file), noise=noise)
    sim, agent = prepare_episode(ep, cfg, _pool(noise))
    vetoes: list[dict] = []
    pending: list[tuple[float, int, dict]] = []  # (NCC, goal estimate, _context) of this step's vetoed match
    original, take = agent._stop_or_verify, agent._take_estimate
    confirmed = [0]

    def logged_take(est, yaw, res):
        take(est, yaw, res)
        confirmed[0] += agent.view.last_mile.startswith("ok (confirmed)")

    def logged(tm):
        c = agent.cfg
        if (c.verify_stop and agent.last_ok_step == agent.t and agent.last_ok_distance < c.verify_distance
                and agent.match_ncc is not None and agent.match_ncc < c.stop_min_ncc):
            pending.append((float(agent.match_ncc), confirmed[0] + len(agent.rejected), _context(agent)))
        return original(tm)

    agent._stop_or_verify, agent._take_estimate = logged, logged_take
    last = None
    for rec in step_episode(sim, agent, ep, default_measures(cfg.max_steps), cfg.max_steps):
        if pending:
            m = rec.measures
            ncc, estimate, context = pending.pop()
            vetoes.append({"step": rec.step, "ncc": ncc, "estimate": estimate, **context, "action": int(rec.action),
                           "euclidean": m["euclidean_distance_to_goal"], "geodesic": m["distance_to_goal"],
                           "path_length": m["path_length"]})
            pending.clear()
        last = rec
    m = last.measures
    return {"episode_id": ep.episode_id, "split": ep.split, "path_type": ep.path_type,
            "geodesic_distance": ep.geodesic_distance, "steps": last.step, "stopped": int(last.action) == 0,
            "success_nrns": m["success_nrns"], "success_habitat": m["success_habitat"], "spl_nrns": m["spl_nrns"],
            "spl_habitat": m["spl_habitat"], "vetoes": vetoes}


def outcome(row: dict, threshold: float, radius: float = SUCCESS_DISTANCE, k: int = 1
            ) -> tuple[float, float, float, float]:
    """(success_nrns, success_habitat, spl_nrns, spl_habitat) with the gate at ``threshold``, or, with ``k`` > 1, the
    gate lifted at the ``k``-th veto with NCC >= ``threshold`` on one goal estimate."""
    seen: dict[int, int] = {}
    for v in row["vetoes"]:
        if v["ncc"] >= threshold:
            key = v.get("estimate", 0)
            seen[key] = seen.get(key, 0) + 1
            if seen[key] < k:
                continue
            l, p = row["geodesic_distance"], v["path_length"]
            spl = l / max(l, p) if max(l, p) > 0 else 1.0
            s_n = float(v["euclidean"] <= radius and v["step"] < MAX_EPISODE_STEPS)  # the measures' NRNS rule
            s_h = float(v["geodesic"] < radius)
            return s_n, s_h, s_n * spl, s_h * spl
    return row["success_nrns"], row["success_habitat"], row["spl_nrns"], row["spl_habitat"]


def report(rows: list[dict]) -> str:
    lines = [f"{len(rows)} episodes; vetoes logged in {sum(bool(r['vetoes']) for r in rows)}"]
    base = {r["episode_id"]: outcome(r, 9.0) for r in rows}  # 9.0: no veto lifted = the run as configured
    for group in ("all", "straight", "curved"):
        sel = [r for r in rows if group == "all" or r["path_type"] == group]
        if not sel:
            continue
        lines.append(f"[{group}] n {len(sel)}")
        for t in (9.0,) + THRESHOLDS:
            o = np.array([outcome(r, t) for r in sel])
            gained = [r["episode_id"] for r in sel if outcome(r, t)[0] > base[r["episode_id"]][0]]
            lost = [r["episode_id"] for r in sel if outcome(r, t)[0] < base[r["episode_id"]][0]]
            name = "as run (0.8)" if t == 9.0 else f"T = {t:.2f}"
            lines.append(f"  {name:13s} SR nrns {100 * o[:, 0].mean():5.1f}  SR habitat {100 * o[:, 1].mean():5.1f}  "
                         f"SPL nrns {100 * o[:, 2].mean():5.1f}  gained {len(gained)} lost {len(lost)}"
                         + (f"  (+{','.join(gained)} -{','.join(lost)})" if group == "all" and (gained or lost)
                            and t < 9.0 else ""))
    if any("estimate" in v for r in rows for v in r["vetoes"]):
        lines.append("[all] persistence: STOP at the K-th veto with NCC >= T on one estimate")
        for k in PERSIST:
            for t in THRESHOLDS[:-1]:
                o = np.array([outcome(r, t, k=k) for r in rows])
                b = np.array([base[r["episode_id"]][0] for r in rows])
                gained, lost = int((o[:, 0] > b).sum()), int((o[:, 0] < b).sum())
                lines.append(f"  K = {k} T = {t:.2f}  SR nrns {100 * o[:, 0].mean():5.1f}  SR habitat "
                             f"{100 * o[:, 1].mean():5.1f}  SPL nrns {100 * o[:, 2].mean():5.1f}  gained {gained} "
                             f"lost {lost}")
    return "\n".join(lines)


def main() -> None:
    from rnr_viz.eval import first_per_split
    from rnr_viz.tasks.episodes import load_episodes

    episode_file, per_split, workers, out = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), Path(sys.argv[4])
    flags = sys.argv[5:]
    noise = "--noise" in flags
    if "--ids" in flags:
        ids = Path(flags[flags.index("--ids") + 1]).read_text().split()
        by_id = {e.episode_id: e for e in load_episodes(episode_file)}
        unknown = [i for i in ids if i not in by_id]
        if unknown:
            sys.exit(f"--ids: {len(unknown)} ids not in {episode_file}: {', '.join(unknown[:5])}")
        episodes = [by_id[i] for i in ids]
    else:
        episodes = first_per_split(load_episodes(episode_file), per_split)
    done = {json.loads(ln)["episode_id"] for ln in out.read_text().splitlines()} if out.is_file() else set()
    todo = [(episode_file, e.episode_id, noise) for e in episodes if e.episode_id not in done]
    with ProcessPoolExecutor(workers) as ex, open(out, "a") as f:
        for row in ex.map(run, todo):
            f.write(json.dumps(row) + "\n")
            f.flush()
            print(row["episode_id"], row["success_nrns"], len(row["vetoes"]), flush=True)
    wanted = {e.episode_id for e in episodes}
    rows = [json.loads(ln) for ln in out.read_text().splitlines()]
    print(report([r for r in rows if r["episode_id"] in wanted]))


if __name__ == "__main__":
    main()
