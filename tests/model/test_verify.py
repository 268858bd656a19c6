"""Render verification of F_loc's peaks: peak picking, candidate poses, and the renderer telling peaks apart."""

import math

import numpy as np
import pytest
import torch

from rnr_viz.geometry.camera import Intrinsics
from rnr_viz.geometry.transforms import Pose2D
from rnr_viz.model.localizer import LocalizationResult
from rnr_viz.model.rnr_map import default_weights_path, load_checkpoint
from rnr_viz.model.verify import VerifyConfig, candidate_poses, heatmap_peaks, verify_peaks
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


def test_verification_prefers_the_peak_the_query_was_taken_at(box_room):
    """Shipped weights, a map of the box room; F_loc's (planted) highest peak is 2.6 m off, the second is right."""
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
    res = two_peak_result((3.25, 1.0), (2.5, 3.5), yaw_bin=2)
    v = verify_peaks(model, state, res, rgb, torch.from_numpy(o.depth).float(),
                     VerifyConfig(peaks=3, resolution=0, margin=0.0))  # 200 sampled full-resolution pixels
    assert v.peak == 1 and v.xz == pytest.approx((2.5, 3.5))
    assert v.losses.shape == (2, 3) and v.losses[1].min() < v.losses[0].min()
    coarse = verify_peaks(model, state, res, rgb, torch.from_numpy(o.depth).float())  # defaults: 16 x 16, margin
    assert coarse.peak == 1 and coarse.losses.shape == (2, 3)
    assert coarse.losses[1].min() < (1.0 - VerifyConfig().margin) * coarse.losses[0].min()
    strict = verify_peaks(model, state, res, rgb, torch.from_numpy(o.depth).float(), VerifyConfig(margin=0.99))
    assert strict.peak == 0 and strict.yaw == pytest.approx(float(strict.candidates[0, np.argmin(strict.losses[0]), 2]))
    v1 = verify_peaks(model, state, res, rgb, torch.from_numpy(o.depth).float(), VerifyConfig(peaks=1))
    assert v1.peak == 0 and v1.xz == pytest.approx((3.25, 1.0))  # one peak: nothing to choose from
