"""Point navigation (RNR-Map supp. "Point Navigation Module"): the collision-free shortest path by fast marching
(scikit-fmm) on the inflated occupancy map, and a path follower for the discrete actions.

Traversability (our choice): free **and unseen** cells are traversable (optimistic planning through the unknown, as
in Active Neural SLAM), occupied cells inflated by ``inflate_radius`` are not. Speeds: 1 on free cells, ``unseen_speed``
on unseen cells, lowered linearly to ``min_wall_speed`` within ``wall_margin`` of the inflated obstacles so paths
keep off walls. Path extraction: steepest descent over the 8 neighbours of the arrival-time field, then string
pulling (greedy farthest line of sight). Following: turn towards the farthest path point within ``lookahead`` that
is in straight line of sight, MOVE_FORWARD once the heading error is below half a turn and the forward step is free.
"""

import math
from dataclasses import dataclass

import numpy as np
import skfmm
from jaxtyping import Bool, Float
from scipy import ndimage

from rnr_viz.conventions import AGENT_RADIUS, FORWARD_STEP, TURN_ANGLE
from rnr_viz.geometry.transforms import wrap_angle
from rnr_viz.navigation.occupancy import OCCUPIED, UNSEEN
from rnr_viz.scene.types import Action

_SQRT2 = math.sqrt(2.0)
_NEIGHBOURS = [(-1, -1, _SQRT2), (-1, 0, 1.0), (-1, 1, _SQRT2), (0, -1, 1.0), (0, 1, 1.0), (1, -1, _SQRT2),
               (1, 0, 1.0), (1, 1, _SQRT2)]


@dataclass(frozen=True)
class PlannerConfig:
    """Planning and following parameters."""

    inflate_radius: float = 0.15
    """Occupied cells are grown by this for planning, metres (agent radius 0.1 + 5 cm)."""
    unseen_speed: float = 0.6
    """Relative speed on unseen cells (1 on free)."""
    wall_margin: float = 0.25
    """Speed falls within this distance of the inflated obstacles, metres."""
    min_wall_speed: float = 0.3
    """Relative speed right at the inflated obstacle boundary."""
    lookahead: float = 0.6
    """Carrot distance along the path, metres."""
    heading_tolerance: float = TURN_ANGLE / 2 + 1e-3
    """MOVE_FORWARD only when |heading error| is below this, radians."""
    reversal_tolerance: float = TURN_ANGLE + 1e-3
    """Right after a turn, a turn the other way only when |heading error| is above this, radians (else the heading
    counts as reached): the two turns would cancel. Under actuation noise a turn is ~11.2 deg on average (ANS), more
    than twice the 5 deg ``heading_tolerance``: an error of 5-6 deg then flips sign with every turn, and the agent
    turned left-right-left on the spot (traced: 221 turns and 23 steps in the first 244 actions of apt_3002_9)."""
    escape_radius: float = 0.25
    """When the agent's own cell is not traversable (inside an inflated obstacle: a noisy pose, a narrow passage),
    the path starts from the nearest traversable cell within this, metres (:func:`descend`); beyond it there is no
    path. Without it the follower had no path and turned on the spot (traced with noise on: apt_3002_9 turned left
    and right for 37 actions 1.2 m from the goal, at the mouth of a 0.4 m passage)."""
    body_radius: float = AGENT_RADIUS
    """Radius checked along the forward step, metres."""
    forward_step: float = FORWARD_STEP
    """MOVE_FORWARD length, metres."""


def speed_map(state: Float[np.ndarray, "R C"], cell_size: float, cfg: PlannerConfig,
              blocked: Bool[np.ndarray, "R C"] | None = None) -> Float[np.ndarray, "R C"]:
    """FMM speed per cell (0 = not traversable) from an UNSEEN / FREE / OCCUPIED grid."""
    occ = state == OCCUPIED
    if blocked is not None:
        occ = occ | blocked
    dist = ndimage.distance_transform_edt(~occ) * cell_size if occ.any() else np.full(state.shape, np.inf)
    speed = np.where(state == UNSEEN, cfg.unseen_speed, 1.0)
    if cfg.wall_margin > 0:
        ramp = np.clip((dist - cfg.inflate_radius) / cfg.wall_margin, 0.0, 1.0)
        speed = speed * (cfg.min_wall_speed + (1.0 - cfg.min_wall_speed) * ramp)
    return np.where(dist > cfg.inflate_radius, speed, 0.0)


def arrival_field(speed: Float[np.ndarray, "R C"], source_rc: tuple[int, int], cell_size: float
                  ) -> Float[np.ndarray, "R C"]:
    """Weighted geodesic distance (metres at unit speed) from ``source_rc`` to every cell; inf where unreachable.

    The source cell is always treated as traversable (the agent stands on it)."""
    r, c = int(source_rc[0]), int(source_rc[1])
    R, C = speed.shape
    if not (0 <= r < R and 0 <= c < C):
        raise ValueError(f"source cell {source_rc} outside the {speed.shape} grid")
    sp = speed.copy()
    sp[r, c] = max(sp[r, c], 1e-3)
    phi = np.ones_like(sp)
    phi[r, c] = -1.0
    mask = sp <= 0
    try:
        t = skfmm.travel_time(np.ma.MaskedArray(phi, mask), np.maximum(sp, 1e-6), dx=cell_size, order=1)
    except ValueError:  # skfmm raises when nothing is reachable
        out = np.full(sp.shape, np.inf)
        out[r, c] = 0.0
        return out
    out = np.ma.filled(t.astype(np.float64), np.inf)
    out[r, c] = 0.0
    # skfmm puts the zero level set between cells: the source's neighbours start at half a cell
    return out


def descend(field: Float[np.ndarray, "R C"], start_rc: tuple[int, int], max_steps: int = 4000,
            escape_cells: int = 0) -> Float[np.ndarray, "N 2"]:
    """Steepest descent over 8 neighbours from ``start_rc`` to the field's minimum (the source); (row, col) cells.

    When the start is unreachable (inf: the agent stands inside an inflated obstacle, which a noisy pose or a narrow
    passage makes common) and ``escape_cells`` > 0, the descent starts from the nearest reachable cell within that
    many cells (the lowest field among the nearest), after the start cell. Returns an empty array when no start is
    reachable."""
    R, C = field.shape
    r, c = int(start_rc[0]), int(start_rc[1])
    if not (0 <= r < R and 0 <= c < C):
        return np.zeros((0, 2))
    path = [(r, c)]
    if not np.isfinite(field[r, c]):
        esc = _escape_cell(field, (r, c), escape_cells)
        if esc is None:
            return np.zeros((0, 2))
        r, c = esc
        path.append((r, c))
    f = field
    for _ in range(max_steps):
        best, br, bc = f[r, c], r, c
        for dr, dc, _w in _NEIGHBOURS:
            rr, cc = r + dr, c + dc
            if 0 <= rr < R and 0 <= cc < C and f[rr, cc] < best:
                best, br, bc = f[rr, cc], rr, cc
        if (br, bc) == (r, c):
            break
        r, c = br, bc
        path.append((r, c))
    return np.array(path, np.float64)


def nearest_cell(mask: Bool[np.ndarray, "R C"], rc: tuple[int, int], radius: int, disc: bool = False,
                 cost: Float[np.ndarray, "R C"] | None = None) -> np.ndarray | None:
    """The ``mask`` cell nearest ``rc`` (row, col) within ``radius`` cells (the square window, or the disc when
    ``disc``); ties: the lowest ``cost``, else the first in row-major order. None when there is none."""
    R, C = mask.shape
    r0, r1 = max(0, rc[0] - radius), min(R, rc[0] + radius + 1)
    c0, c1 = max(0, rc[1] - radius), min(C, rc[1] + radius + 1)
    cand = np.argwhere(mask[r0:r1, c0:c1]) + (r0, c0)
    d2 = ((cand - np.asarray(rc)[None]) ** 2).sum(1)
    if disc:
        cand, d2 = cand[d2 <= radius * radius], d2[d2 <= radius * radius]
    if len(cand) == 0:
        return None
    near = cand[d2 == d2.min()]
    k = 0 if cost is None else int(np.argmin(cost[near[:, 0], near[:, 1]]))
    return near[k]


def _escape_cell(field: Float[np.ndarray, "R C"], rc: tuple[int, int], radius: int) -> tuple[int, int] | None:
    """The reachable (finite) cell nearest ``rc`` within ``radius`` cells (ties: the lowest field), else None."""
    if radius <= 0:
        return None
    cell = nearest_cell(np.isfinite(field), rc, radius, disc=True, cost=field)
    return None if cell is None else (int(cell[0]), int(cell[1]))


def line_free(traversable: Bool[np.ndarray, "R C"], a_rc: Float[np.ndarray, "2"], b_rc: Float[np.ndarray, "2"]) -> bool:
    """Whether every cell on segment a-b (sampled every half cell) is traversable (outside the grid: not)."""
    n = max(2, int(math.ceil(2 * float(np.hypot(*(np.asarray(b_rc) - np.asarray(a_rc)))))) + 1)
    t = np.linspace(0.0, 1.0, n)[:, None]
    p = np.rint(np.asarray(a_rc)[None] * (1 - t) + np.asarray(b_rc)[None] * t).astype(np.int64)
    R, C = traversable.shape
    if (p < 0).any() or (p[:, 0] >= R).any() or (p[:, 1] >= C).any():
        return False
    return bool(traversable[p[:, 0], p[:, 1]].all())


def string_pull(path: Float[np.ndarray, "N 2"], traversable: Bool[np.ndarray, "R C"]) -> Float[np.ndarray, "M 2"]:
    """Greedy shortcutting: from each kept point jump to the farthest later point in line of sight."""
    if len(path) <= 2:
        return path
    out = [path[0]]
    i = 0
    while i < len(path) - 1:
        j = len(path) - 1
        while j > i + 1 and not line_free(traversable, path[i], path[j]):
            j = max(i + 1, i + (j - i) // 2) if j - i > 8 else j - 1
        out.append(path[j])
        i = j
    return np.array(out)


def path_length(path: Float[np.ndarray, "N 2"], cell_size: float) -> float:
    """Polyline length, metres."""
    if len(path) < 2:
        return 0.0
    return float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum() * cell_size)


@dataclass
class Plan:
    """A planned path on a grid window."""

    path: Float[np.ndarray, "N 2"]
    """(row, col) cells from the agent to the goal, string-pulled."""
    field: Float[np.ndarray, "R C"]
    """Arrival field from the goal (metres at unit speed)."""
    traversable: Bool[np.ndarray, "R C"]
    reachable: bool


def plan_path(state: np.ndarray, start_rc: tuple[int, int], goal_rc: tuple[int, int], cell_size: float,
              cfg: PlannerConfig = PlannerConfig(), blocked: np.ndarray | None = None) -> Plan:
    """Shortest collision-free path from ``start_rc`` to ``goal_rc`` on an UNSEEN / FREE / OCCUPIED grid."""
    speed = speed_map(state, cell_size, cfg, blocked)
    field = arrival_field(speed, goal_rc, cell_size)
    trav = speed > 0
    raw = descend(field, start_rc)
    if len(raw) == 0:
        return Plan(np.zeros((0, 2)), field, trav, False)
    trav_los = trav.copy()
    trav_los[int(start_rc[0]), int(start_rc[1])] = True
    return Plan(string_pull(raw, trav_los), field, trav, True)


def carrot(path: Float[np.ndarray, "N 2"], pos_rc: Float[np.ndarray, "2"], traversable: np.ndarray,
           lookahead_cells: float) -> Float[np.ndarray, "2"] | None:
    """Farthest path point within ``lookahead_cells`` (along the path from the point nearest the agent) that is in
    line of sight; the next path point when none is."""
    if len(path) == 0:
        return None
    d = np.linalg.norm(path - pos_rc[None], axis=1)
    k = int(np.argmin(d))
    seg = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path[k:], axis=0), axis=1))]) + d[k]
    cand = [k + i for i in range(len(seg)) if seg[i] <= lookahead_cells]
    trav = traversable.copy()
    trav[int(round(pos_rc[0])) % trav.shape[0], int(round(pos_rc[1])) % trav.shape[1]] = True
    for j in reversed(cand):
        if np.linalg.norm(path[j] - pos_rc) > 0.5 and line_free(trav, pos_rc, path[j]):
            return path[j]
    nxt = min(k + 1, len(path) - 1)
    return path[nxt]


def heading_to(pos_xz: Float[np.ndarray, "2"], yaw: float, target_xz: Float[np.ndarray, "2"]) -> float:
    """Signed heading error (radians, positive = target to the left) from a pose to a map point."""
    d = np.asarray(target_xz) - np.asarray(pos_xz)
    desired = math.atan2(-d[0], -d[1])  # forward = (-sin yaw, -cos yaw)
    return wrap_angle(desired - yaw)


def turn_towards(err: float, last_action: Action | None = None, cfg: PlannerConfig = PlannerConfig()
                 ) -> Action | None:
    """The turn that reduces a signed heading error ``err`` (radians, positive = to the left), or None when the
    heading is close enough: within ``cfg.heading_tolerance``, or within ``cfg.reversal_tolerance`` when the turn
    would undo ``last_action`` (a turn the other way: the heading was just crossed, and turning back would cross it
    again; with the noisy ~11 deg turns a 5 deg tolerance otherwise cycles left-right on the spot)."""
    if abs(err) <= cfg.heading_tolerance:
        return None
    turn = Action.TURN_LEFT if err > 0 else Action.TURN_RIGHT
    undo = {Action.TURN_LEFT: Action.TURN_RIGHT, Action.TURN_RIGHT: Action.TURN_LEFT}.get(last_action)
    if turn == undo and abs(err) <= cfg.reversal_tolerance:
        return None
    return turn


def steer(pos_xz: Float[np.ndarray, "2"], yaw: float, target_xz: Float[np.ndarray, "2"], forward_free: bool,
          cfg: PlannerConfig = PlannerConfig(), last_action: Action | None = None) -> Action:
    """TURN towards ``target_xz`` until the heading is close enough (:func:`turn_towards`, which also keeps a turn
    from undoing ``last_action``), then MOVE_FORWARD when the step is free (else turn towards the target side)."""
    err = heading_to(pos_xz, yaw, target_xz)
    turn = turn_towards(err, last_action, cfg)
    if turn is not None:
        return turn
    if forward_free:
        return Action.MOVE_FORWARD
    return Action.TURN_LEFT if err >= 0 else Action.TURN_RIGHT
