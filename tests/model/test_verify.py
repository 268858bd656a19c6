"""Render verification of F_loc's peaks: peak picking, candidate poses, and the renderer telling peaks apart."""

import math

import numpy as np
import pytest
import torch

from rnr_viz.geometry.camera import Intrinsics
from rnr_viz.geometry.transforms import Pose2D
from rnr_viz.model.localizer import LocalizationResult
from rnr_viz.model.rnr_map import default_weights_path, load_checkpoint
from rnr_viz.model.verify import (VerifyConfig, candidate_poses, coarse_target, heatmap_peaks, refine_pose,
                                  render_losses, verify_peaks)
from rnr_viz.scene.renderer import Renderer

CELLS, R = 128, 18


def cell_of(x: float, z: float) -> tuple[int, int]:
    """(row, col) of the cell whose centre is (x, z) (map conventions: x = (col - 64) * 0.25)."""
    return int(round(z / 0.25)) + CELLS // 2, int(round(x / 0.25)) + CELLS // 2


def two_peak_result(wrong: tuple[float, float], right: tuple[float, float], yaw_bin: int) -> LocalizationResult:
    """A heatmap with 0.6 on the wrong cell and 0.4 on the right one; every cell's best rotation is ``yaw_bin``."""
    heat = np.zeros((CELLS, CELLS))
    heat[cell_of(*wrong)], heat[cell_of(*right)] = 0.6, 0.4
    rot = np.zeros((R, CELLS, CELLS), dtype=np.float32)
    rot[yaw_bin] = 1.0
    return LocalizationResult(heat, cell_of(*wrong), wrong, 0.0, 0.0, rot)


def test_heatmap_peaks_suppress_neighbours_and_skip_empty_cells():
    heat = np.zeros((20, 20))
    heat[5, 5], heat[5, 7], heat[12, 12], heat[0, 19] = 0.5, 0.3, 0.15, 0.05
    assert heatmap_peaks(heat, 5, 2) == [(5, 5), (12, 12), (0, 19)]  # (5, 7) lies within 2 cells of (5, 5)
    assert heatmap_peaks(heat, 5, 1) == [(5, 5), (5, 7), (12, 12), (0, 19)]
    assert heatmap_peaks(heat, 2, 1) == [(5, 5), (5, 7)]


def test_candidate_poses_take_each_peaks_cell_centre_and_best_rotation():
    res = two_peak_result((3.25, 1.0), (2.5, 3.5), yaw_bin=2)
    cands = candidate_poses(res, VerifyConfig(peaks=3, yaw_offsets_deg=(-10.0, 0.0, 10.0)), 0.25)
    assert cands.shape == (2, 3, 3)  # only two cells carry probability
    np.testing.assert_allclose(cands[0, :, :2], [[3.25, 1.0]] * 3, atol=1e-9)
    np.testing.assert_allclose(cands[1, :, :2], [[2.5, 3.5]] * 3, atol=1e-9)
    np.testing.assert_allclose(np.degrees(cands[1, :, 2]), [30.0, 40.0, 50.0], atol=1e-9)
    with pytest.raises(ValueError, match="rotation scores"):
        candidate_poses(LocalizationResult(res.heatmap, (0, 0), (0.0, 0.0), 0.0, 0.0), VerifyConfig(), 0.25)
    with pytest.raises(ValueError, match="peaks"):
        VerifyConfig(peaks=0)


@pytest.fixture(scope="module")
def box_map(box_room):
    """Shipped weights, a map of the box room from 3 places x 8 headings, and a query (rgb, depth, pose) at one of them."""
    model = load_checkpoint(default_weights_path()).eval()
    K = Intrinsics.from_hfov(128, 128)
    r = Renderer(box_room, K)
    state = model.new_map()
    query = Pose2D(2.5, 3.5, math.radians(40.0))
    for x, z in ((2.5, 3.5), (3.25, 1.0), (1.0, 2.5)):
        for yaw_deg in range(0, 360, 45):
            p = Pose2D(x, z, math.radians(yaw_deg))
            o = r.render(p.camera_matrix(box_room.floor_y))
            rgb = torch.from_numpy(o.rgb).permute(2, 0, 1).float() / 255.0
            with torch.no_grad():
                state = model.integrate(state, rgb, torch.from_numpy(o.depth).float(),
                                        torch.tensor(p.as_array(), dtype=torch.float32))
    o = r.render(query.camera_matrix(box_room.floor_y))
    rgb = torch.from_numpy(o.rgb).permute(2, 0, 1).float() / 255.0
    return model, state, rgb, torch.from_numpy(o.depth).float(), query


def test_verification_prefers_the_peak_the_query_was_taken_at(box_map):
    """F_loc's (planted) highest peak is 2.6 m off, the second is right."""
    model, state, rgb, depth, _ = box_map
    res = two_peak_result((3.25, 1.0), (2.5, 3.5), yaw_bin=2)
    v = verify_peaks(model, state, res, rgb, depth, VerifyConfig(peaks=3, resolution=0, margin=0.0, refine_stages=()))  # 200 px
    assert v.peak == 1 and v.xz == pytest.approx((2.5, 3.5)) and v.unrefined is None
    assert v.losses.shape == (2, 3) and v.losses[1].min() < v.losses[0].min()
    coarse = verify_peaks(model, state, res, rgb, depth)  # defaults: 16 x 16, margin
    assert coarse.peak == 1 and coarse.losses.shape == (2, 3)
    assert coarse.losses[1].min() < (1.0 - VerifyConfig().margin) * coarse.losses[0].min()
    strict = verify_peaks(model, state, res, rgb, depth, VerifyConfig(margin=0.99, refine_stages=()))
    assert strict.peak == 0 and strict.yaw == pytest.approx(float(strict.candidates[0, np.argmin(strict.losses[0]), 2]))
    v1 = verify_peaks(model, state, res, rgb, depth, VerifyConfig(peaks=1, refine_stages=()))
    assert v1.peak == 0 and v1.xz == pytest.approx((3.25, 1.0))  # one peak: nothing to choose from


STAGES = ((0.2, 6.0), (0.1, 4.0), (0.05, 2.0), (0.025, 1.0))


def test_pose_search_finds_the_minimum_of_a_bowl():
    """On a separable quadratic bowl the coarse-to-fine 3 x 3 x 3 search ends within half its last step of the
    minimum (reach: the sum of the steps), counts one batch of 27 poses per stage and never raises the loss."""
    target = np.array([1.03, -0.47, math.radians(5.0)])
    calls = []

    def bowl(poses: np.ndarray) -> np.ndarray:
        calls.append(len(poses))
        d = poses - target
        return d[:, 0] ** 2 + 2.0 * d[:, 1] ** 2 + 0.5 * d[:, 2] ** 2

    start = np.array([1.2, -0.2, math.radians(-3.0)])
    best, loss = refine_pose(bowl, start, STAGES)
    assert calls == [27] * len(STAGES)
    assert np.all(np.abs(best[:2] - target[:2]) <= 0.0125 + 1e-9), best
    assert abs(best[2] - target[2]) <= math.radians(0.5) + 1e-9
    assert loss == pytest.approx(float(bowl(best[None])[0])) and loss < float(bowl(start[None])[0])
    far = np.array([2.0, -0.47, target[2]])  # 0.97 m away: beyond the 0.375 m reach, it goes as far as it can
    assert refine_pose(bowl, far, STAGES)[0][0] == pytest.approx(2.0 - 0.375)
    same, inf = refine_pose(bowl, start, ())
    np.testing.assert_allclose(same, start)
    assert np.isinf(inf)
    wrapped, _ = refine_pose(lambda p: np.abs(p[:, 2] - 3.2), np.array([0.0, 0.0, 3.1]), STAGES)
    assert -math.pi <= wrapped[2] <= math.pi and wrapped[2] == pytest.approx(3.2 - 2 * math.pi, abs=math.radians(0.5))


def test_verification_with_the_pose_search(box_map):
    """The search starts from the chosen candidate (kept in ``unrefined``), within its reach, and lowers the render's
    loss; refining every peak still chooses the right one. (The box room's loss is too flat to ask for accuracy: its
    minimum lies off the true pose, unlike the apartments' (LOCALIZER_CARD.md, render verification).)"""
    model, state, rgb, depth, query = box_map
    res = two_peak_result((3.25, 1.0), (2.5, 3.5), yaw_bin=2)
    plain = verify_peaks(model, state, res, rgb, depth, VerifyConfig(refine_stages=(), resolution=16))
    finals = []
    for refine_all, choice_stages in ((False, 0), (True, 2), (True, len(STAGES))):
        cfg = VerifyConfig(refine_stages=STAGES, refine_all=refine_all, choice_stages=choice_stages, resolution=16)
        v = verify_peaks(model, state, res, rgb, depth, cfg)
        assert v.peak == 1
        finals.append((*v.xz, v.yaw))
        assert v.unrefined == pytest.approx((*plain.xz, plain.yaw))
        K, pix, gt_rgb, gt_depth = coarse_target(rgb, depth, VerifyConfig(resolution=16))
        pm = model.renderer.prepare(state.latents, state.counts)
        before, after = render_losses(model.renderer, pm, np.array([v.unrefined, [*v.xz, v.yaw]]), K, pix, gt_rgb,
                                      gt_depth, 10.0)
        assert after <= before  # the search never makes the render worse
        assert np.hypot(v.xz[0] - v.unrefined[0], v.xz[1] - v.unrefined[1]) <= 0.375 * math.sqrt(2) + 1e-9
    # the same peak chosen: searching its first stages before the choice and the rest after ends where searching
    # all of them after the choice does
    assert finals[1] == pytest.approx(finals[0]) and finals[2] == pytest.approx(finals[0])
    with pytest.raises(ValueError, match="refine_stages"):
        VerifyConfig(refine_stages=((0.0, 1.0),))
    with pytest.raises(ValueError, match="choice_stages"):
        VerifyConfig(choice_stages=-1)
