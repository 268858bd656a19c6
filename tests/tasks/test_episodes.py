"""Episode rules, habitat-lab file I/O and the NRNS generator."""

import gzip
import json
import math

import numpy as np
import pytest
from _scenes import two_room_mesh

from rnr_viz.geometry.transforms import Pose2D
from rnr_viz.scene.simulator import Simulator
from rnr_viz.tasks.episodes import (
    SPLITS,
    Episode,
    EpisodeFormatError,
    classify_difficulty,
    classify_path_type,
    count_by_split,
    episode_to_dict,
    generate_episodes,
    island_radius_map,
    load_episodes,
    make_episode,
    save_episodes,
    yaw_difference_deg,
)


@pytest.mark.parametrize(("geo", "expected"), [
    (1.4999, None), (1.5, "easy"), (2.9999, "easy"), (3.0, "medium"), (4.9999, "medium"), (5.0, "hard"),
    (10.0, "hard"), (10.0001, None), (math.inf, None), (math.nan, None),
])
def test_difficulty_boundaries(geo: float, expected: str | None) -> None:
    assert classify_difficulty(geo) == expected


def test_path_type_boundaries() -> None:
    # ratio = geo / (euclid + 1e-5): exactly 1.2 * euclid is just *below* 1.2 because of the epsilon
    assert classify_path_type(2.4, 2.0, 0.0) == "straight"
    assert classify_path_type(1.2 * (2.0 + 1e-5), 2.0, 0.0) == "curved"
    assert classify_path_type(2.0, 2.0, 35.0) == "straight"
    assert classify_path_type(2.0, 2.0, 35.001) == "curved"
    assert classify_path_type(3.0, 2.0, 0.0) == "curved"


def test_yaw_difference_wraps_to_0_180() -> None:
    assert yaw_difference_deg(math.radians(170), math.radians(-170)) == pytest.approx(20.0)
    assert yaw_difference_deg(0.0, math.pi) == pytest.approx(180.0)
    assert yaw_difference_deg(0.3, 0.3) == 0.0


def test_make_episode_labels() -> None:
    ep = make_episode("a", "s.glb", Pose2D(0, 0, 0.1), Pose2D(0, -4, 0.2), 0.0, 4.2)
    assert ep is not None and ep.split == "straight_medium" and ep.euclidean_distance == pytest.approx(4.0)
    assert make_episode("b", "s.glb", Pose2D(0, 0, 0), Pose2D(0, -1, 0), 0.0, 1.0) is None


def _episode(yaw: float = 0.7) -> Episode:
    return Episode("e0", "scenes/x.glb", Pose2D(1.0, 2.0, yaw), Pose2D(3.0, -1.5, -2.5), 0.12, 4.5, 4.03,
                   "curved", "medium", "easy", 17)


def test_quaternion_order_in_file() -> None:
    d = episode_to_dict(_episode(0.7))
    assert d["start_rotation"] == pytest.approx([0.0, math.sin(0.35), 0.0, math.cos(0.35)])
    assert d["start_position"] == pytest.approx([1.0, 0.12, 2.0])
    assert d["goals"][0]["rotation"] == pytest.approx([0.0, math.sin(-1.25), 0.0, math.cos(-1.25)])
    assert d["info"]["split"] == "curved_medium"


@pytest.mark.parametrize("name", ["eps.json.gz", "eps.json"])
def test_round_trip(tmp_path, name: str) -> None:
    eps = [_episode(y) for y in (0.7, -3.0, 3.1)]
    path = save_episodes(eps, tmp_path / name)
    back = load_episodes(path)
    assert len(back) == 3
    for a, b in zip(eps, back):
        assert (a.episode_id, a.scene_id, a.split, a.source, a.follower_steps) == \
            (b.episode_id, b.scene_id, b.split, b.source, b.follower_steps)
        assert b.start.as_array() == pytest.approx(a.start.as_array())
        assert b.goal.as_array() == pytest.approx(a.goal.as_array())
        assert (b.floor_y, b.geodesic_distance, b.euclidean_distance) == (a.floor_y, 4.5, 4.03)


def test_missing_labels_are_recomputed(tmp_path) -> None:
    d = episode_to_dict(_episode())
    d["info"] = {"geodesic_distance": 6.0}
    p = tmp_path / "habitat.json"
    p.write_text(json.dumps({"episodes": [d]}))
    ep = load_episodes(p)[0]
    assert ep.difficulty == "hard" and ep.path_type == "curved" and ep.source == "hard"


def test_malformed_files(tmp_path) -> None:
    with pytest.raises(FileNotFoundError):
        load_episodes(tmp_path / "nope.json.gz")
    bad = tmp_path / "bad.json.gz"
    bad.write_bytes(b"not gzip")
    with pytest.raises(EpisodeFormatError, match="not a"):
        load_episodes(bad)
    p = tmp_path / "e.json.gz"
    with gzip.open(p, "wt") as f:
        json.dump({"eps": []}, f)
    with pytest.raises(EpisodeFormatError, match="'episodes' list"):
        load_episodes(p)
    d = episode_to_dict(_episode())
    del d["start_rotation"]
    p.write_text(json.dumps({"episodes": [d]}))
    with pytest.raises(EpisodeFormatError, match=r"episodes\[0\]: missing key 'start_rotation'"):
        load_episodes(p.rename(tmp_path / "e.json"))
    d = episode_to_dict(_episode())
    d["start_position"] = [1.0, 2.0]
    (tmp_path / "f.json").write_text(json.dumps({"episodes": [d]}))
    with pytest.raises(EpisodeFormatError, match="start_position: expected a list of 3"):
        load_episodes(tmp_path / "f.json")


class _Grid:
    def __init__(self, navigable: np.ndarray, component: np.ndarray) -> None:
        self.navigable, self.component, self.res = navigable, component, 0.05


def test_island_radius() -> None:
    nav = np.zeros((20, 40), bool)
    nav[2:5, 2:5] = True  # a 3 x 3 island: radius sqrt(2) cells
    nav[2:19, 10:39] = True
    comp = np.zeros(nav.shape, np.int32)
    comp[2:5, 2:5] = 1
    comp[2:19, 10:39] = 2
    r = island_radius_map(_Grid(nav, comp))
    assert r[3, 3] == pytest.approx(math.sqrt(2) * 0.05, rel=1e-5)
    assert r[10, 20] == pytest.approx(math.hypot(8, 14) * 0.05, rel=1e-5)
    assert r[0, 0] == 0.0


@pytest.fixture(scope="module")
def sim() -> Simulator:
    return Simulator(two_room_mesh(), render=False)


def test_generate_follows_nrns_rules(sim: Simulator) -> None:
    eps = generate_episodes(sim, "scenes/two_rooms.glb", np.random.default_rng(0), 4, 300)
    counts = count_by_split(eps)
    assert list(counts) == list(SPLITS) and all(0 < c <= 4 for c in counts.values()), counts
    assert len({e.episode_id for e in eps}) == len(eps)
    grid = sim.nav_grid
    for e in eps:
        assert 1.5 <= e.geodesic_distance <= 10.0
        assert e.geodesic_distance == pytest.approx(sim.geodesic_distance(e.start.xz, e.goal.xz), abs=0.03)
        assert e.euclidean_distance == pytest.approx(float(np.linalg.norm(e.start.xz - e.goal.xz)))
        assert e.difficulty == classify_difficulty(e.geodesic_distance)
        assert e.path_type == classify_path_type(e.geodesic_distance, e.euclidean_distance,
                                                 yaw_difference_deg(e.start.yaw, e.goal.yaw))
        assert grid.is_navigable(e.start.xz) and grid.is_navigable(e.goal.xz)
        if e.source == "easy":
            assert e.path_type == "straight"
    easy = [e for e in eps if e.source == "easy"]
    assert easy and all(e.follower_steps > 0 for e in eps)
    assert generate_episodes(sim, "scenes/two_rooms.glb", np.random.default_rng(0), 4, 300) == eps


def test_generate_rejects_bad_arguments(sim: Simulator) -> None:
    with pytest.raises(ValueError, match="no episodes"):
        generate_episodes(sim, "x.glb", np.random.default_rng(0), 0, 10)
    with pytest.raises(ValueError, match="non-negative"):
        generate_episodes(sim, "x.glb", np.random.default_rng(0), {"straight_tiny": 3}, 10)
    with pytest.raises(ValueError, match="non-negative"):
        generate_episodes(sim, "x.glb", np.random.default_rng(0), 2, 0)


def test_generate_per_split_targets(sim: Simulator) -> None:
    eps = generate_episodes(sim, "x.glb", np.random.default_rng(2), {"curved_hard": 2, "straight_easy": 1}, 200)
    assert count_by_split(eps) == {**dict.fromkeys(SPLITS, 0), "curved_hard": 2, "straight_easy": 1}
