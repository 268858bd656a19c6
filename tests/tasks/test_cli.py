"""The episode-generation and evaluation CLIs end to end on one small procedural apartment."""

import gzip
import json
from pathlib import Path

import pytest

from rnr_viz import eval as rnr_eval
from rnr_viz.tasks.episodes import SPLITS, count_by_split, load_episodes
from rnr_viz.tasks.make_episodes import MakeEpisodesConfig, spread
from rnr_viz.tasks.make_episodes import main as make_main


def test_spread() -> None:
    assert spread(100, 12) == [9] * 4 + [8] * 8
    assert sum(spread(7, 3)) == 7
    with pytest.raises(ValueError, match="at least one scene"):
        spread(5, 0)


def test_make_episodes_then_eval(tmp_path: Path, capsys) -> None:
    out = tmp_path / "eps.json.gz"
    make_main(MakeEpisodesConfig(split="test", per_split=2, max_scenes=1, scene_root=str(tmp_path / "scenes"),
                                 out=out))
    eps = load_episodes(out)
    assert count_by_split(eps) == dict.fromkeys(SPLITS, 2)
    assert all(e.scene_id.endswith("test/apt_3000.glb") for e in eps)
    assert "straight_hard" in capsys.readouterr().out
    res_path = tmp_path / "res" / "eval_oracle.json"
    payload = rnr_eval.main(rnr_eval.EvalConfig(agent="oracle", episodes=out, out=res_path, limit=6))
    assert payload["summary"]["overall"]["n"] == 6
    assert payload["summary"]["overall"]["sr_habitat"] == 1.0
    saved = json.loads(res_path.read_text())
    assert saved["config"]["agent"] == "oracle" and saved["results"]["n_episodes"] == 6
    with gzip.open(tmp_path / "res" / "eval_oracle.episodes.json.gz", "rt") as f:
        rows = json.load(f)
    assert len(rows) == 6 and {"episode_id", "success_nrns", "spl_habitat", "seconds"} <= set(rows[0])
    assert "overall" in saved["table"]


def test_eval_errors(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="unknown agent 'nope'"):
        rnr_eval.main(rnr_eval.EvalConfig(agent="nope", episodes=tmp_path / "x.json.gz"))
    with pytest.raises(FileNotFoundError, match="not found"):
        rnr_eval.resolve_scene(str(tmp_path / "missing.glb"))


def test_first_per_split() -> None:
    from types import SimpleNamespace

    eps = [SimpleNamespace(split=s, i=i) for i, s in enumerate(["a", "b", "a", "a", "c", "b", "b"])]
    got = rnr_eval.first_per_split(eps, 2)
    assert [e.i for e in got] == [0, 1, 2, 4, 5]
    assert rnr_eval.first_per_split(eps, None) == eps
    with pytest.raises(ValueError):
        rnr_eval.first_per_split(eps, 0)


def test_select_ids(tmp_path: Path) -> None:
    from types import SimpleNamespace

    eps = [SimpleNamespace(episode_id=f"e{i}") for i in range(5)]
    f = tmp_path / "ids.txt"
    f.write_text("e3\n# a comment\n\ne1  # why\n")
    assert [e.episode_id for e in rnr_eval.select_ids(eps, f)] == ["e1", "e3"]  # episode order
    assert rnr_eval.select_ids(eps, None) == eps
    f.write_text("e1\nnope\n")
    with pytest.raises(ValueError, match="1 ids not among"):
        rnr_eval.select_ids(eps, f)


def test_eval_cli_reports_a_bad_ids_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert rnr_eval.cli(["--ids-file", str(tmp_path / "missing.txt"), "--out", str(tmp_path / "o.json")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error:") and "missing.txt" in err and "Traceback" not in err
