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
