"""merge_episodes: order kept, ids prefixed, repeated tasks dropped, id clashes refused; the CLI round trip."""

import pytest

from rnr_viz.geometry.transforms import Pose2D
from rnr_viz.tasks.episodes import load_episodes, make_episode, save_episodes
from rnr_viz.tasks.merge_episodes import main, merge_episodes


def _ep(eid: str, x: float):
    return make_episode(eid, "apt_1", Pose2D(x, 0.0, 0.0), Pose2D(x + 3.0, 0.0, 0.5), 0.0, 3.2)


def test_merge_keeps_order_prefixes_and_drops_repeats():
    a = [_ep("apt_1_0", 0.0), _ep("apt_1_1", 1.0)]
    b = [_ep("apt_1_0", 5.0), _ep("apt_1_1", 1.0)]  # the second repeats a's second task
    out, dropped = merge_episodes([a, b], ["", "s1_"])
    assert [e.episode_id for e in out] == ["apt_1_0", "apt_1_1", "s1_apt_1_0"] and dropped == 1
    assert out[2].start == b[0].start and out[2].geodesic_distance == b[0].geodesic_distance
    with pytest.raises(ValueError, match="appears twice"):
        merge_episodes([a, b], ["", ""])
    with pytest.raises(ValueError, match="prefixes"):
        merge_episodes([a, b], [""])


def test_cli_writes_a_loadable_file(tmp_path):
    pa, pb = save_episodes([_ep("apt_1_0", 0.0)], tmp_path / "a.json.gz"), save_episodes([_ep("apt_1_0", 2.0)],
                                                                                        tmp_path / "b.json.gz")
    assert main([str(pa), str(pb), "--prefixes", "", "s1_", "--out", str(tmp_path / "m.json.gz")]) == 0
    assert [e.episode_id for e in load_episodes(tmp_path / "m.json.gz")] == ["apt_1_0", "s1_apt_1_0"]
