"""Tests of the viewer's mapping pipeline (stable PCA, integration pose), the session loop and recordings."""

import math

import numpy as np
import pytest

from rnr_viz.geometry.transforms import Pose2D
from rnr_viz.model.latent_map import LatentMap
from rnr_viz.scene.simulator import SimConfig, Simulator
from rnr_viz.scene.types import Action, SceneMesh
from rnr_viz.viewer.mapping import MapPipeline, MappingConfig, StablePca, _align_signs, camera_to_pose2d
from rnr_viz.viewer.records import Recording, RecordingFormatError
from rnr_viz.viewer.session import Session, random_episode

START = Pose2D(2.8, 4.0, 0.0)


def _session(box_room: SceneMesh, rnr_model, noise: bool = False) -> Session:
    sim = Simulator(box_room, SimConfig(actuation_noise=noise, odometry_noise=noise))
    return Session(sim, MapPipeline(rnr_model, sim.intrinsics))


def test_pca_basis_is_kept_between_refits_and_signs_align() -> None:
    rng = np.random.default_rng(0)
    lat = rng.normal(size=(8, 16, 16)).astype(np.float32)
    counts = np.zeros((16, 16), np.float32)
    counts[:8] = 1
    pca = StablePca(MappingConfig(pca_refit_every=5, pca_refit_growth=10.0))
    lmap = LatentMap(lat, counts, Pose2D.identity())
    img0 = pca.image(lmap, frames=1)
    basis = pca.basis
    img1 = pca.image(lmap, frames=2)
    assert pca.basis is basis and pca.refits == 1
    np.testing.assert_array_equal(img0, img1)
    flipped = (basis[0], -basis[1], -basis[2][::-1])
    aligned = _align_signs(basis, flipped)
    np.testing.assert_allclose(aligned[1], basis[1])
    np.testing.assert_allclose(aligned[2], basis[2])
    pca.image(lmap, frames=7)
    assert pca.refits == 2


def test_session_oracle_episode_records_every_step(box_room: SceneMesh, rnr_model) -> None:
    s = _session(box_room, rnr_model)
    ep = random_episode(s.sim, np.random.default_rng(1))
    rec0 = s.start(ep, "oracle")
    assert rec0.step == 0 and rec0.action == -1 and s.mapper.frames == 1
    while not s.done:
        s.tick()
    recs = s.recording.records
    assert [r.step for r in recs] == list(range(len(recs)))
    assert recs[-1].action == int(Action.STOP) and recs[-1].measures["success_nrns"] == 1.0
    assert s.mapper.frames == len(recs) - 1  # STOP adds no frame
    assert recs[0].snapshot == 0 and all(r.pca.shape == (128, 128, 3) for r in recs)
    assert "agent_ms" in recs[-2].timings_ms and s.hz["step_ms"] > 0


def test_odometry_dead_reckoning_follows_noisy_reports(box_room: SceneMesh, rnr_model) -> None:
    s = _session(box_room, rnr_model, noise=True)
    reported = []
    step = s.sim.step
    s.sim.step = lambda a: reported.append(step(a)) or reported[-1]  # spy on the observations the loop gets
    s.start(random_episode(s.sim, np.random.default_rng(2)), "manual", START)
    odo = START
    for a in (Action.MOVE_FORWARD, Action.TURN_LEFT, Action.MOVE_FORWARD):
        rec = s.tick(a)
        odo = odo.compose(Pose2D.from_odometry(*reported[-1].odometry))
    np.testing.assert_allclose(rec.odom_pose.as_array(), odo.as_array(), atol=1e-12)
    assert math.dist(rec.odom_pose.xz, rec.gt_pose.xz) > 1e-4
    with pytest.raises(ValueError, match="manual agent needs an action"):
        s.tick()


def test_map_is_registered_at_the_map_frame_pose(box_room: SceneMesh, rnr_model) -> None:
    sim = Simulator(box_room, SimConfig())
    obs = sim.reset(START)
    a = MapPipeline(rnr_model, sim.intrinsics)
    a.reset(START, 0.0)
    a.integrate(obs.rgb, obs.depth, a.world_to_map(obs.gt_pose))
    observed = a.latent_map().observed_mask()
    rows, cols = np.nonzero(observed)
    assert rows.mean() < 64  # the anchor looks towards row 0 (conventions): what it sees lies at rows < 64
    assert abs(cols.mean() - 64) < 20
    rgb, depth = a.render(Pose2D.identity(), sim.intrinsics.scaled(16, 16))
    assert rgb.shape == (16, 16, 3) and rgb.dtype == np.uint8 and depth.shape == (16, 16)


def test_camera_to_pose2d_inverts_camera_matrix() -> None:
    p = Pose2D(1.5, -2.0, 0.7)
    q = camera_to_pose2d(p.camera_matrix(0.0, 1.25))
    assert (q.x, q.z, q.yaw) == pytest.approx((p.x, p.z, p.yaw))


def test_recording_roundtrip_and_bad_file(box_room: SceneMesh, rnr_model) -> None:
    s = _session(box_room, rnr_model)
    s.start(random_episode(s.sim, np.random.default_rng(3)), "manual", START)
    for a in (Action.MOVE_FORWARD, Action.TURN_RIGHT):
        s.tick(a)
    s.finalize_snapshot()
    r = Recording.from_bytes(s.recording.to_bytes())
    assert [x.step for x in r.records] == [0, 1, 2] and len(r.snapshots) == 2
    assert r.episode == s.episode
    np.testing.assert_allclose(r.records[2].gt_pose.as_array(), s.last.gt_pose.as_array())
    np.testing.assert_array_equal(r.records[1].rgb, s.recording.records[1].rgb)
    np.testing.assert_array_equal(r.records[2].pca, s.recording.records[2].pca)
    with pytest.raises(RecordingFormatError, match="not an rnr-viz episode recording"):
        Recording.from_bytes(b"junk", "junk.npz")
