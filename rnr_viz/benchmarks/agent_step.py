"""Benchmark of the RNR-Map navigation agent's step (mapping, localization, planning; no tracking) on an apartment.

``python -m rnr_viz.bench agent_step [--scene scenes/apartment_a.glb] [--steps 120] [--threads 1]``
``python -m rnr_viz.bench agent_step --episodes episodes/test.json.gz [--per-split 1] [--threads 1]``

With ``--episodes``: the evaluated agent itself (``python -m rnr_viz.eval --agent rnr``: shipped autoencoder, nav F_loc,
F_stop, keypoint + direct last mile; noise off, so no tracking) on the first ``--per-split`` episodes of every split,
each to its end; every ``act`` call is timed (rendering excluded). This is the step rate the evaluation runs at.

Without it, runs the agent (shipped weights when present, else random init; an untrained F_loc as the latent score, so its cost
is counted; an untrained F_stop computed every step with its gate held closed, so the run explores and the last mile
is not timed here) for ``--steps`` steps from a random start with noise off and reports the median per-module
time and the agent's step rate (rendering excluded). Target: >= 10 Hz (issue 5).
"""

import argparse
import statistics
import time

import numpy as np
import torch

from rnr_viz.benchmarks.common import format_table, save_results


def main(argv: list[str] | None = None) -> dict:
    from rnr_viz.benchmarks.mapping_speed import load_model
    from rnr_viz.model.localizer import Localizer
    from rnr_viz.model.stopper import Stopper
    from rnr_viz.navigation.agent import NavAgentConfig, RNRNavAgent
    from rnr_viz.navigation.parts import latent_score_from_localizer, stop_prob_from_stopper
    from rnr_viz.scene.mesh_io import load_scene
    from rnr_viz.scene.simulator import SimConfig, Simulator
    from rnr_viz.tasks.episodes import make_episode

    ap = argparse.ArgumentParser(prog="python -m rnr_viz.bench agent_step")
    ap.add_argument("--scene", default="scenes/apartment_a.glb")
    ap.add_argument("--steps", type=int, default=120)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--episodes", default=None,
                    help="episode file: time the evaluated agent on its episodes instead of one scripted run")
    ap.add_argument("--per-split", type=int, default=1, help="with --episodes: episodes per split")
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)
    if args.episodes is not None:
        timings, episodes = _episode_timings(args.episodes, args.per_split)
        rows, total = _summarise(timings)
        table = format_table(rows) + "\n" + format_table([total]) + f"\n{len(episodes)} episodes: {', '.join(episodes)}"
        save_results("agent_step_episodes", {**vars(args), "agent": "rnr (python -m rnr_viz.eval --agent rnr)"},
                     {"modules": rows, "total": total, "episodes": episodes}, table)
        return {"modules": rows, "total": total}
    model, weights = load_model()
    sim = Simulator(load_scene(args.scene), SimConfig(seed=args.seed))
    rng = np.random.default_rng(args.seed)
    start, goal = sim.sample_navigable_pose(rng, 0.5), sim.sample_navigable_pose(rng, 0.5)
    ep = make_episode("bench", args.scene, start, goal, 0.0, max(1.5, sim.geodesic_distance(start.xz, goal.xz)))
    f_stop = stop_prob_from_stopper(Stopper().eval())

    def closed_gate(m, pose, q) -> float:
        f_stop(m, pose, q)  # timed like the real one, but the gate stays closed so the run keeps exploring
        return 0.0

    agent = RNRNavAgent(model, NavAgentConfig(), latent_score_fn=latent_score_from_localizer(Localizer().eval()),
                        stop_prob_fn=closed_gate)
    obs = sim.reset(start)
    agent.reset(ep, *sim.observe(goal))
    timings: list[dict[str, float]] = []
    wall = []
    for _ in range(args.steps):
        t0 = time.perf_counter()
        action = agent.act(obs)
        wall.append((time.perf_counter() - t0) * 1e3)
        timings.append(dict(agent.view.timings_ms))
        if int(action) == 0:
            break
        obs = sim.step(action)
    for t, w in zip(timings, wall):
        t["total"] = w  # the wall time around act (the agent's own "total" leaves out the call itself)
    rows, total = _summarise(timings)
    table = format_table(rows) + "\n" + format_table([total])
    save_results("agent_step", {**vars(args), "weights": weights, "latent": "untrained F_loc (timing only)",
                                "stopper": "untrained F_stop (timing only)"}, {"modules": rows, "total": total}, table)
    return {"modules": rows, "total": total}


def _summarise(timings: list[dict[str, float]]) -> tuple[list[dict], dict]:
    """Per-module rows (median / mean over all steps, median when run, runs) and the step totals from the
    agents' per-step ``timings_ms`` (its ``total`` is the step's time)."""
    keys = sorted({k for t in timings for k in t})
    rows = []
    for k in keys:
        vals = [t.get(k, 0.0) for t in timings]
        ran = [t[k] for t in timings if k in t]
        rows.append({"module": k, "median_ms_all_steps": statistics.median(vals), "mean_ms_all_steps": float(np.mean(vals)),
                     "median_ms_when_run": statistics.median(ran), "runs": len(ran)})
    wall = [t["total"] for t in timings]
    total = {"steps": len(wall), "median_ms": statistics.median(wall), "mean_ms": float(np.mean(wall)),
             "p90_ms": float(np.percentile(wall, 90)), "hz_median": 1e3 / statistics.median(wall),
             "hz_mean": 1e3 / float(np.mean(wall))}
    return rows, total


def _episode_timings(episode_file: str, per_split: int) -> tuple[list[dict[str, float]], list[str]]:
    """The evaluated rnr agent's per-step timings on the first ``per_split`` episodes of each split (noise off)."""
    from rnr_viz.eval import EvalConfig, SimulatorPool, first_per_split, prepare_episode
    from rnr_viz.tasks.episodes import load_episodes
    from rnr_viz.tasks.runner import default_measures, step_episode

    cfg = EvalConfig(agent="rnr", episodes=episode_file)
    episodes = first_per_split(load_episodes(episode_file), per_split)
    pool = SimulatorPool(cfg)
    timings: list[dict[str, float]] = []
    for episode in episodes:
        sim, agent = prepare_episode(episode, cfg, pool)
        for _ in step_episode(sim, agent, episode, default_measures(cfg.max_steps), cfg.max_steps):
            timings.append(dict(agent.view.timings_ms))
    return timings, [e.episode_id for e in episodes]
