"""The agent-step benchmark's summary of per-step module timings."""

import pytest

from rnr_viz.benchmarks.agent_step import _summarise


def test_summary_counts_modules_when_run_and_rates_from_the_totals():
    steps = [{"mapping": 20.0, "total": 50.0}, {"mapping": 22.0, "last_mile": 60.0, "total": 100.0},
             {"mapping": 21.0, "total": 150.0}]
    rows, total = _summarise(steps)
    by = {r["module"]: r for r in rows}
    assert set(by) == {"mapping", "last_mile", "total"}
    assert by["last_mile"]["runs"] == 1 and by["last_mile"]["median_ms_when_run"] == 60.0
    assert by["last_mile"]["median_ms_all_steps"] == 0.0 and by["last_mile"]["mean_ms_all_steps"] == pytest.approx(20.0)
    assert by["mapping"]["median_ms_all_steps"] == 21.0
    assert total["steps"] == 3 and total["median_ms"] == 100.0 and total["mean_ms"] == pytest.approx(100.0)
    assert total["hz_median"] == pytest.approx(10.0) and total["hz_mean"] == pytest.approx(10.0)
