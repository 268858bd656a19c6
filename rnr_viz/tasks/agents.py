"""The agent interface of the image-goal task and two reference agents (habitat-lab ``Agent.reset / act``).

An agent receives the episode and its goal image at reset and then one observation per step; it returns an action.
:class:`OracleAgent` is privileged (it reads the ground-truth pose and the navigability grid) and bounds what the
episodes and metrics allow: with noise off it must succeed on nearly every episode. :class:`RandomAgent` is the
floor. RNR-Map's own agent (exploration, localization, stopper) implements the same protocol.
"""

from dataclasses import dataclass
from typing import Protocol

import numpy as np
from jaxtyping import Float, UInt8

from rnr_viz.navigation.shortest_path import FollowerConfig, ShortestPathFollower
from rnr_viz.scene.types import Action, Observation
from rnr_viz.tasks.episodes import Episode


class Agent(Protocol):
    """An image-goal navigation agent."""

    def reset(self, episode: Episode, goal_rgb: UInt8[np.ndarray, "H W 3"],
              goal_depth: Float[np.ndarray, "H W"]) -> None:
        """Start an episode: the goal is given as the RGB-D view from ``episode.goal``.

        A non-privileged agent may read only the goal images from ``episode`` (not its poses).
        """
        ...

    def act(self, obs: Observation) -> Action:
        """The next action given the latest observation (``obs.gt_pose`` is privileged)."""
        ...


@dataclass(frozen=True)
class OracleConfig:
    """Parameters of :class:`OracleAgent`."""

    stop_radius: float = 0.25
    """STOP once the geodesic distance to the goal position is below this, metres."""
    lookahead: float = 0.4
    """Follower carrot radius, metres."""


class OracleAgent:
    """Privileged shortest-path agent: follows the geodesic distance field to the goal position with the ground-truth
    pose and STOPs within ``stop_radius`` (or when no forward step gets closer).

    Args:
        sim: the simulator whose ``nav_grid`` defines the geodesics.
        cfg: oracle parameters.
    """

    def __init__(self, sim, cfg: OracleConfig | None = None) -> None:
        self.sim = sim
        self.cfg = cfg or OracleConfig()
        self._follower: ShortestPathFollower | None = None

    def reset(self, episode: Episode, goal_rgb: np.ndarray, goal_depth: np.ndarray) -> None:
        fcfg = FollowerConfig(goal_radius=self.cfg.stop_radius, lookahead=self.cfg.lookahead)
        self._follower = ShortestPathFollower(self.sim.nav_grid, episode.goal.xz, fcfg)

    def act(self, obs: Observation) -> Action:
        if self._follower is None:
            raise RuntimeError("OracleAgent.act called before reset")
        return self._follower.next_action(obs.gt_pose)


class GroundTruthStopper:
    """Diagnostic, the paper's "GT Stopper" ablation (supp. Table of navigation ablations): the wrapped agent
    navigates, but STOP comes from the privileged geodesic distance: STOP as soon as the true position is within
    ``radius`` of the goal; the agent's own STOP, never a success when the ground truth says far, becomes a turn (a
    false stop turns into a timeout). Its SR bounds what a perfect stopper would give this agent's exploration.

    Args:
        inner: the navigating agent.
        sim: the simulator (geodesics).
        radius: geodesic STOP radius, metres (inside the 1 m success radius of both rules).
    """

    def __init__(self, inner: Agent, sim, radius: float = 0.9) -> None:
        self.inner, self.sim, self.radius = inner, sim, float(radius)
        self._goal_xz: np.ndarray | None = None

    def reset(self, episode: Episode, goal_rgb: UInt8[np.ndarray, "H W 3"],
              goal_depth: Float[np.ndarray, "H W"]) -> None:
        self._goal_xz = np.asarray(episode.goal.xz, dtype=np.float64)
        self.inner.reset(episode, goal_rgb, goal_depth)

    def act(self, obs: Observation) -> Action:
        if self._goal_xz is None:
            raise RuntimeError("GroundTruthStopper.act called before reset")
        if self.sim.geodesic_distance(obs.gt_pose.xz, self._goal_xz) <= self.radius:
            return Action.STOP
        a = self.inner.act(obs)
        return Action.TURN_LEFT if a == Action.STOP else a

    def __getattr__(self, name: str):  # the inner agent's view, timings, ... for the UI and the runner
        return getattr(self.inner, name)


@dataclass(frozen=True)
class RandomConfig:
    """Parameters of :class:`RandomAgent`."""

    p_forward: float = 0.6
    """Probability of MOVE_FORWARD among the moves; the rest is split evenly between TURN_LEFT and TURN_RIGHT."""
    p_stop: float = 0.01
    """Probability of STOP at each step (0.01: about 100 steps per episode on average), so both success rules can
    count a lucky stop; 0 gives a walk that always runs to the step limit."""
    seed: int = 0
    """Seed of the agent's generator (re-seeded per episode from (seed, episode_id))."""


class RandomAgent:
    """Random walk: STOP with probability ``p_stop``, else MOVE_FORWARD with probability 0.6 and TURN_LEFT /
    TURN_RIGHT 0.2 each.

    With ``p_stop = 0`` it never stops, so every episode runs to the step limit and both success rules give 0 by
    construction (NRNS requires fewer than 500 steps). The action stream of an episode depends only on ``seed`` and
    the episode id.
    """

    def __init__(self, cfg: RandomConfig | None = None) -> None:
        self.cfg = cfg or RandomConfig()
        if not 0.0 <= self.cfg.p_stop <= 1.0:
            raise ValueError(f"p_stop must be in [0, 1], got {self.cfg.p_stop}")
        if not 0.0 <= self.cfg.p_forward <= 1.0:
            raise ValueError(f"p_forward must be in [0, 1], got {self.cfg.p_forward}")
        self._rng: np.random.Generator | None = None

    def reset(self, episode: Episode, goal_rgb: np.ndarray, goal_depth: np.ndarray) -> None:
        key = [self.cfg.seed, *episode.episode_id.encode()]
        self._rng = np.random.default_rng(key)

    def act(self, obs: Observation) -> Action:
        if self._rng is None:
            raise RuntimeError("RandomAgent.act called before reset")
        if self.cfg.p_stop > 0 and self._rng.random() < self.cfg.p_stop:
            return Action.STOP
        p = self.cfg.p_forward
        choice = self._rng.choice(3, p=[p, (1 - p) / 2, (1 - p) / 2])
        return (Action.MOVE_FORWARD, Action.TURN_LEFT, Action.TURN_RIGHT)[int(choice)]
