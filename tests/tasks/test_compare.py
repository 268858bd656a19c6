"""Agent comparison on shared episodes: intersection, per-path-type SR and the paired difference."""

import json
import math
from dataclasses import asdict
from pathlib import Path

import pytest

from rnr_viz.tasks.compare import common, comparison_table, discordant, format_p, main, sign_test_p
from rnr_viz.tasks.runner import EpisodeResult


def _row(eid: str, path_type: str, ok: float) -> EpisodeResult:
    return EpisodeResult(eid, "s.glb", f"{path_type}_easy", path_type, "easy", ok, ok, ok * 0.5, ok * 0.5, 0.5,
                         0.2, 0.2, 3.0, 2.0, 50, True, 1.0)


def _write(path: Path, rows: list[EpisodeResult]) -> Path:
    path.write_text("".join(json.dumps(asdict(r)) + "\n" for r in rows))
    return path


def test_common_and_table(tmp_path: Path) -> None:
    a = [_row("e1", "straight", 1), _row("e2", "curved", 1), _row("e3", "curved", 0), _row("e4", "curved", 1)]
    b = [_row("e1", "straight", 0), _row("e2", "curved", 1), _row("e3", "curved", 0)]  # no e4
    shared = common({"a": a, "b": b})
    assert [r.episode_id for r in shared["a"]] == ["e1", "e2", "e3"]
    table = comparison_table({"a": a, "b": b})
    lines = [l for l in table.splitlines() if l.startswith("| b ")]
    overall = next(l for l in lines if "| overall " in l)
    assert "33.3 [" in overall and "-33.3" in overall  # b: 1 of 3; a on the same 3: 2 of 3
    curved = next(l for l in lines if "| curved " in l)
    assert "50.0 [" in curved and "+0.0" in curved
    pa, pb = _write(tmp_path / "a.jsonl", a), _write(tmp_path / "b.jsonl", b)
    out = tmp_path / "t.md"
    assert main([f"a={pa}", f"b={pb}", "--out", str(out)]) == out.read_text().strip()
    with pytest.raises(ValueError, match="share no episode"):
        common({"a": a[:1], "b": b[1:]})
    with pytest.raises(SystemExit):
        main(["nonsense"])


def test_sign_test_exact() -> None:
    assert sign_test_p(0, 0) == 1.0
    assert sign_test_p(3, 3) == 1.0
    assert sign_test_p(5, 0) == pytest.approx(2 / 32)  # both tails of Binomial(5, 1/2) at the extremes
    assert sign_test_p(10, 3) == pytest.approx(2 * sum(math.comb(13, i) for i in range(4)) / 2 ** 13)
    assert sign_test_p(10, 3) == pytest.approx(756 / 8192)  # (1 + 13 + 78 + 286) * 2 / 2^13
    assert sign_test_p(1, 9) == sign_test_p(9, 1)


def test_discordant_pairs_by_id() -> None:
    base = [_row("e1", "curved", 1), _row("e2", "curved", 0), _row("e3", "curved", 0), _row("e4", "curved", 1)]
    other = [_row("e4", "curved", 0), _row("e3", "curved", 1), _row("e2", "curved", 1), _row("e9", "curved", 1)]
    assert discordant(base, other) == (2, 1)  # e2, e3 gained; e4 lost; e9 unpaired
    table = comparison_table({"base": base, "other": other})
    curved = next(l for l in table.splitlines() if l.startswith("| other ") and "| curved " in l)
    assert "| 2 / 1 " in curved and f"| {format_p(sign_test_p(2, 1))} " in curved


def test_format_p_never_prints_zero() -> None:
    assert format_p(1.0) == "1.000"
    assert format_p(0.0289) == "0.029"
    assert format_p(0.001) == "0.001"
    assert format_p(0.000256) == "0.00026"
    assert format_p(sign_test_p(53, 21)) == "0.00026"


def test_groups_without_episodes_are_left_out() -> None:
    base = [_row("e1", "curved", 1), _row("e2", "curved", 0)]
    other = [_row("e1", "curved", 0), _row("e2", "curved", 1)]
    table = comparison_table({"base": base, "other": other})
    assert "straight" not in table and "nan" not in table
    assert sum("| curved " in l for l in table.splitlines()) == 2


def test_a_run_in_several_files_is_merged(tmp_path: Path) -> None:
    base = [_row("e1", "straight", 1), _row("e2", "curved", 1), _row("e3", "curved", 0)]
    half1 = _write(tmp_path / "h1.jsonl", [_row("e1", "straight", 0), _row("e2", "curved", 0)])
    half2 = _write(tmp_path / "h2.jsonl", [_row("e2", "curved", 1), _row("e3", "curved", 1)])  # e2 again: wins
    pb = _write(tmp_path / "base.jsonl", base)
    table = main([f"base={pb}", f"halves={half1},{half2}"])
    overall = next(l for l in table.splitlines() if l.startswith("| halves ") and "| overall " in l)
    assert "| 3 " in overall and "66.7 [" in overall  # e1 failed, e2 (second file) and e3 succeeded
    assert "| 1 / 1 " in overall  # e3 gained, e1 lost
    with pytest.raises(SystemExit, match="nope.jsonl"):
        main([f"base={pb}", f"halves={half1},{tmp_path / 'nope.jsonl'}"])
