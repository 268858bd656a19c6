"""Simulator: motion and sliding, staying navigable, turning, odometry, noise switches and rendering hooks."""

import math
from dataclasses import dataclass

import numpy as np
import pytest

from rnr_viz.geometry.transforms import Pose2D, wrap_angle
from rnr_viz.scene.boxroom import make_box_room
from rnr_viz.scene.simulator import SimConfig, Simulator
from rnr_viz.scene.types import Action, Observation

ACTIONS = [Action.MOVE_FORWARD, Action.MOVE_FORWARD, Action.MOVE_FORWARD, Action.TURN_LEFT, Action.TURN_RIGHT,
           Action.STOP]


@dataclass(frozen=True)
class _Out:
    rgb: np.ndarray
    depth: np.ndarray
    face_id: np.ndarray


class FakeRenderer:
    """Records the camera poses it is asked for; returns constant images."""

    def __init__(self, hw: tuple[int, int] = (8, 6)) -> None:
        self.hw = hw
        self.calls: list[np.ndarray] = []

    def render(self, T_world_cam: np.ndarray) -> _Out:
        self.calls.append(np.array(T_world_cam))
        h, w = self.hw
        return _Out(np.full((h, w, 3), 7, np.uint8), np.full((h, w), 1.5, np.float32), np.zeros((h, w), np.int32))


@pytest.fixture(scope="module")
def room():
    return make_box_room()


def _random_walk(sim: Simulator, n: int, seed: int) -> list[Observation]:
    rng = np.random.default_rng(seed)
    obs = []
    for a in rng.integers(len(ACTIONS), size=n):
        o = sim.step(ACTIONS[a])
        assert sim.nav_grid.is_navigable_xz(o.gt_pose.x, o.gt_pose.z), (o.step, o.gt_pose)
        obs.append(o)
    return obs


@pytest.mark.parametrize("noise", [False, True])
def test_ten_thousand_random_actions_stay_navigable(room, noise):
    sim = Simulator(room, SimConfig(actuation_noise=noise, odometry_noise=noise, seed=3), render=False)
    sim.reset()
    obs = _random_walk(sim, 10_000, seed=4)
    poses = np.array([o.gt_pose.xz for o in obs])
    assert sim.nav_grid.is_navigable(poses).all()
    assert sim.step_count == 10_000 and obs[-1].step == 10_000
    assert any(o.collided for o in obs) and not all(o.collided for o in obs)
    # the walk explores the room rather than sticking to one spot
    assert np.ptp(poses[:, 0]) > 2.5 and np.ptp(poses[:, 1]) > 3.0


def test_step_before_reset(room):
    sim = Simulator(room, render=False)
    with pytest.raises(RuntimeError, match=r"step\(\) before reset\(\)"):
        sim.step(Action.MOVE_FORWARD)


@pytest.mark.parametrize("action, sign", [(Action.TURN_LEFT, 1.0), (Action.TURN_RIGHT, -1.0)])
def test_36_turns_return_to_start(room, action, sign):
    sim = Simulator(room, render=False)
    start = Pose2D(2.5, 3.0, 0.4)
    sim.reset(start)
    o = sim.step(action)
    assert o.gt_pose.yaw == pytest.approx(0.4 + sign * math.radians(10.0))
    assert o.collided is False
    for _ in range(35):
        o = sim.step(action)
    assert abs(wrap_angle(sim.pose.yaw - start.yaw)) < 1e-9
    assert (sim.pose.x, sim.pose.z) == (start.x, start.z)


def test_forward_in_open_space_and_into_walls(room):
    sim = Simulator(room, render=False)
    sim.reset(Pose2D(3.0, 3.5, math.radians(90.0)))  # facing -X (left of -Z)
    o = sim.step(Action.MOVE_FORWARD)
    assert o.gt_pose.x == pytest.approx(2.75) and o.gt_pose.z == pytest.approx(3.5) and o.collided is False
    assert o.odometry == pytest.approx((0.25, 0.0, 0.0))
    # head-on into the x = 0 wall: stops at the navigable border and reports a collision
    sim.reset(Pose2D(0.3, 3.5, math.radians(90.0)))
    o = sim.step(Action.MOVE_FORWARD)
    assert o.collided is True and 0.1 < o.gt_pose.x < 0.3 and o.gt_pose.z == pytest.approx(3.5)
    o2 = sim.step(Action.MOVE_FORWARD)
    assert o2.collided is True and o2.gt_pose.x == pytest.approx(o.gt_pose.x, abs=1e-9)
    # oblique (30 deg off the wall normal): slides along the wall, collided since it moved less than commanded
    sim.reset(Pose2D(0.3, 3.5, math.radians(60.0)))
    for _ in range(3):
        o = sim.step(Action.MOVE_FORWARD)
    assert o.collided is True
    assert sim.pose.z < 3.5 - 0.3  # kept moving along -Z while touching the wall
    assert sim.nav_grid.is_navigable(sim.pose.xz)


def test_odometry_composes_to_ground_truth_without_noise(room):
    sim = Simulator(room, render=False)
    o = sim.reset(Pose2D(2.0, 3.0, 1.0))
    assert o.odometry == (0.0, 0.0, 0.0) and o.step == 0
    est = o.gt_pose
    for o in _random_walk(sim, 500, seed=8):
        est = est.compose(Pose2D.from_odometry(*o.odometry))
    assert est.x == pytest.approx(sim.pose.x, abs=1e-9) and est.z == pytest.approx(sim.pose.z, abs=1e-9)
    assert abs(wrap_angle(est.yaw - sim.pose.yaw)) < 1e-9


def test_actuation_noise_keeps_odometry_exact_and_odometry_noise_breaks_it(room):
    sim = Simulator(room, SimConfig(actuation_noise=True, seed=1), render=False)
    est = sim.reset(Pose2D(2.0, 3.0, 0.0)).gt_pose
    for o in _random_walk(sim, 300, seed=2):
        est = est.compose(Pose2D.from_odometry(*o.odometry))
    assert est.x == pytest.approx(sim.pose.x, abs=1e-9) and est.z == pytest.approx(sim.pose.z, abs=1e-9)
    sim.set_noise(actuation=False, odometry=True)
    assert sim.noise == (False, True)
    est = sim.reset(Pose2D(2.0, 3.0, 0.0)).gt_pose
    for o in _random_walk(sim, 300, seed=2):
        est = est.compose(Pose2D.from_odometry(*o.odometry))
    assert math.hypot(est.x - sim.pose.x, est.z - sim.pose.z) > 0.01 or abs(wrap_angle(est.yaw - sim.pose.yaw)) > 0.01


def test_noisy_turn_means_and_stop(room):
    sim = Simulator(room, SimConfig(actuation_noise=True, seed=5), render=False)
    yaws = []
    for _ in range(400):
        sim.reset(Pose2D(2.5, 3.5, 0.0))
        yaws.append(sim.step(Action.TURN_LEFT).gt_pose.yaw)
    assert 11.0 < math.degrees(np.mean(yaws)) < 11.6
    sim.reset(Pose2D(2.5, 3.5, 0.0))
    o = sim.step(Action.STOP)
    assert o.gt_pose == Pose2D(2.5, 3.5, 0.0) and o.odometry == (0.0, 0.0, 0.0) and o.collided is False


def test_seeded_runs_repeat(room):
    cfg = SimConfig(actuation_noise=True, odometry_noise=True, seed=9)
    runs = []
    for _ in range(2):
        sim = Simulator(room, cfg, render=False)
        sim.reset()
        runs.append([(o.gt_pose, o.odometry) for o in _random_walk(sim, 200, seed=1)])
    assert runs[0] == runs[1]


def test_reset_validation_and_random_pose(room):
    sim = Simulator(room, render=False)
    with pytest.raises(ValueError, match="not navigable"):
        sim.reset(Pose2D(1.2, 1.1, 0.0))  # inside the box
    o = sim.reset()
    assert sim.is_navigable(o.gt_pose.xz) and o.rgb.shape == (128, 128, 3) and o.depth.dtype == np.float32
    p = sim.sample_navigable_pose(np.random.default_rng(0), min_clearance=1.0)
    assert sim.nav_grid.clearance_at(p.xz) >= 1.0
    with pytest.raises(RuntimeError, match="disabled"):
        sim.render_rgbd(np.eye(4))


def test_renderer_hook_and_queries(room):
    fake = FakeRenderer()
    cfg = SimConfig(camera_height=1.1)
    sim = Simulator(room, cfg, renderer=fake)
    pose = Pose2D(2.0, 3.0, 0.5)
    o = sim.reset(pose)
    assert o.rgb.shape == (8, 6, 3) and float(o.depth[0, 0]) == 1.5
    assert np.allclose(fake.calls[-1], pose.camera_matrix(room.floor_y, 1.1))
    rgb, depth = sim.observe(Pose2D(3.0, 3.0, 0.0))
    assert rgb.dtype == np.uint8 and len(fake.calls) == 2 and sim.pose == pose  # observing does not move
    assert sim.intrinsics.fx == pytest.approx(64.0) and sim.mesh is room
    d = sim.geodesic_distance(np.array([2.5, 2.0]), np.array([2.5, 4.0]))
    assert d == pytest.approx(2.0, rel=0.01)


def test_real_renderer_depth(room):
    pytest.importorskip("rnr_viz.scene.renderer")
    sim = Simulator(room, SimConfig(image_hw=(32, 32)))
    o = sim.reset(Pose2D(2.0, 2.5, 0.0))  # looking along -Z at the z = 0 wall, 2.5 m away
    assert o.rgb.shape == (32, 32, 3) and o.rgb.dtype == np.uint8
    assert o.depth[16, 16] == pytest.approx(2.5, abs=1e-3)
