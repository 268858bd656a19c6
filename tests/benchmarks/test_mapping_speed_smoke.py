"""The mapping_speed benchmark runs end to end (timings are not asserted: benchmarks hold the speed targets)."""

import json

from rnr_viz.benchmarks import mapping_speed


def test_mapping_speed_runs_and_reports_every_stage(tmp_path):
    out = mapping_speed.main(["--repeats", "1", "--threads", "1", "--results-dir", str(tmp_path)])
    stages = [r["stage"] for r in out["rows"]]
    assert "mapping step (encode + register)" in stages and "mapping step, bf16 encoder (opt-in)" in stages
    assert all(r["median_ms"] > 0 for r in out["rows"])
    assert 0.9 < out["bf16_vs_float32"]["mean_cosine"] <= 1.0 + 1e-6
    saved = json.loads((tmp_path / "mapping_speed.json").read_text())
    assert saved["config"]["bf16_vs_float32"] == out["bf16_vs_float32"]
