"""Tests of the episode-file check against the scenes as a checkout builds them."""

import json
from dataclasses import replace

import numpy as np
import pytest
from _scenes import two_room_mesh

from rnr_viz.geometry.transforms import Pose2D
from rnr_viz.scene.mesh_io import save_scene_glb
from rnr_viz.scene.simulator import Simulator
from rnr_viz.tasks import check_episodes as ce
from rnr_viz.tasks.episodes import make_episode, save_episodes


@pytest.fixture(scope="module")
def sim() -> Simulator:
    return Simulator(two_room_mesh(), render=False)


def _episode(sim: Simulator, eid: str, start_xz, goal_xz, scene_id: str = "two_rooms.glb"):
    start, goal = Pose2D(*start_xz, 0.0), Pose2D(*goal_xz, 1.0)
    geo = sim.geodesic_distance(np.array(start_xz), np.array(goal_xz))
    ep = make_episode(eid, scene_id, start, goal, 0.0, geo)
    assert ep is not None
    return ep


def test_check_episode_flags_what_changed(sim: Simulator) -> None:
    good = _episode(sim, "a", (1.0, 1.0), (6.5, 3.0))
    assert good.geodesic_distance > good.euclidean_distance  # through the door
    c = ce.check_episode(sim, good)
    assert c.start_navigable and c.goal_navigable and c.ok
    assert c.geodesic_rel_diff == pytest.approx(0.0, abs=1e-9)

    longer = replace(good, episode_id="b", geodesic_distance=good.geodesic_distance * 1.1)  # stored 10 % too long
    c = ce.check_episode(sim, longer)
    assert c.start_navigable and not c.ok
    assert c.geodesic_rel_diff == pytest.approx(0.1 / 1.1, rel=1e-6)  # |g - 1.1 g| / (1.1 g)

    in_wall = replace(good, episode_id="c", start=Pose2D(4.0, 0.5, 0.0))  # inside the wall at x = 4
    c = ce.check_episode(sim, in_wall)
    assert not c.start_navigable and c.goal_navigable and not c.ok and np.isnan(c.geodesic_here)

    reports = ce.summarise([ce.check_episode(sim, e) for e in (good, longer, in_wall)])
    assert len(reports) == 1
    r = reports[0]
    assert (r.episodes, r.start_off_grid, r.goal_off_grid, r.geodesic_changed) == (3, ["c"], [], ["b"])
    assert not r.ok
    assert "3 episodes, 2 not as stored (1 cannot start)" in ce.format_table(reports)


def test_main_writes_strict_json(sim: Simulator, tmp_path, monkeypatch) -> None:
    scene = save_scene_glb(two_room_mesh(), tmp_path / "two_rooms.glb")
    eps = [_episode(sim, "a", (1.0, 1.0), (6.5, 3.0), scene.as_posix()),
           replace(_episode(sim, "b", (1.0, 1.0), (6.5, 3.0), scene.as_posix()), start=Pose2D(4.0, 0.5, 0.0))]
    path = save_episodes(eps, tmp_path / "eps.json.gz")
    out = tmp_path / "report.json"
    assert ce.main(ce.CheckConfig(episodes=path, out=out)) == 1  # one episode cannot start
    data = json.loads(out.read_text())  # strict JSON: NaN written as null
    assert [r["episode_id"] for r in data["not_ok"]] == ["b"]
    assert data["not_ok"][0]["geodesic_here"] is None
    assert data["scenes"][0]["start_off_grid"] == ["b"]
    assert ce.main(ce.CheckConfig(episodes=save_episodes(eps[:1], tmp_path / "ok.json.gz"), out=out)) == 0
