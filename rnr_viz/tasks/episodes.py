"""Image-goal episodes: the NRNS split rules, habitat-lab dataset I/O and the episode generator.

RNR-Map (Sec. 5.1) evaluates image-goal navigation on the NRNS test episodes (Hahn et al., NeurIPS 2021): six splits,
straight / curved x easy / medium / hard. This module reproduces that protocol on our scenes
(``shared/notes/benchmark-protocol.md``) and stores episodes in habitat-lab's navigation dataset layout (``json.gz``
with ``episodes``, ``start_position`` [x, y, z], ``start_rotation`` [x, y, z, w], ``goals`` and ``info``).
Quaternions are ``wxyz`` everywhere inside rnr-viz; the file's ``xyzw`` order exists only in
:func:`episode_to_dict` / :func:`episode_from_dict`.
"""

import gzip
import json
import math
from collections import Counter
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from rnr_viz.geometry.transforms import Pose2D, quat_wxyz_to_yaw, wrap_angle, yaw_to_quat_wxyz
from rnr_viz.scene.types import Action

PATH_TYPES: tuple[str, ...] = ("straight", "curved")
DIFFICULTIES: tuple[str, ...] = ("easy", "medium", "hard")
SPLITS: tuple[str, ...] = tuple(f"{p}_{d}" for p in PATH_TYPES for d in DIFFICULTIES)
"""The six NRNS splits, in table order."""
SOURCES: tuple[str, ...] = ("hard", "easy")

MIN_GEODESIC: float = 1.5
"""Shortest allowed start-goal geodesic distance, metres (NRNS)."""
MAX_GEODESIC: float = 10.0
"""Longest allowed start-goal geodesic distance, metres (NRNS)."""
STRAIGHT_MAX_RATIO: float = 1.2
"""A path is straight only if geodesic / (euclidean + 1e-5) is below this."""
STRAIGHT_MAX_YAW_DEG: float = 35.0
"""A path is straight only if the start-goal heading difference is at most this, degrees."""
MEDIUM_MIN_GEODESIC: float = 3.0
"""easy: [1.5, 3) m; medium: [3, 5) m; hard: [5, 10] m."""
HARD_MIN_GEODESIC: float = 5.0


class EpisodeFormatError(ValueError):
    """An episode file does not follow the habitat-lab navigation dataset layout."""


@dataclass(frozen=True)
class Episode:
    """One image-goal episode (world frame, +Y up, metres, radians)."""

    episode_id: str
    scene_id: str
    """Scene file path, relative to the repository root or absolute."""
    start: Pose2D
    """Start pose on the floor plane."""
    goal: Pose2D
    """Goal pose: the goal image is rendered from here (NRNS: the shortest-path follower's final pose)."""
    floor_y: float
    """Floor height (the y of start_position / goal position), metres."""
    geodesic_distance: float
    """Geodesic start-goal distance on the navigability grid, metres (SPL's l)."""
    euclidean_distance: float
    """Straight-line start-goal distance on the floor plane, metres."""
    path_type: str
    """"straight" or "curved"."""
    difficulty: str
    """"easy", "medium" or "hard"."""
    source: str = "hard"
    """"hard": the sampled start; "easy": the follower's pose 10 steps in."""
    follower_steps: int = -1
    """Shortest-path follower actions from start to goal (-1: unknown)."""

    @property
    def split(self) -> str:
        """The NRNS split name, e.g. "straight_easy"."""
        return f"{self.path_type}_{self.difficulty}"


def yaw_difference_deg(yaw_a: float, yaw_b: float) -> float:
    """Absolute heading difference in degrees, in [0, 180] (NRNS ``diff_rotation``)."""
    return abs(math.degrees(wrap_angle(yaw_a - yaw_b)))


def geodesic_ratio(geodesic: float, euclidean: float) -> float:
    """NRNS path ratio ``geodesic / (euclidean + 1e-5)`` (dimensionless)."""
    return geodesic / (euclidean + 1e-5)


def classify_path_type(geodesic: float, euclidean: float, yaw_diff_deg: float) -> str:
    """"straight" iff ratio < 1.2 and yaw difference <= 35 deg, else "curved" (NRNS rule 5)."""
    straight = geodesic_ratio(geodesic, euclidean) < STRAIGHT_MAX_RATIO and yaw_diff_deg <= STRAIGHT_MAX_YAW_DEG
    return "straight" if straight else "curved"


def classify_difficulty(geodesic: float) -> str | None:
    """easy 1.5 <= geo < 3, medium 3 <= geo < 5, hard 5 <= geo <= 10 (metres); None outside [1.5, 10]."""
    if not math.isfinite(geodesic) or geodesic < MIN_GEODESIC or geodesic > MAX_GEODESIC:
        return None
    if geodesic < MEDIUM_MIN_GEODESIC:
        return "easy"
    return "medium" if geodesic < HARD_MIN_GEODESIC else "hard"


def make_episode(episode_id: str, scene_id: str, start: Pose2D, goal: Pose2D, floor_y: float, geodesic: float,
                 source: str = "hard", follower_steps: int = -1) -> Episode | None:
    """Build an :class:`Episode` with its NRNS labels, or None if its geodesic distance is outside [1.5, 10] m."""
    difficulty = classify_difficulty(geodesic)
    if difficulty is None:
        return None
    euclid = float(np.linalg.norm(goal.xz - start.xz))
    path_type = classify_path_type(geodesic, euclid, yaw_difference_deg(start.yaw, goal.yaw))
    return Episode(episode_id, scene_id, start, goal, float(floor_y), float(geodesic), euclid, path_type,
                   difficulty, source, int(follower_steps))


def count_by_split(episodes: Iterable[Episode]) -> dict[str, int]:
    """Episodes per split, all six splits present (zeros included), in table order."""
    counts = Counter(e.split for e in episodes)
    return {s: counts.get(s, 0) for s in SPLITS}


# ----------------------------------------------------------------------------------------------------------- file I/O


def _quat_xyzw(yaw: float) -> list[float]:
    w, x, y, z = yaw_to_quat_wxyz(yaw)
    return [float(x), float(y), float(z), float(w)]


def _yaw_from_xyzw(q: Any, where: str) -> float:
    v = _floats(q, 4, where)
    norm = math.sqrt(sum(c * c for c in v))
    if norm < 1e-6:
        raise EpisodeFormatError(f"{where}: quaternion {v} has zero norm")
    x, y, z, w = (c / norm for c in v)
    return quat_wxyz_to_yaw(np.array([w, x, y, z]))


def _floats(value: Any, n: int, where: str) -> list[float]:
    if not isinstance(value, (list, tuple)) or len(value) != n:
        raise EpisodeFormatError(f"{where}: expected a list of {n} numbers, got {value!r}")
    try:
        out = [float(v) for v in value]
    except (TypeError, ValueError) as e:
        raise EpisodeFormatError(f"{where}: expected numbers, got {value!r}") from e
    if not all(math.isfinite(v) for v in out):
        raise EpisodeFormatError(f"{where}: non-finite value in {value!r}")
    return out


def episode_to_dict(ep: Episode) -> dict[str, Any]:
    """habitat-lab ``NavigationEpisode`` dict: positions [x, y, z] with y = floor, rotations [x, y, z, w]."""
    return {
        "episode_id": ep.episode_id,
        "scene_id": ep.scene_id,
        "start_position": [ep.start.x, ep.floor_y, ep.start.z],
        "start_rotation": _quat_xyzw(ep.start.yaw),
        "goals": [{"position": [ep.goal.x, ep.floor_y, ep.goal.z], "rotation": _quat_xyzw(ep.goal.yaw)}],
        "info": {
            "geodesic_distance": ep.geodesic_distance,
            "euclidean_distance": ep.euclidean_distance,
            "difficulty": ep.difficulty,
            "path_type": ep.path_type,
            "source": ep.source,
            "split": ep.split,
            "follower_steps": ep.follower_steps,
        },
    }


def episode_from_dict(d: Any, where: str = "episode") -> Episode:
    """Parse one habitat-lab navigation episode dict (inverse of :func:`episode_to_dict`).

    Labels missing from ``info`` (files from other generators) are recomputed with the NRNS rules; ``geodesic_distance``
    is required. Raises :class:`EpisodeFormatError` naming the offending key.
    """
    if not isinstance(d, dict):
        raise EpisodeFormatError(f"{where}: expected an object, got {type(d).__name__}")
    for key in ("episode_id", "scene_id", "start_position", "start_rotation", "goals"):
        if key not in d:
            raise EpisodeFormatError(f"{where}: missing key {key!r}")
    sx, sy, sz = _floats(d["start_position"], 3, f"{where}.start_position")
    start = Pose2D(sx, sz, _yaw_from_xyzw(d["start_rotation"], f"{where}.start_rotation"))
    goals = d["goals"]
    if not isinstance(goals, list) or not goals or not isinstance(goals[0], dict) or "position" not in goals[0]:
        raise EpisodeFormatError(f"{where}.goals: expected a non-empty list of {{'position', 'rotation'}} objects")
    gx, _, gz = _floats(goals[0]["position"], 3, f"{where}.goals[0].position")
    if "rotation" not in goals[0]:
        raise EpisodeFormatError(f"{where}.goals[0]: missing key 'rotation' (image goals need a goal heading)")
    goal = Pose2D(gx, gz, _yaw_from_xyzw(goals[0]["rotation"], f"{where}.goals[0].rotation"))
    info = d.get("info") or {}
    if "geodesic_distance" not in info:
        raise EpisodeFormatError(f"{where}.info: missing key 'geodesic_distance'")
    geo = _floats([info["geodesic_distance"]], 1, f"{where}.info.geodesic_distance")[0]
    euclid = float(np.linalg.norm(goal.xz - start.xz))
    path_type = info.get("path_type") or classify_path_type(geo, euclid, yaw_difference_deg(start.yaw, goal.yaw))
    difficulty = info.get("difficulty") or classify_difficulty(geo)
    if path_type not in PATH_TYPES or difficulty not in DIFFICULTIES:
        raise EpisodeFormatError(f"{where}.info: bad labels path_type={path_type!r} difficulty={difficulty!r} "
                                 f"(geodesic {geo:.3f} m)")
    source = info.get("source", "hard")
    if source not in SOURCES:
        raise EpisodeFormatError(f"{where}.info.source: expected one of {SOURCES}, got {source!r}")
    return Episode(str(d["episode_id"]), str(d["scene_id"]), start, goal, float(sy), geo,
                   float(info.get("euclidean_distance", euclid)), path_type, difficulty, source,
                   int(info.get("follower_steps", -1)))


def save_episodes(episodes: Iterable[Episode], path: str | Path) -> Path:
    """Write episodes as a habitat-lab navigation dataset (``{"episodes": [...]}``), gzipped if ``.gz``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    text = json.dumps({"episodes": [episode_to_dict(e) for e in episodes]})
    if path.suffix == ".gz":
        with gzip.open(path, "wt", encoding="utf-8") as f:
            f.write(text)
    else:
        path.write_text(text, encoding="utf-8")
    return path


def load_episodes(path: str | Path) -> list[Episode]:
    """Read a habitat-lab navigation dataset file (``.json`` or ``.json.gz``).

    Raises:
        FileNotFoundError: the file does not exist.
        EpisodeFormatError: the file is not (gzipped) JSON or does not follow the layout.
    """
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"episode file {path} does not exist "
                                "(make one with python -m rnr_viz.tasks.make_episodes)")
    try:
        if path.suffix == ".gz":
            with gzip.open(path, "rt", encoding="utf-8") as f:
                data = json.load(f)
        else:
            data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, EOFError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise EpisodeFormatError(f"{path}: not a (gzipped) JSON episode file: {e}") from e
    if not isinstance(data, dict) or not isinstance(data.get("episodes"), list):
        raise EpisodeFormatError(f"{path}: expected a JSON object with an 'episodes' list")
    return [episode_from_dict(d, f"{path}: episodes[{i}]") for i, d in enumerate(data["episodes"])]


# --------------------------------------------------------------------------------------------------------- generation


@dataclass(frozen=True)
class GenerationConfig:
    """NRNS generation parameters (``shared/notes/benchmark-protocol.md``, image-goal episodes)."""

    island_radius: float = 1.5
    """Start and goal must lie on a navigable island of at least this radius, metres (see :func:`island_radius_map`)."""
    follower_goal_radius: float = 0.05
    """Success radius of the shortest-path follower that defines the goal pose, metres."""
    max_follower_steps: int = 500
    """Follower paths that need this many actions are rejected (NRNS)."""
    easy_source_steps: int = 10
    """The easy source is the follower's pose after this many actions."""
    max_goal_error: float = 0.25
    """Reject a path whose follower stopped farther than this from the goal point, metres (a stuck follower)."""


def island_radius_map(grid) -> np.ndarray:
    """(R, C) float32: per navigable cell, the radius (metres) of its navigable component (``grid.component``).

    Radius of a component = the largest distance from its centroid to one of its cell centres, our version of
    habitat-sim's ``PathFinder.island_radius``, which NRNS and habitat's point-nav generator threshold at 1.5 m
    (``ISLAND_RADIUS_LIMIT``) to keep points on a real floor. Non-navigable cells get 0.
    """
    labels = np.where(grid.navigable, grid.component, 0)
    out = np.zeros(labels.shape, np.float32)
    rows, cols = np.nonzero(labels)
    lab = labels[rows, cols]
    for k in np.unique(lab):
        sel = lab == k
        r, c = rows[sel], cols[sel]
        out[r, c] = np.sqrt((r - r.mean()) ** 2 + (c - c.mean()) ** 2).max() * grid.res
    return out


def follow_path(sim, follower, start: Pose2D, max_steps: int) -> tuple[list[Pose2D], bool]:
    """Run ``follower`` from ``start`` in ``sim`` (noise as currently set) until it STOPs or ``max_steps``.

    Returns:
        The ground-truth poses [start, after step 1, ...] and whether the follower called STOP.
    """
    sim.reset(start)
    follower.reset()
    poses = [sim.pose]
    for _ in range(max_steps):
        action = follower.next_action(poses[-1])
        if action == Action.STOP:
            return poses, True
        sim.step(action)
        poses.append(sim.pose)
    return poses, False


def _sample_cell_point(grid, eligible_idx: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """A uniformly random world (x, z) inside a uniformly chosen eligible cell."""
    flat = eligible_idx[rng.integers(len(eligible_idx))]
    row, col = np.unravel_index(flat, grid.navigable.shape)
    ox, oz = float(grid.origin_xz[0]), float(grid.origin_xz[1])
    return np.array([ox + (col + rng.uniform(0.05, 0.95)) * grid.res, oz + (row + rng.uniform(0.05, 0.95)) * grid.res])


def generate_episodes(sim, scene_id: str, rng: np.random.Generator, n_per_split: int | Mapping[str, int],
                      max_tries: int, cfg: GenerationConfig | None = None,
                      id_prefix: str | None = None) -> list[Episode]:
    """Fill each of the six NRNS splits with up to ``n_per_split`` episodes by rejection sampling.

    The NRNS rules, as implemented (noise is switched off for the follower):

    1. Start: a uniformly random navigable point on an island of radius >= 1.5 m (habitat-sim's
       ``island_radius``, which is what NRNS's "at least 1.5 m of free space" tests); uniform random yaw.
    2. Goal point: a navigable point on such an island with finite geodesic distance in [1.5, 10] m from the start.
       To fill the splits evenly the goal is drawn uniformly among the points whose distance lies in the band of a
       difficulty that still needs episodes (a stratified draw; every rule below is still checked exactly).
    3. A :class:`~rnr_viz.navigation.shortest_path.ShortestPathFollower` (success radius 0.05 m) runs from the start;
       the goal pose is its final pose. Paths that hit 500 actions, or stop farther than 0.25 m from the goal point, are
       rejected.
    4. Hard source: the start. Easy source: the pose after 10 follower actions, kept only if straight.
    5. For each source, geodesic from its position to the goal *pose's* position must be in [1.5, 10] m;
       ratio = geo / (euclid + 1e-5), yaw difference in [0, 180] deg; straight iff ratio < 1.2 and yaw diff <= 35 deg;
       easy [1.5, 3), medium [3, 5), hard [5, 10] m.

    (NRNS's script takes the easy source and the goal pose one step early - the pose recorded before the last
    step - we use the poses after step 10 and after the final step, as the protocol states.)

    Args:
        sim: a ``scene.simulator.Simulator`` (``nav_grid``, ``reset``, ``step``, ``pose``, ``set_noise``).
        scene_id: stored in each episode (the scene file path).
        rng: the random generator (all randomness comes from it).
        n_per_split: target episodes per split (one number for all six, or a dict split -> target).
        max_tries: budget of sampled start points.
        cfg: generation parameters.
        id_prefix: episode ids are ``f"{id_prefix}_{k}"`` (default: the scene file's stem).

    Returns:
        The episodes, at most the target per split (fewer if the budget ran out; see :func:`count_by_split`).
    """
    from rnr_viz.navigation.shortest_path import FollowerConfig, ShortestPathFollower, field_value
    from rnr_viz.scene.navigability import geodesic_distance_field

    target = _targets(n_per_split, max_tries)
    cfg = cfg or GenerationConfig()
    prefix = id_prefix if id_prefix is not None else Path(scene_id).name.split(".")[0]
    sim.set_noise(False, False)
    grid = sim.nav_grid
    eligible = grid.navigable & (island_radius_map(grid) >= cfg.island_radius)
    if not eligible.any():
        raise ValueError(f"scene {scene_id}: no navigable island of radius >= {cfg.island_radius} m")
    episodes: list[Episode] = []
    counts = dict.fromkeys(SPLITS, 0)
    fcfg = FollowerConfig(goal_radius=cfg.follower_goal_radius)
    for _ in range(max_tries):
        open_bands = [d for d in DIFFICULTIES if any(counts[f"{p}_{d}"] < target[f"{p}_{d}"] for p in PATH_TYPES)]
        if not open_bands:
            break
        drawn = _draw_start_and_goal(grid, eligible, _BANDS[open_bands[int(rng.integers(len(open_bands)))]], rng)
        if drawn is None:
            continue
        start, goal_point = drawn
        follower = ShortestPathFollower(grid, goal_point, fcfg)
        poses, stopped = follow_path(sim, follower, start, cfg.max_follower_steps)
        goal = poses[-1]
        if not stopped or follower.distance(goal.xz) > cfg.max_goal_error:
            continue
        field_goal = geodesic_distance_field(grid, goal.xz)
        for source, pose, steps in _sources(poses, cfg.easy_source_steps):
            ep = make_episode(f"{prefix}_{len(episodes)}", scene_id, pose, goal, grid.floor_y,
                              field_value(grid, field_goal, pose.xz), source, steps)
            if ep is None or (source == "easy" and ep.path_type != "straight") or counts[ep.split] >= target[ep.split]:
                continue
            counts[ep.split] += 1
            episodes.append(ep)
    return episodes


_BANDS: dict[str, tuple[float, float]] = {"easy": (MIN_GEODESIC, MEDIUM_MIN_GEODESIC),
                                          "medium": (MEDIUM_MIN_GEODESIC, HARD_MIN_GEODESIC),
                                          "hard": (HARD_MIN_GEODESIC, MAX_GEODESIC)}


def _targets(n_per_split: int | Mapping[str, int], max_tries: int) -> dict[str, int]:
    """Per-split targets from a number or a dict; raises ValueError on bad input."""
    target = dict.fromkeys(SPLITS, n_per_split) if isinstance(n_per_split, int) else dict(n_per_split)
    if set(target) - set(SPLITS) or min(target.values(), default=0) < 0 or max_tries <= 0:
        raise ValueError(f"n_per_split must be a non-negative count (or a dict over {SPLITS}); max_tries positive; "
                         f"got {n_per_split!r}, {max_tries}")
    target = {s: int(target.get(s, 0)) for s in SPLITS}
    if sum(target.values()) == 0:
        raise ValueError(f"n_per_split asks for no episodes: {n_per_split!r}")
    return target


def _draw_start_and_goal(grid, eligible: np.ndarray, band: tuple[float, float],
                         rng: np.random.Generator) -> tuple[Pose2D, np.ndarray] | None:
    """NRNS rules 1-2: a start pose (eligible point, uniform yaw) and a goal point whose geodesic distance from it
    lies in ``band`` (metres); None when no eligible point lies in the band."""
    from rnr_viz.scene.navigability import geodesic_distance_field

    start_xz = _sample_cell_point(grid, np.flatnonzero(eligible), rng)
    field_start = geodesic_distance_field(grid, start_xz).ravel()
    in_band = np.flatnonzero(eligible.ravel() & (field_start >= band[0]) & (field_start <= band[1]))
    if len(in_band) == 0:
        return None
    goal_point = _sample_cell_point(grid, in_band, rng)
    yaw = wrap_angle(float(rng.uniform(0.0, 2.0 * math.pi)))
    return Pose2D(float(start_xz[0]), float(start_xz[1]), yaw), goal_point


def _sources(poses: list[Pose2D], easy_steps: int) -> list[tuple[str, Pose2D, int]]:
    """NRNS rule 4: (source, start pose, follower steps to the goal) for the hard and, if long enough, easy source."""
    n = len(poses) - 1
    out = [("hard", poses[0], n)]
    if n > easy_steps:
        out.append(("easy", poses[easy_steps], n - easy_steps))
    return out
