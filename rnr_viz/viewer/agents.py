"""Agents the viewer can run, and the adapter that reads an agent's internal state for display.

The viewer offers ``manual`` (the drive buttons choose each action) and every agent of :data:`rnr_viz.eval.AGENTS`
(``oracle``, ``random``, the RNR-Map agent ``rnr`` - the app's default - its ablations and ``frontier``) and nothing
else: agents are built through that one registry, with the simulator's noise setting, so the app and
``python -m rnr_viz.eval`` run the same objects.

Agent state shown by the viewer (RNR-Map's navigation agent, paper Sec. 4.2, exposes it as ``agent.view``, the
``rnr_viz.navigation.parts.AgentView`` dataclass). :func:`read_agent_view` reads these attributes, each optional:
``map_state`` (its RNR-Map: ``MapState`` or ``LatentMap``), ``heatmap`` ((Hm, Wm) latent-score heatmap over the map
cells), ``pose`` (estimated pose), ``nodes_xz`` ((N, 2)), ``edges`` ((E, 2) or pairs), ``scores`` ({"total": (N,)}),
``target_xz`` (the chosen target; the nearest node is marked chosen), ``path_xz`` ((P, 2)), ``stop_prob``,
``timings_ms``, ``occupancy`` (+ ``occupancy_cell``), ``mode`` and ``last_mile``. Positions and poses are in the
episode's **map frame** (anchored at the start pose), converted here with ``T_world_map``.

Timing: the view describes the agent after its latest ``act``, i.e. after it consumed the observation *before* the
action just simulated; :class:`~rnr_viz.viewer.session.Session` pairs the estimated pose with the right record.

Ablations (paper Table 3): the evaluation registry holds one agent per variant (``rnr``, ``rnr_no_latent``,
``rnr_no_track``); the viewer's two switches pick the variant (:func:`ablation_variant`).
"""

import pickle
from dataclasses import dataclass
from typing import Any

import numpy as np

from rnr_viz.geometry.transforms import Pose2D
from rnr_viz.scene.types import Action, Observation
from rnr_viz.tasks.agents import Agent
from rnr_viz.viewer.records import PlanView

MANUAL = "manual"
ABLATIONS: dict[str, str] = {"latent_score": "Latent score (graph node scoring from the RNR-Map)",
                             "tracking": "F_track (pose tracking on the RNR-Map)"}
"""Ablation switch names and their labels."""


class ManualAgent:
    """An agent whose next action is set from outside (the drive buttons) before each tick of the loop."""

    def __init__(self) -> None:
        self.pending: Action | None = None

    def reset(self, episode: Any, goal_rgb: np.ndarray, goal_depth: np.ndarray) -> None:
        """Nothing to reset (a pending action set before the loop's first tick is kept)."""

    def act(self, obs: Observation) -> Action:
        if self.pending is None:
            raise RuntimeError("ManualAgent.act called without a pending action")
        action, self.pending = self.pending, None
        return action


def agent_names() -> list[str]:
    """Names offered in the agent picker: manual first, then the evaluation registry (plus ``rnr`` if missing)."""
    from rnr_viz.eval import AGENTS

    names = [MANUAL, *AGENTS]
    return names if "rnr" in names else [*names, "rnr"]


def unavailable_reason(name: str) -> str | None:
    """Why agent ``name`` cannot run now (None when it can)."""
    from rnr_viz.eval import AGENTS

    if name == MANUAL or name in AGENTS:
        return None
    if name == "rnr":
        try:
            import rnr_viz.navigation.agent  # noqa: F401
        except ImportError as e:
            return f"the RNR-Map navigation agent is not available yet (rnr_viz.navigation.agent: {e})"
        return "rnr_viz.navigation.agent exists but is not registered in rnr_viz.eval.AGENTS (needs trained weights)"
    return f"unknown agent {name!r}; choose from {agent_names()}"


NOISE_DEPENDENT: frozenset[str] = frozenset({"rnr", "rnr_no_latent", "rnr_latent_only", "rnr_no_track", "frontier"})
"""Agents built differently with noise on (F_track runs only under noise): rebuilt when the noise switches change."""


def build_agent(name: str, sim: Any, seed: int, weights: Any = None) -> Agent:
    """A fresh agent by name (``manual`` or a key of ``rnr_viz.eval.AGENTS``), built for ``sim``'s noise setting.

    Args:
        name: agent name.
        sim: the simulator (its ``noise`` pair turns the navigation agent's F_track on).
        seed: seed of stochastic agents.
        weights: RNR-Map autoencoder checkpoint for agents that map themselves (None: their default).

    Raises:
        ValueError: with :func:`unavailable_reason` when the agent cannot be built.
    """
    reason = unavailable_reason(name)
    if reason is not None:
        raise ValueError(reason)
    if name == MANUAL:
        return ManualAgent()
    from rnr_viz.eval import AGENTS, EvalConfig

    try:
        noise = bool(any(getattr(sim, "noise", (False, False))))
        return AGENTS[name].make(sim, EvalConfig(agent=name, seed=seed, noise=noise, weights=weights))
    except (OSError, EOFError, pickle.UnpicklingError, ImportError, RuntimeError, ValueError, KeyError) as e:
        # e.g. weights not trained yet, or a checkpoint being rewritten by a training run
        raise ValueError(f"agent {name!r} could not be built: {e}") from e


ABLATION_VARIANTS: dict[tuple[bool, bool], str] = {(True, True): "rnr", (False, True): "rnr_no_latent",
                                                   (True, False): "rnr_no_track"}
"""(latent score on, F_track on) -> agent name in the evaluation registry."""


def supported_ablations(agent_name: str) -> dict[str, bool]:
    """The ablation switches of an agent by name, with their current state ({} when it has none)."""
    for (latent, track), name in ABLATION_VARIANTS.items():
        if name == agent_name:
            return {"latent_score": latent, "tracking": track}
    return {}


def ablation_variant(agent_name: str, switch: str, on: bool) -> str | None:
    """The agent name after flipping ``switch`` on ``agent_name`` (None: no such variant, e.g. both off)."""
    state = supported_ablations(agent_name)
    if not state or switch not in state:
        return None
    state[switch] = on
    return ABLATION_VARIANTS.get((state["latent_score"], state["tracking"]))


@dataclass(frozen=True)
class AgentViewData:
    """What the viewer took from an agent's ``view`` this step (world frame)."""

    latent_state: Any = None
    """The agent's own map (LatentMap or MapState), or None."""
    heatmap: np.ndarray | None = None
    est_pose: Pose2D | None = None
    plan: PlanView | None = None
    stop_prob: float | None = None
    timings_ms: dict[str, float] | None = None
    occupancy: np.ndarray | None = None
    """Occupancy grid of the agent (map frame, UNSEEN 0 / FREE 1 / OCCUPIED 2), if any."""
    occupancy_cell: float | None = None
    """Cell side of ``occupancy``, metres."""
    status: str | None = None
    """The agent's mode and last-mile state, e.g. "explore · last mile: 12 matches < 20"."""


def _first(view: Any, *names: str) -> Any:
    for n in names:
        v = getattr(view, n, None)
        if v is not None:
            return v
    return None


def _xz(a: Any, T: Pose2D) -> np.ndarray | None:
    if a is None:
        return None
    arr = np.asarray(a, dtype=np.float64).reshape(-1, 2)
    return T.apply(arr) if len(arr) else None


def _plan(view: Any, T: Pose2D) -> PlanView | None:
    nodes = _xz(_first(view, "nodes_xz", "graph_nodes"), T)
    path = _xz(_first(view, "path_xz", "path"), T)
    if nodes is None and path is None:
        return None
    edges = _first(view, "edges", "graph_edges")
    edges = None if edges is None or len(edges) == 0 else np.asarray(edges, np.int64).reshape(-1, 2)
    scores = _first(view, "scores", "node_scores")
    if isinstance(scores, dict):
        scores = scores.get("total")
    scores = None if scores is None else np.asarray(scores, np.float64)
    chosen = getattr(view, "chosen_node", None)
    target = _xz(getattr(view, "target_xz", None), T)
    if chosen is None and target is not None and nodes is not None:
        d = np.linalg.norm(nodes - target[0], axis=1)
        chosen = int(np.argmin(d)) if d.min() < 0.3 else None
    return PlanView(nodes, edges, scores, None if chosen is None else int(chosen), path)


def read_agent_view(agent: Any, T_world_map: Pose2D) -> AgentViewData | None:
    """Read the agent's ``view`` (see the module docstring; map frame -> world with ``T_world_map``)."""
    view = getattr(agent, "view", None)
    if callable(view):
        view = view()
    if view is None:
        return None
    est = _first(view, "pose", "estimated_pose")
    heat = getattr(view, "heatmap", None)
    stop = getattr(view, "stop_prob", None)
    timings = getattr(view, "timings_ms", None)
    occ = getattr(view, "occupancy", None)
    cell = getattr(view, "occupancy_cell", None)
    return AgentViewData(
        latent_state=_first(view, "map_state", "latent_map"),
        heatmap=None if heat is None else np.asarray(heat, np.float32),
        est_pose=None if est is None else T_world_map.compose(est), plan=_plan(view, T_world_map),
        stop_prob=None if stop is None else float(stop),
        timings_ms=None if not timings else {k: float(v) for k, v in dict(timings).items()},
        occupancy=None if occ is None else np.asarray(occ), occupancy_cell=None if cell is None else float(cell),
        status=_status(view))


def _status(view: Any) -> str | None:
    """``mode · last mile: ...`` from the view's ``mode`` / ``last_mile`` (None when it has neither)."""
    mode, lm = getattr(view, "mode", None), getattr(view, "last_mile", None)
    parts = [str(mode)] if mode else []
    if mode and mode != "idle" and hasattr(view, "stop_prob") and getattr(view, "stop_prob") is None:
        parts.append("F_stop off")  # it runs every step when present
    if lm and lm != "inactive":
        parts.append(f"last mile: {lm}")
    return " · ".join(parts) or None
