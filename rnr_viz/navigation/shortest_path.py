"""A greedy shortest-path follower on the geodesic distance field (Habitat's ``ShortestPathFollower`` analogue).

It drives the discrete action space (MOVE_FORWARD 0.25 m, TURN 10 deg) along the steepest descent of the fast-marching
distance field to a goal point. It is the privileged expert behind episode generation (NRNS rule 3: the goal pose is
this follower's final pose) and behind the oracle agent; it is not part of RNR-Map itself.

Direction rule: among the navigable cells within ``lookahead`` metres that the agent can see in a straight navigable
line, the one with the lowest geodesic distance to the goal gives the heading (a look-ahead "carrot" instead of the
local gradient, which zig-zags on a 5 cm grid). When the goal point itself is in sight it is the carrot.
Action rule: STOP when the geodesic distance is below ``goal_radius`` or below half a forward step (from there no
forward step can get closer: it overshoots). Otherwise turn towards the carrot while the heading error exceeds half a
turn; once aligned, MOVE_FORWARD (the simulator slides along walls). Within one step of the goal, MOVE_FORWARD only if
the predicted landing point (the last navigable point of the forward segment) is closer by ``min_progress``, else
STOP. Carrots are first sought along segments that keep ``corner_clearance`` from obstacles, so the agent does not
scrape round corners. Two guards make it loop-free: a left-right-left turn pattern is broken by a forward step, and
after ``max_stuck`` forward steps in a row that did not move the agent it STOPs.
"""

import math
from dataclasses import dataclass

import numpy as np
from jaxtyping import Float

from rnr_viz.conventions import FORWARD_STEP, TURN_ANGLE
from rnr_viz.geometry.transforms import Pose2D, wrap_angle
from rnr_viz.scene.types import Action


def _grid_coords(grid, xz: Float[np.ndarray, "2"]) -> tuple[float, float]:
    """Continuous (row, col) of a world point, with cell centres at integers (``row = (z - oz) / res - 0.5``)."""
    ox, oz = float(grid.origin_xz[0]), float(grid.origin_xz[1])
    return (float(xz[1]) - oz) / grid.res - 0.5, (float(xz[0]) - ox) / grid.res - 0.5


def field_value(grid, field: Float[np.ndarray, "R C"], xz: Float[np.ndarray, "2"]) -> float:
    """A distance field's value (metres) at a world (x, z).

    Bilinear between the four surrounding cell centres when all are finite; otherwise (next to walls) the best
    ``field[c] + |xz - centre(c)|`` over the 3 x 3 cells around the point, the same rule as
    ``scene.navigability.geodesic_distance``.

    Args:
        grid: the ``NavGrid`` the field lives on (``origin_xz``, ``res``).
        field: (R, C) geodesic distances in metres, +inf where unreachable.
        xz: world position (x, z), metres.

    Returns:
        The distance in metres; +inf when no cell around the point is finite.
    """
    r, c = _grid_coords(grid, xz)
    r0, c0 = math.floor(r), math.floor(c)
    rows, cols = field.shape
    if 0 <= r0 < rows - 1 and 0 <= c0 < cols - 1:
        block = field[r0 : r0 + 2, c0 : c0 + 2]
        if np.isfinite(block).all():
            fr, fc = r - r0, c - c0
            top = float(block[0, 0]) * (1 - fc) + float(block[0, 1]) * fc
            bottom = float(block[1, 0]) * (1 - fc) + float(block[1, 1]) * fc
            return top * (1 - fr) + bottom * fr
    ox, oz = float(grid.origin_xz[0]), float(grid.origin_xz[1])
    rc, cc = math.floor(r + 0.5), math.floor(c + 0.5)
    best = math.inf
    for rr in (rc - 1, rc, rc + 1):
        for ci in (cc - 1, cc, cc + 1):
            if 0 <= rr < rows and 0 <= ci < cols and math.isfinite(field[rr, ci]):
                d = math.hypot(float(xz[0]) - (ox + (ci + 0.5) * grid.res), float(xz[1]) - (oz + (rr + 0.5) * grid.res))
                best = min(best, float(field[rr, ci]) + d)
    return best


def is_navigable_xz(grid, xz: Float[np.ndarray, "2"]) -> bool:
    """Whether the grid cell containing world (x, z) is navigable (False outside the grid)."""
    return grid.is_navigable_xz(float(xz[0]), float(xz[1]))


def segment_is_free(grid, a_xz: Float[np.ndarray, "2"], b_xz: Float[np.ndarray, "2"],
                    min_clearance: float = 0.0) -> bool:
    """True when every point of segment a-b (sampled at half a cell) is navigable with clearance >= ``min_clearance``
    metres."""
    a, b = np.asarray(a_xz, float), np.asarray(b_xz, float)
    n = max(2, int(math.ceil(np.linalg.norm(b - a) / (0.5 * grid.res))) + 1)
    pts = a + np.linspace(0.0, 1.0, n)[:, None] * (b - a)
    if not all(grid.is_navigable_xz(float(p[0]), float(p[1])) for p in pts):
        return False
    return min_clearance <= 0.0 or bool(np.all(grid.clearance_at(pts) >= min_clearance))


def last_free_point(grid, a_xz: Float[np.ndarray, "2"], b_xz: Float[np.ndarray, "2"]) -> np.ndarray:
    """The farthest point of segment a-b (sampled at half a cell) reachable from a without leaving the navigable set."""
    a, b = np.asarray(a_xz, float), np.asarray(b_xz, float)
    n = max(2, int(math.ceil(np.linalg.norm(b - a) / (0.5 * grid.res))) + 1)
    last = a
    for t in np.linspace(0.0, 1.0, n)[1:]:
        p = a + t * (b - a)
        if not is_navigable_xz(grid, p):
            break
        last = p
    return last


def yaw_towards(a_xz: Float[np.ndarray, "2"], b_xz: Float[np.ndarray, "2"]) -> float:
    """Yaw (radians) of an agent at a that looks at b (forward = (-sin yaw, -cos yaw))."""
    d = np.asarray(b_xz, float) - np.asarray(a_xz, float)
    return math.atan2(-d[0], -d[1])


@dataclass(frozen=True)
class FollowerConfig:
    """Parameters of :class:`ShortestPathFollower`."""

    goal_radius: float = 0.05
    """STOP when the geodesic distance to the goal is below this, metres."""
    forward_step: float = FORWARD_STEP
    """MOVE_FORWARD distance, metres."""
    turn_angle: float = TURN_ANGLE
    """TURN_LEFT / TURN_RIGHT angle, radians."""
    lookahead: float = 0.4
    """Radius of the carrot search, metres."""
    min_progress: float = 1e-3
    """Near the goal, a forward step must reduce the geodesic distance by at least this to be taken, metres."""
    corner_clearance: float = 0.2
    """Carrots are first searched along segments that keep at least min(this, current clearance) from obstacles,
    so the agent does not cut corners it would scrape along, metres."""
    max_stuck: int = 3
    """STOP after this many consecutive forward steps that moved the agent less than 1 cm."""


class ShortestPathFollower:
    """Greedy follower of the geodesic distance field to ``goal_xz`` (see the module docstring for the rules).

    Args:
        grid: a ``NavGrid`` (``navigable`` (R, C) bool, ``origin_xz``, ``res``).
        goal_xz: goal position (x, z) in the world frame, metres.
        cfg: follower parameters.
        field: optional precomputed (R, C) geodesic distance field to the goal (metres); computed with
            ``scene.navigability.geodesic_distance_field`` when None.

    Raises:
        ValueError: if the goal is unreachable (the field is +inf everywhere) or the field's shape is wrong.
    """

    def __init__(self, grid, goal_xz: Float[np.ndarray, "2"], cfg: FollowerConfig | None = None,
                 field: Float[np.ndarray, "R C"] | None = None) -> None:
        self.grid = grid
        self.goal_xz = np.asarray(goal_xz, dtype=np.float64).reshape(2)
        self.cfg = cfg or FollowerConfig()
        if field is None:
            from rnr_viz.scene.navigability import geodesic_distance_field

            field = geodesic_distance_field(grid, self.goal_xz)
        field = np.asarray(field)
        if field.shape != grid.navigable.shape:
            raise ValueError(f"field shape {field.shape} != navigable grid shape {grid.navigable.shape}")
        if not np.isfinite(field).any():
            raise ValueError(f"goal {self.goal_xz.tolist()} is unreachable: the distance field is +inf everywhere")
        self.field = field
        self._offsets = self._disk_offsets()
        self._history: list[Action] = []
        self._last_xz: np.ndarray | None = None
        self._stuck = 0

    def _disk_offsets(self) -> np.ndarray:
        """(K, 2) integer (drow, dcol) offsets of the cells within the look-ahead radius, centre excluded."""
        k = int(math.ceil(self.cfg.lookahead / self.grid.res))
        dr, dc = np.mgrid[-k : k + 1, -k : k + 1]
        keep = (dr**2 + dc**2 <= k * k) & ((dr != 0) | (dc != 0))
        return np.stack([dr[keep], dc[keep]], -1)

    def reset(self) -> None:
        """Forget the action history (call when the agent is teleported)."""
        self._history.clear()
        self._last_xz = None
        self._stuck = 0

    def distance(self, xz: Float[np.ndarray, "2"]) -> float:
        """Geodesic distance (metres) from world (x, z) to the goal, bilinear on the field; +inf if unreachable."""
        return field_value(self.grid, self.field, xz)

    def carrot(self, xz: Float[np.ndarray, "2"]) -> np.ndarray | None:
        """World (x, z) to head for: the visible look-ahead cell with the lowest distance (the goal if in sight)."""
        p = np.asarray(xz, float)
        if np.linalg.norm(self.goal_xz - p) <= self.cfg.lookahead and segment_is_free(self.grid, p, self.goal_xz):
            return self.goal_xz.copy()
        r, c = _grid_coords(self.grid, p)
        cells = np.rint([r, c]).astype(np.int64) + self._offsets
        rows, cols = self.field.shape
        inside = (cells[:, 0] >= 0) & (cells[:, 0] < rows) & (cells[:, 1] >= 0) & (cells[:, 1] < cols)
        cells = cells[inside]
        values = self.field[cells[:, 0], cells[:, 1]]
        ox, oz = float(self.grid.origin_xz[0]), float(self.grid.origin_xz[1])
        order = np.argsort(values, kind="stable")[:64]
        order = order[np.isfinite(values[order])]
        res = self.grid.res
        targets = np.stack([ox + (cells[order, 1] + 0.5) * res, oz + (cells[order, 0] + 0.5) * res], -1)
        margin = min(self.cfg.corner_clearance, float(self.grid.clearance_at(p)))
        for need in (margin, 0.0):
            for target in targets:
                if segment_is_free(self.grid, p, target, need):
                    return target
        return None

    def next_action(self, pose: Pose2D) -> Action:
        """The next action for an agent at ``pose`` (world frame). Deterministic given the call history."""
        action = self._decide(pose)
        self._history.append(action)
        self._last_xz = pose.xz.copy()
        return action

    def _decide(self, pose: Pose2D) -> Action:
        xz = pose.xz
        if self._last_xz is not None and self._history and self._history[-1] == Action.MOVE_FORWARD:
            moved = float(np.linalg.norm(xz - self._last_xz))
            self._stuck = self._stuck + 1 if moved < 0.01 else 0
            if self._stuck >= self.cfg.max_stuck:
                return Action.STOP
        d_here = self.distance(xz)
        # within half a step no forward move can get closer (it would overshoot): no action improves
        if d_here < max(self.cfg.goal_radius, 0.5 * self.cfg.forward_step) or not np.isfinite(d_here):
            return Action.STOP
        target = self.carrot(xz)
        if target is None:
            return Action.STOP
        err = wrap_angle(yaw_towards(xz, target) - pose.yaw)
        if abs(err) > 0.5 * self.cfg.turn_angle + 1e-9:
            turn = Action.TURN_LEFT if err > 0 else Action.TURN_RIGHT
            if not self._oscillating(turn):
                return turn
        if d_here > self.cfg.forward_step:
            return Action.MOVE_FORWARD  # far from the goal, aligned with the carrot: walk (the simulator slides)
        landing = last_free_point(self.grid, xz, xz + self.cfg.forward_step * pose.forward_xz())
        if self.distance(landing) < d_here - self.cfg.min_progress:
            return Action.MOVE_FORWARD
        return Action.STOP

    def _oscillating(self, turn: Action) -> bool:
        """True when ``turn`` would continue a left-right-left (or right-left-right) pattern."""
        h = self._history
        opposite = Action.TURN_RIGHT if turn == Action.TURN_LEFT else Action.TURN_LEFT
        return len(h) >= 2 and h[-1] == opposite and h[-2] == turn
