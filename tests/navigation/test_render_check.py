"""The render-and-compare goal check with the shipped autoencoder on a procedural apartment: the map of a look-around
renders the goal view at the true goal pose within the depth threshold and not at a wrong heading."""

import math

import numpy as np
import pytest
import torch

from rnr_viz.geometry.camera import Intrinsics
from rnr_viz.geometry.transforms import Pose2D
from rnr_viz.model.rnr_map import default_weights_path, load_checkpoint
from rnr_viz.navigation.parts import to_tensors
from rnr_viz.navigation.render_check import GoalRenderCheck, RenderCheckConfig


@pytest.fixture(scope="module")
def spin_map():
    from rnr_viz.scene.procedural import generate_apartment
    from rnr_viz.scene.simulator import SimConfig, Simulator

    torch.set_num_threads(1)
    sim = Simulator(generate_apartment(23), SimConfig())
    model = load_checkpoint(default_weights_path())
    s = sim.sample_navigable_pose(np.random.default_rng(0), min_clearance=0.5)
    start = Pose2D(s.x, s.z, 0.0)
    K = Intrinsics.from_hfov(128, 128)
    state = model.new_map()
    for i in range(0, 36, 2):  # a look-around in 20 deg steps
        p = Pose2D(start.x, start.z, math.radians(10 * i))
        r, d = to_tensors(*sim.observe(p))
        with torch.no_grad():
            state = model.integrate(state, r, d, torch.tensor(start.inverse().compose(p).as_array(),
                                                              dtype=torch.float32), K)
    return sim, model, state, start


@pytest.mark.parametrize("yaw", [0.3, 3.0, 4.5])
def test_true_pose_passes_wrong_heading_fails(spin_map, yaw):
    sim, model, state, start = spin_map
    goal = Pose2D(start.x, start.z, yaw)  # between the look-around's headings: not an embedded view
    check = GoalRenderCheck(*sim.observe(goal))
    rel = start.inverse().compose(goal)  # the goal camera in the map frame
    right = check.check(model, state, rel)
    wrong = check.check(model, state, Pose2D(rel.x, rel.z, rel.yaw + math.pi))
    assert right.ok and right.depth_l1 < 0.35 and right.rendered > 0.9, right
    assert not wrong.ok and wrong.depth_l1 > 2 * right.depth_l1, wrong
    assert "depth L1" in right.reason


def test_unobserved_map_gives_no_verdict(spin_map):
    sim, model, _, start = spin_map
    check = GoalRenderCheck(*sim.observe(start), cfg=RenderCheckConfig(size=32))
    res = check.check(model, model.new_map(), Pose2D.identity())
    assert res.ok and np.isnan(res.depth_l1) and res.rendered == 0.0 and "no verdict" in res.reason


def test_mismatched_goal_sizes_are_refused():
    with pytest.raises(ValueError, match="differ"):
        GoalRenderCheck(np.zeros((64, 64, 3), np.uint8), np.zeros((32, 32), np.float32))
