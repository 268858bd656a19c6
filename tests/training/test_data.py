"""Trajectory recording, caching and 10-frame subset sampling (training data of the paper's supp. B)."""

import numpy as np
import pytest

from rnr_viz.geometry.transforms import Pose2D
from rnr_viz.scene.boxroom import make_box_room
from rnr_viz.scene.mesh_io import save_scene_glb
from rnr_viz.training.data import (
    TrajectoryBatchSource,
    TrajectoryConfig,
    load_trajectories,
    record_scene,
    save_trajectories,
)


@pytest.fixture(scope="module")
def cached(tmp_path_factory):
    root = tmp_path_factory.mktemp("traj")
    glb = save_scene_glb(make_box_room((5.0, 6.0)), root / "box.glb")
    cfg = TrajectoryConfig(trajectories=2, steps=30, image_hw=(32, 32), min_goal_distance=1.0, max_goal_distance=5.0)
    traj = record_scene(glb, 7, cfg)
    save_trajectories(traj, root / "box", {"frames": 60})
    return root / "box", traj


def test_recorded_trajectories_are_consistent_walks(cached):
    folder, traj = cached
    assert traj.rgb.shape == (2, 30, 32, 32, 3) and traj.rgb.dtype == np.uint8
    assert traj.depth.shape == (2, 30, 32, 32)
    steps = np.linalg.norm(np.diff(traj.pose[..., :2], axis=1), axis=-1)
    assert steps.max() <= 0.25 + 1e-4  # one forward step at most between frames
    dyaw = np.abs((np.diff(traj.pose[..., 2], axis=1) + np.pi) % (2 * np.pi) - np.pi)
    assert dyaw.max() <= np.radians(10) + 1e-4
    assert (steps > 0.2).sum() >= 10  # it walks, not only turns
    assert float(traj.depth[traj.depth > 0].min()) > 0.05


def test_cache_round_trip_and_subsets(cached):
    folder, traj = cached
    loaded = load_trajectories(folder)
    np.testing.assert_array_equal(loaded.rgb, traj.rgb)
    src = TrajectoryBatchSource([folder], frames=6, window=12)
    batch = src.sample(3, np.random.default_rng(0)).validate()
    assert batch.rgb.shape == (3, 6, 3, 32, 32)
    assert np.allclose(batch.pose[:, 0].numpy(), 0.0, atol=1e-6)  # first frame is the map origin
    d = src.draw(np.random.default_rng(1))
    assert d.novel_pose.shape == (6, 3)
    # relative poses compose back to the world poses
    world = d.T_world_map.compose(Pose2D(*map(float, d.pose[-1])))
    assert any(np.allclose(world.as_array()[:2], p[:2], atol=1e-5) for p in traj.pose.reshape(-1, 3))


def test_missing_cache_is_a_clear_error(tmp_path):
    with pytest.raises(FileNotFoundError, match="no cached trajectories"):
        load_trajectories(tmp_path / "nope")
    with pytest.raises(ValueError, match="at least one"):
        TrajectoryBatchSource([])


def test_cache_job_rerecords_trajectories_of_another_generator_version(cached, tmp_path, monkeypatch):
    """``_job`` reuses a scene's cached trajectories only when they were recorded in the current scene generator's
    geometry (a cache made from an older scene would train on a house the benchmarks no longer see)."""
    import json

    from rnr_viz.scene import splits
    from rnr_viz.scene.procedural import GENERATOR_VERSION
    from rnr_viz.training import data

    folder, traj = cached
    recorded: list[int] = []
    monkeypatch.setattr(splits, "scene_path", lambda split, seed, root=None: folder.parent / "box.glb")
    monkeypatch.setattr(data, "record_scene", lambda path, seed, cfg: recorded.append(seed) or traj)
    cfg = TrajectoryConfig(trajectories=2, steps=30, image_hw=(32, 32))
    target = tmp_path / "test" / "apt_3000"
    save_trajectories(traj, target, {"split": "test", "seed": 3000})  # no generator_version: an old cache

    meta = data._job(("test", 3000, str(tmp_path), cfg))
    assert recorded == [3000] and meta["generator_version"] == GENERATOR_VERSION
    assert json.loads((target / "meta.json").read_text())["generator_version"] == GENERATOR_VERSION
    data._job(("test", 3000, str(tmp_path), cfg))
    assert recorded == [3000]  # current: reused
