"""Navigation metrics as small Measure classes (habitat-lab's ``Measure`` reset / update / value pattern).

The image-goal protocol of RNR-Map / NRNS (``shared/notes/benchmark-protocol.md``): success under the NRNS rule and
under the Habitat rule, SPL (Anderson et al. 2018, "On Evaluation of Embodied Navigation Agents",
arXiv:1807.06757), soft-SPL, distance to goal and path length. Dependencies are constructor arguments, and a
:class:`Measurements` list resets and updates its measures in the order they were built, so a measure always sees
its dependencies' values for the current step. Distances are metres on the floor plane; the goal is the episode's
goal *position* (the goal pose's x, z).
"""

import math
from collections.abc import Iterable
from typing import Protocol

import numpy as np

from rnr_viz.conventions import MAX_EPISODE_STEPS, SUCCESS_DISTANCE
from rnr_viz.scene.types import Action
from rnr_viz.tasks.episodes import Episode


class Measure(Protocol):
    """A metric updated once per action: ``reset`` at episode start, ``update`` after each action, then ``value``."""

    name: str

    def reset(self, episode: Episode, sim) -> None: ...

    def update(self, sim, action: Action) -> None: ...

    @property
    def value(self) -> float: ...


class _Base:
    """Call-order bookkeeping shared by the measures (habitat's "update before reset" assert)."""

    name = "measure"

    def __init__(self) -> None:
        self._value: float | None = None

    @property
    def value(self) -> float:
        if self._value is None:
            raise RuntimeError(f"measure {self.name!r}: value read before reset")
        return self._value

    def _check(self) -> None:
        if self._value is None:
            raise RuntimeError(f"measure {self.name!r}: update before reset")


class DistanceToGoal(_Base):
    """Distance from the agent's ground-truth position to the goal position, metres.

    ``geodesic=True``: shortest navigable path length on the navigability grid (fast marching field to the goal,
    computed once per episode, looked up bilinearly); ``geodesic=False``: Euclidean distance on the floor plane.
    """

    def __init__(self, geodesic: bool = True) -> None:
        super().__init__()
        self.geodesic = geodesic
        self.name = "distance_to_goal" if geodesic else "euclidean_distance_to_goal"
        self._goal = np.zeros(2)
        self._field: np.ndarray | None = None
        self._grid = None
        self.initial: float = math.nan
        """Distance at reset (soft-SPL's d_0), metres."""

    def reset(self, episode: Episode, sim) -> None:
        self._goal = episode.goal.xz
        if self.geodesic:
            from rnr_viz.scene.navigability import geodesic_distance_field

            self._grid = sim.nav_grid
            self._field = geodesic_distance_field(self._grid, self._goal)
        self._value = self._measure(sim)
        self.initial = self._value

    def _measure(self, sim) -> float:
        xz = sim.pose.xz
        if not self.geodesic:
            return float(np.linalg.norm(xz - self._goal))
        from rnr_viz.navigation.shortest_path import field_value

        return field_value(self._grid, self._field, xz)

    def update(self, sim, action: Action) -> None:
        self._check()
        self._value = self._measure(sim)


class MinDistanceToGoal(_Base):
    """Closest the agent came to the goal so far, metres (the minimum of a :class:`DistanceToGoal` over the
    episode, start included): tells a timeout that never got near its goal from one that passed it."""

    def __init__(self, distance: DistanceToGoal) -> None:
        super().__init__()
        self.distance = distance
        self.name = "min_" + distance.name

    def reset(self, episode: Episode, sim) -> None:
        self._value = self.distance.value

    def update(self, sim, action: Action) -> None:
        self._check()
        self._value = min(self._value, self.distance.value)


class PathLength(_Base):
    """Summed length of the ground-truth positions' displacements, metres (SPL's p: what the agent actually moved)."""

    name = "path_length"

    def reset(self, episode: Episode, sim) -> None:
        self._last = sim.pose.xz
        self._value = 0.0

    def update(self, sim, action: Action) -> None:
        self._check()
        xz = sim.pose.xz
        self._value += float(np.linalg.norm(xz - self._last))
        self._last = xz


class StepCount(_Base):
    """Number of actions taken so far, STOP included."""

    name = "steps"

    def reset(self, episode: Episode, sim) -> None:
        self._value = 0.0

    def update(self, sim, action: Action) -> None:
        self._check()
        self._value += 1.0


class SuccessNRNS(_Base):
    """NRNS success (Hahn et al. 2021, ``evaluate_episode``): 1 if the Euclidean distance to the goal is <= 1.0 m
    and fewer than ``max_steps`` (500) actions were taken, else 0. No STOP is required; the value is the one the
    episode would get if it ended now.

    Args:
        euclidean: a :class:`DistanceToGoal` with ``geodesic=False``.
        steps: a :class:`StepCount`.
        radius: success radius, metres.
        max_steps: the step limit.
    """

    name = "success_nrns"

    def __init__(self, euclidean: DistanceToGoal, steps: StepCount, radius: float = SUCCESS_DISTANCE,
                 max_steps: int = MAX_EPISODE_STEPS) -> None:
        super().__init__()
        if euclidean.geodesic:
            raise ValueError("SuccessNRNS needs a Euclidean DistanceToGoal (geodesic=False)")
        self.euclidean, self.steps, self.radius, self.max_steps = euclidean, steps, radius, max_steps

    def _compute(self) -> float:
        return float(self.euclidean.value <= self.radius and self.steps.value < self.max_steps)

    def reset(self, episode: Episode, sim) -> None:
        self._value = self._compute()

    def update(self, sim, action: Action) -> None:
        self._check()
        self._value = self._compute()


class SuccessHabitat(_Base):
    """Habitat success (habitat-lab ``Success``): 1 if the last action was STOP and the geodesic distance to the goal
    is below 1.0 m, else 0.

    Args:
        geodesic: a :class:`DistanceToGoal` with ``geodesic=True``.
        radius: success radius, metres.
    """

    name = "success_habitat"

    def __init__(self, geodesic: DistanceToGoal, radius: float = SUCCESS_DISTANCE) -> None:
        super().__init__()
        if not geodesic.geodesic:
            raise ValueError("SuccessHabitat needs a geodesic DistanceToGoal (geodesic=True)")
        self.geodesic, self.radius = geodesic, radius

    def reset(self, episode: Episode, sim) -> None:
        self._value = 0.0

    def update(self, sim, action: Action) -> None:
        self._check()
        self._value = float(action == Action.STOP and self.geodesic.value < self.radius)


class SPL(_Base):
    """Success weighted by Path Length (Anderson et al. 2018, arXiv:1807.06757, Eq. 1 for one episode):
    ``S * l / max(l, p)`` with S the success measure's value, l the episode's geodesic start-goal distance
    (``episode.geodesic_distance``, metres) and p the path length measure's value (metres). In [0, 1].
    """

    def __init__(self, success: _Base, path_length: PathLength, name: str | None = None) -> None:
        super().__init__()
        self.success, self.path_length = success, path_length
        self.name = name or f"spl_{success.name.removeprefix('success_')}"
        self._l = 0.0

    def _compute(self) -> float:
        p = self.path_length.value
        denom = max(self._l, p)
        return self.success.value * self._l / denom if denom > 0 else self.success.value

    def reset(self, episode: Episode, sim) -> None:
        self._l = float(episode.geodesic_distance)
        self._value = self._compute()

    def update(self, sim, action: Action) -> None:
        self._check()
        self._value = self._compute()


class SoftSPL(SPL):
    """Soft-SPL (habitat-lab ``SoftSPL``): SPL with success replaced by progress ``max(0, 1 - d_T / d_0)``,
    d_T the current and d_0 the initial geodesic distance to the goal (metres). In [0, 1].

    Args:
        geodesic: a :class:`DistanceToGoal` with ``geodesic=True``.
        path_length: a :class:`PathLength`.
    """

    def __init__(self, geodesic: DistanceToGoal, path_length: PathLength) -> None:
        _Base.__init__(self)
        self.geodesic, self.path_length = geodesic, path_length
        self.name = "soft_spl"
        self._l = 0.0

    def _compute(self) -> float:
        d0, dt = self.geodesic.initial, self.geodesic.value
        progress = max(0.0, 1.0 - dt / d0) if d0 > 0 else 1.0
        denom = max(self._l, self.path_length.value)
        return progress * self._l / denom if denom > 0 else progress


class Measurements:
    """An ordered list of measures, reset and updated in the order given (dependencies first)."""

    def __init__(self, measures: Iterable[Measure]) -> None:
        self.measures = list(measures)
        names = [m.name for m in self.measures]
        if len(set(names)) != len(names):
            raise ValueError(f"duplicate measure names: {names}")

    def reset(self, episode: Episode, sim) -> None:
        for m in self.measures:
            m.reset(episode, sim)

    def update(self, sim, action: Action) -> None:
        for m in self.measures:
            m.update(sim, action)

    def values(self) -> dict[str, float]:
        """Current value of every measure, by name."""
        return {m.name: m.value for m in self.measures}

    def __getitem__(self, name: str) -> Measure:
        for m in self.measures:
            if m.name == name:
                return m
        raise KeyError(f"no measure {name!r}; have {[m.name for m in self.measures]}")


def default_measures(max_steps: int = MAX_EPISODE_STEPS, radius: float = SUCCESS_DISTANCE) -> Measurements:
    """The protocol's measures: geodesic and Euclidean distance to goal, path length, steps, both successes, their
    SPLs, soft-SPL and the closest Euclidean approach (names: distance_to_goal, euclidean_distance_to_goal,
    path_length, steps, success_nrns, success_habitat, spl_nrns, spl_habitat, soft_spl,
    min_euclidean_distance_to_goal)."""
    geo, euc, length, steps = DistanceToGoal(True), DistanceToGoal(False), PathLength(), StepCount()
    s_nrns = SuccessNRNS(euc, steps, radius, max_steps)
    s_hab = SuccessHabitat(geo, radius)
    return Measurements([geo, euc, length, steps, s_nrns, s_hab, SPL(s_nrns, length), SPL(s_hab, length),
                         SoftSPL(geo, length), MinDistanceToGoal(euc)])
