"""The tracking benchmark saves finished trajectories and a rerun with the same configuration resumes from them."""

import numpy as np

from rnr_viz.benchmarks import tracking


def _result(idx: int) -> dict:
    rng = np.random.default_rng(idx)
    return {"scene": 7, "idx": idx, "gt": rng.normal(size=(5, 3)), "raw": rng.normal(size=(5, 3)),
            "est": rng.normal(size=(5, 3)), "ms": [1.5, 2.5, 3.0, 4.0], "skipped": 1}


def test_part_round_trip_is_exact(tmp_path):
    r = _result(3)
    tracking.save_part(tmp_path, "abc", r)
    back = tracking.load_part(tmp_path, "abc", 3)
    assert back is not None and back["scene"] == 7 and back["idx"] == 3 and back["skipped"] == 1
    for k in ("gt", "raw", "est"):
        np.testing.assert_array_equal(back[k], r[k])
    assert back["ms"] == r["ms"]
    assert tracking.load_part(tmp_path, "abc", 4) is None  # missing trajectory: run it
    assert tracking.load_part(tmp_path, "other", 3) is None  # another configuration: never mixed in
    assert not list(tmp_path.rglob("*.tmp.npz"))


def test_config_key_changes_with_tracker_settings_and_weights(tmp_path):
    w1, w2 = tmp_path / "a.pt", tmp_path / "b.pt"
    w1.write_bytes(b"weights-1")
    w2.write_bytes(b"weights-2")
    base = tracking._config_key({"pixels": 200}, str(w1), 300, 0)
    assert base == tracking._config_key({"pixels": 200}, str(w1), 300, 0)
    assert base != tracking._config_key({"pixels": 100}, str(w1), 300, 0)
    assert base != tracking._config_key({"pixels": 200}, str(w2), 300, 0)
    assert base != tracking._config_key({"pixels": 200}, str(w1), 200, 0)
    assert base != tracking._config_key({"pixels": 200}, str(w1), 300, 1)
    assert base == tracking._config_key({"pixels": 200}, str(w1), 300, 0, "test")
    assert base != tracking._config_key({"pixels": 200}, str(w1), 300, 0, "val")


def test_oracle_calibration_removes_a_pure_bias_exactly():
    import math

    from rnr_viz.geometry.transforms import Pose2D

    bias = {"forward": np.array([0.003, -0.001, 0.0]), "left": np.array([0.002, 0.02, math.radians(0.2)]),
            "right": np.array([0.002, -0.02, 0.0])}
    nominal = {"forward": (0.25, 0.0, 0.0), "left": (0.0, 0.0, math.radians(11)), "right": (0.0, 0.0, math.radians(-11))}
    gt, raw = [Pose2D.identity()], [Pose2D.identity()]
    for i in range(30):
        m = ("forward", "left", "forward", "right")[i % 4]
        gt.append(gt[-1].compose(Pose2D.from_odometry(*nominal[m])))
        raw.append(raw[-1].compose(Pose2D.from_odometry(*(np.asarray(nominal[m]) + bias[m]))))
    gt_a, raw_a = np.stack([p.as_array() for p in gt]), np.stack([p.as_array() for p in raw])
    assert np.abs(raw_a - gt_a).max() > 0.05
    np.testing.assert_allclose(tracking.oracle_calibrated(raw_a, bias), gt_a, atol=1e-9)


def test_odometry_bias_is_the_sensor_mixture_mean():
    import math

    from rnr_viz.scene.noise import load_noise_models, odometry_bias

    b = odometry_bias()
    g = load_noise_models()["sensor_noise_left"]
    mean = (np.asarray(g.weights)[:, None] * np.asarray(g.means)).sum(0)
    np.testing.assert_allclose(b["left"], [mean[0], mean[1], math.radians(mean[2])])
    assert 0.015 < b["left"][1] < 0.025 and -0.025 < b["right"][1] < -0.015  # ~2 cm sideways reported on turns
    np.testing.assert_allclose(odometry_bias(level=0.5)["left"], 0.5 * b["left"])
