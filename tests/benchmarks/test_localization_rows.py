"""The localization benchmark's F_loc rows: recall at the three radii and heading, from per-query records."""

import math

import pytest

from rnr_viz.benchmarks.localization import floc_rows


def test_floc_rows_count_recall_and_heading_from_the_records():
    recs = [{"err": e, "yaw_err": math.radians(y), "yaw_err_corr": math.radians(yc), "ms": ms}
            for e, y, yc, ms in [(0.1, 5, 5, 10.0), (0.4, 30, 10, 12.0), (0.9, 25, 25, 14.0), (2.0, 1, 1, 100.0)]]
    head, best = floc_rows("F_loc (loc", recs)
    assert head["method"] == "F_loc (loc, heading head)" and best["method"] == "F_loc (loc, heading best rotation)"
    assert (head["r@0.25m"], head["r@0.5m"], head["r@1m"]) == (0.25, 0.5, 0.75) and head["queries"] == 4
    assert head["heading<20deg"] == 0.5 and best["heading<20deg"] == 0.75
    assert head["ms_per_query"] == best["ms_per_query"] == pytest.approx(13.0)  # the median


def test_refine_stages_parse_from_the_command_line():
    import argparse

    import pytest

    from rnr_viz.benchmarks.localization import parse_stages

    assert parse_stages("0.2:6,0.1:4, 0.05:2") == ((0.2, 6.0), (0.1, 4.0), (0.05, 2.0))
    assert parse_stages("") == ()
    for bad in ("0.2", "0:1", "a:b", "0.1:-2"):
        with pytest.raises(argparse.ArgumentTypeError, match="STEP_M:YAW_DEG"):
            parse_stages(bad)


def test_a_negative_choice_stage_count_is_refused_before_any_work(capsys):
    from rnr_viz.benchmarks.localization import main

    with pytest.raises(SystemExit) as e:
        main(["--choice-stages", "-1"])
    assert e.value.code == 2 and "--choice-stages must be >= 0" in capsys.readouterr().err
