"""Benchmark results record the commit the run started on, and the one at saving when they differ."""

import json

from rnr_viz.benchmarks.common import git_sha, save_results


def test_git_start_is_recorded_and_a_moved_checkout_is_flagged(tmp_path):
    path = save_results("x", {"a": 1}, [{"r": 2}], "| t |", tmp_path, git_start="abc1234")
    d = json.loads(path.read_text())
    assert d["git"] == "abc1234" and d["git_at_save"] == git_sha()
    assert d["config"] == {"a": 1} and d["results"] == [{"r": 2}]
    d2 = json.loads(save_results("y", {}, [], "", tmp_path).read_text())
    assert d2["git"] == git_sha() and "git_at_save" not in d2
