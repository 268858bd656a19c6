"""Resumable evaluation: an interrupted JSONL run is continued, not redone; the process executor runs jobs."""

import json

import pytest

from rnr_viz.eval import (EpisodeError, EvalConfig, ProcessExecutor, SerialExecutor, make_executor, read_results_jsonl,
                          run_resumable)
from rnr_viz.geometry.transforms import Pose2D
from rnr_viz.tasks.episodes import Episode
from rnr_viz.tasks.runner import EpisodeResult


def _ep(i: int) -> Episode:
    return Episode(f"e{i}", "none.glb", Pose2D(0, 0, 0), Pose2D(1, 0, 0), 0.0, 2.0, 2.0, "straight", "easy")


def _res(e: Episode) -> EpisodeResult:
    return EpisodeResult(e.episode_id, e.scene_id, e.split, e.path_type, e.difficulty, 1.0, 1.0, 1.0, 1.0, 1.0,
                         0.1, 0.1, 2.0, 2.0, 10, True, 0.01)


class FakeExecutor:
    """Records which episodes it was asked to run; optionally 'crashes' after k results."""

    def __init__(self, crash_after: int | None = None) -> None:
        self.crash_after, self.seen = crash_after, []

    def run(self, episodes, cfg):
        for k, e in enumerate(episodes):
            if self.crash_after is not None and k == self.crash_after:
                raise KeyboardInterrupt
            self.seen.append(e.episode_id)
            yield _res(e)


def test_resume_continues(tmp_path):
    eps = [_ep(i) for i in range(6)]
    jsonl = tmp_path / "run.episodes.jsonl"
    first = FakeExecutor(crash_after=2)
    with pytest.raises(KeyboardInterrupt):
        run_resumable(eps, EvalConfig(), first, jsonl)
    assert [r.episode_id for r in read_results_jsonl(jsonl)] == ["e0", "e1"]
    with open(jsonl, "a") as f:
        f.write('{"episode_id": "e2", "sc')  # a line torn by the interruption is ignored
    second = FakeExecutor()
    out = run_resumable(eps, EvalConfig(), second, jsonl)
    assert second.seen == ["e2", "e3", "e4", "e5"]
    assert [r.episode_id for r in out] == [e.episode_id for e in eps]
    third = FakeExecutor()
    run_resumable(eps, EvalConfig(), third, jsonl)
    assert third.seen == []
    ids = [json.loads(line)["episode_id"] for line in jsonl.read_text().splitlines() if line.endswith("}")]
    assert sorted(ids) == [e.episode_id for e in eps]


def test_executors():
    assert isinstance(make_executor(1), SerialExecutor) and isinstance(make_executor(2), ProcessExecutor)
    with pytest.raises(ValueError):
        make_executor(0)


def test_agent_thresholds_are_cli_flags():
    """``--nav.*`` reaches the agent the evaluation builds (the look off, a stricter corroboration)."""
    import tyro

    from rnr_viz.eval import AGENTS

    cfg = tyro.cli(EvalConfig, args=["--agent", "rnr", "--nav.latent-look", "--nav.corroborated-inliers", "12"])
    assert cfg.nav.latent_look is True and cfg.nav.corroborated_inliers == 12
    agent = AGENTS["rnr_no_latent"].make(None, cfg)
    assert agent.cfg.latent_look is True and agent.cfg.exploration.mode == "exploration"
    assert EvalConfig().nav.latent_look is False and EvalConfig().nav.corroborated_inliers == 20


class ErrorExecutor:
    """Fails every episode whose id is in ``bad`` (as the real executors report a failed episode)."""

    def __init__(self, bad: set[str]) -> None:
        self.bad = bad

    def run(self, episodes, cfg):
        for e in episodes:
            yield EpisodeError(e.episode_id, "ValueError: boom") if e.episode_id in self.bad else _res(e)


def test_a_failing_episode_is_reported_and_the_others_run(tmp_path):
    eps = [_ep(i) for i in range(4)]
    jsonl = tmp_path / "run.episodes.jsonl"
    errors: list[EpisodeError] = []
    out = run_resumable(eps, EvalConfig(), ErrorExecutor({"e1"}), jsonl, errors=errors)
    assert [r.episode_id for r in out] == ["e0", "e2", "e3"]
    assert errors == [EpisodeError("e1", "ValueError: boom")]
    assert [r.episode_id for r in read_results_jsonl(jsonl)] == ["e0", "e2", "e3"]  # e1 is retried on resume
    again = FakeExecutor()
    run_resumable(eps, EvalConfig(), again, jsonl)
    assert again.seen == ["e1"]


def test_serial_executor_turns_a_missing_scene_into_an_episode_error():
    (res,) = list(SerialExecutor().run([_ep(0)], EvalConfig(agent="random")))
    assert isinstance(res, EpisodeError) and res.episode_id == "e0" and "none.glb" in res.error


def test_missing_look_weights_fail_before_any_episode(tmp_path):
    from rnr_viz.eval import main

    with pytest.raises(FileNotFoundError, match="--look-weights"):
        main(EvalConfig(agent="rnr", look_weights=tmp_path / "nope.pt", out=tmp_path / "r.json"))
    assert not (tmp_path / "r.episodes.jsonl").exists()


def _ep_in(i: int, split: str, scene: str) -> Episode:
    path_type, difficulty = split.split("_")
    return Episode(f"{split}-{scene}-{i}", scene, Pose2D(0, 0, 0), Pose2D(1, 0, 0), 0.0, 2.0, 2.0, path_type,
                   difficulty)


def test_interleave_spreads_every_prefix_over_splits_and_scenes():
    from rnr_viz.eval import interleave

    eps = ([_ep_in(i, "straight_easy", "a.glb") for i in range(3)] + [_ep_in(i, "straight_easy", "b.glb")
                                                                        for i in range(2)]
           + [_ep_in(i, "curved_hard", "c.glb") for i in range(4)])
    out = interleave(eps)
    assert sorted(e.episode_id for e in out) == sorted(e.episode_id for e in eps)
    assert [e.episode_id for e in out] == [
        "straight_easy-a.glb-0", "curved_hard-c.glb-0", "straight_easy-b.glb-0", "curved_hard-c.glb-1",
        "straight_easy-a.glb-1", "curved_hard-c.glb-2", "straight_easy-b.glb-1", "curved_hard-c.glb-3",
        "straight_easy-a.glb-2"]
    assert interleave([]) == []


def test_interleaved_run_starts_in_round_robin_and_reports_in_file_order(tmp_path):
    eps = [_ep_in(i, "straight_easy", "a.glb") for i in range(2)] + [_ep_in(i, "curved_hard", "c.glb")
                                                                     for i in range(2)]
    ex = FakeExecutor()
    out = run_resumable(eps, EvalConfig(order="interleave"), ex, tmp_path / "run.jsonl")
    assert ex.seen == ["straight_easy-a.glb-0", "curved_hard-c.glb-0", "straight_easy-a.glb-1",
                       "curved_hard-c.glb-1"]
    assert [r.episode_id for r in out] == [e.episode_id for e in eps]


def test_nav_agents_plan_their_end_game_against_the_evaluation_step_limit(monkeypatch):
    """The end game's budget (``NavAgentConfig.episode_steps``) is the evaluation's ``max_steps``."""
    import rnr_viz.navigation.nav_factory as factory
    from rnr_viz.eval import AGENTS

    seen = {}
    monkeypatch.setattr(factory, "make_nav_agent", lambda *a, cfg=None, **k: seen.setdefault("cfg", cfg))
    AGENTS["rnr"].make(None, EvalConfig(agent="rnr", max_steps=321))
    assert seen["cfg"].episode_steps == 321 and seen["cfg"].endgame_steps == EvalConfig().nav.endgame_steps > 0


def test_threads_sets_the_serial_executors_torch_threads_and_is_validated(tmp_path):
    import torch

    from rnr_viz.eval import main

    before = torch.get_num_threads()
    try:
        list(SerialExecutor().run([_ep(0)], EvalConfig(agent="random", threads=1)))
        assert torch.get_num_threads() == 1
    finally:
        torch.set_num_threads(before)
    with pytest.raises(ValueError, match="--threads must be >= 1"):
        main(EvalConfig(agent="random", threads=0, out=tmp_path / "r.json"))
    assert not (tmp_path / "r.episodes.jsonl").exists()
