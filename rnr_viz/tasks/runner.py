"""The one episode loop (habitat-lab ``Benchmark.local_evaluate``), shared by the headless evaluation and the app.

:func:`step_episode` is a generator that yields a :class:`StepRecord` after each action; the viser app advances it
one tick at a time and :func:`run_episode` exhausts it. :func:`evaluate` and :func:`results_table` aggregate
:class:`EpisodeResult` rows per NRNS split, with 95% Wilson score intervals on success rates.
"""

import math
import time
from collections.abc import Iterable, Iterator
from dataclasses import asdict, dataclass

from rnr_viz.conventions import MAX_EPISODE_STEPS
from rnr_viz.scene.types import Action, Observation
from rnr_viz.tasks.agents import Agent
from rnr_viz.tasks.episodes import DIFFICULTIES, PATH_TYPES, SPLITS, Episode
from rnr_viz.tasks.measures import Measurements, default_measures


@dataclass(frozen=True)
class StepRecord:
    """What one tick of the loop produced."""

    step: int
    """Actions taken so far, this one included (1-based)."""
    action: Action
    obs: Observation
    """Observation after the action (the previous one again for STOP, which does not move the agent)."""
    measures: dict[str, float]
    """Every measure's value after this action."""
    done: bool
    """True on the last record (STOP, or the step limit reached)."""


@dataclass(frozen=True)
class EpisodeResult:
    """One evaluated episode (distances in metres, time in seconds)."""

    episode_id: str
    scene_id: str
    split: str
    path_type: str
    difficulty: str
    success_nrns: float
    success_habitat: float
    spl_nrns: float
    spl_habitat: float
    soft_spl: float
    final_distance: float
    """Geodesic distance to the goal at the end."""
    final_euclidean: float
    path_length: float
    geodesic_distance: float
    """The episode's start-goal geodesic distance (SPL's l)."""
    steps: int
    stopped: bool
    """Whether the agent called STOP (else it hit the step limit)."""
    seconds: float
    min_euclidean: float = math.nan
    """Closest Euclidean approach to the goal during the episode (NaN in rows written before the field existed)."""


def step_episode(sim, agent: Agent, episode: Episode, measures: Measurements,
                 max_steps: int = MAX_EPISODE_STEPS) -> Iterator[StepRecord]:
    """Run ``agent`` on ``episode`` in ``sim``, yielding one :class:`StepRecord` per action.

    Reset order: the simulator at the episode start, the goal view rendered at ``episode.goal``
    (``sim.observe``), the agent, then the measures. The loop ends after STOP or ``max_steps`` actions.
    """
    if max_steps < 1:
        raise ValueError(f"max_steps must be >= 1, got {max_steps}")
    obs = sim.reset(episode.start)
    goal_rgb, goal_depth = sim.observe(episode.goal)
    agent.reset(episode, goal_rgb, goal_depth)
    measures.reset(episode, sim)
    for step in range(1, max_steps + 1):
        action = Action(agent.act(obs))
        if action != Action.STOP:
            obs = sim.step(action)
        measures.update(sim, action)
        done = action == Action.STOP or step == max_steps
        yield StepRecord(step, action, obs, measures.values(), done)
        if done:
            return


def run_episode(sim, agent: Agent, episode: Episode, measures: Measurements | None = None,
                max_steps: int = MAX_EPISODE_STEPS) -> EpisodeResult:
    """Exhaust :func:`step_episode` and summarise the episode (the protocol's measures by default)."""
    measures = measures or default_measures(max_steps=max_steps)
    t0 = time.perf_counter()
    last: StepRecord | None = None
    for last in step_episode(sim, agent, episode, measures, max_steps):
        pass
    assert last is not None
    v = last.measures
    return EpisodeResult(
        episode_id=episode.episode_id, scene_id=episode.scene_id, split=episode.split, path_type=episode.path_type,
        difficulty=episode.difficulty, success_nrns=v["success_nrns"], success_habitat=v["success_habitat"],
        spl_nrns=v["spl_nrns"], spl_habitat=v["spl_habitat"], soft_spl=v["soft_spl"],
        final_distance=v["distance_to_goal"], final_euclidean=v["euclidean_distance_to_goal"],
        path_length=v["path_length"], geodesic_distance=episode.geodesic_distance, steps=last.step,
        stopped=last.action == Action.STOP, seconds=time.perf_counter() - t0,
        min_euclidean=v.get("min_euclidean_distance_to_goal", math.nan),
    )


def wilson_interval(successes: float, n: int, z: float = 1.959964) -> tuple[float, float]:
    """95% Wilson score interval (lo, hi) for a binomial proportion; (0, 1) when n = 0."""
    if n == 0:
        return 0.0, 1.0
    p = successes / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return max(0.0, centre - half), min(1.0, centre + half)


def _summary(rows: list[EpisodeResult]) -> dict[str, float]:
    n = len(rows)
    out: dict[str, float] = {"n": n}
    mean = lambda xs: sum(xs) / n if n else math.nan  # noqa: E731
    for rule in ("nrns", "habitat"):
        s = sum(getattr(r, f"success_{rule}") for r in rows)
        lo, hi = wilson_interval(s, n)
        out |= {f"sr_{rule}": mean([getattr(r, f"success_{rule}") for r in rows]), f"sr_{rule}_lo": lo,
                f"sr_{rule}_hi": hi, f"spl_{rule}": mean([getattr(r, f"spl_{rule}") for r in rows])}
    out |= {"soft_spl": mean([r.soft_spl for r in rows]), "final_distance": mean([r.final_distance for r in rows]),
            "path_length": mean([r.path_length for r in rows]), "steps": mean([r.steps for r in rows]),
            "seconds": mean([r.seconds for r in rows])}
    return out


def evaluate(results: Iterable[EpisodeResult]) -> dict[str, dict[str, float]]:
    """Per-group summaries: the six splits, ``straight_overall``, ``curved_overall`` and ``overall``.

    Each summary has n, sr_nrns (+ _lo, _hi: 95% Wilson), spl_nrns, sr_habitat (+ interval), spl_habitat, soft_spl,
    and the means of final_distance (m), path_length (m), steps and seconds.
    """
    rows = list(results)
    groups: dict[str, list[EpisodeResult]] = {s: [r for r in rows if r.split == s] for s in SPLITS}
    for p in PATH_TYPES:
        groups[f"{p}_overall"] = [r for r in rows if r.path_type == p]
    groups["overall"] = rows
    return {name: _summary(g) for name, g in groups.items()}


def _pct(x: float) -> str:
    return "-" if math.isnan(x) else f"{100 * x:.1f}"


def _sr_cell(s: dict[str, float], rule: str) -> str:
    """"SR [lo, hi]" in percent, "-" for an empty group."""
    if s["n"] == 0:
        return "-"
    return f"{_pct(s[f'sr_{rule}'])} [{_pct(s[f'sr_{rule}_lo'])}, {_pct(s[f'sr_{rule}_hi'])}]"


def results_table(results: Iterable[EpisodeResult]) -> str:
    """A text table, one row per split and per path-type overall: n, SR with 95% interval and SPL under both rules
    (percent), soft-SPL (percent) and mean final geodesic distance (m)."""
    summary = evaluate(results)
    order = [f"{p}_{d}" for p in PATH_TYPES for d in DIFFICULTIES] + [f"{p}_overall" for p in PATH_TYPES] + ["overall"]
    rows = []
    for name in order:
        s = summary[name]
        rows.append({
            "split": name, "n": int(s["n"]),
            "SR nrns [95% CI]": _sr_cell(s, "nrns"),
            "SPL nrns": _pct(s["spl_nrns"]),
            "SR habitat [95% CI]": _sr_cell(s, "habitat"),
            "SPL habitat": _pct(s["spl_habitat"]), "soft-SPL": _pct(s["soft_spl"]),
            "final dist m": "-" if math.isnan(s["final_distance"]) else f"{s['final_distance']:.2f}",
        })
    return format_table(rows)


def format_table(rows: list[dict[str, object]]) -> str:
    """A plain-text table of dict rows with string-formatted cells (tasks must not import the benchmarks layer)."""
    if not rows:
        return "(no rows)"
    columns = list(rows[0].keys())
    cells = [[str(r.get(c, "")) for c in columns] for r in rows]
    widths = [max(len(c), *(len(row[i]) for row in cells)) for i, c in enumerate(columns)]
    line = lambda vals: "| " + " | ".join(v.ljust(w) for v, w in zip(vals, widths)) + " |"  # noqa: E731
    sep = "|" + "|".join("-" * (w + 2) for w in widths) + "|"
    return "\n".join([line(columns), sep, *(line(r) for r in cells)])


def result_to_dict(r: EpisodeResult) -> dict:
    """A JSON-ready dict of one result."""
    return asdict(r)
