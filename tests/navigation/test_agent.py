"""The RNR-Map navigation agent end to end in the box room (random-init RNR-Map, no F_loc), and its F_stop gate."""

import math
from dataclasses import replace

import numpy as np
import pytest
import torch

from rnr_viz.geometry.grid import cell_to_map_xz
from rnr_viz.geometry.transforms import Pose2D
from rnr_viz.model.rnr_map import RNRMap
from rnr_viz.model.stopper import Stopper
from rnr_viz.navigation.agent import NavAgentConfig, RNRNavAgent
from rnr_viz.navigation.last_mile import LastMileConfig
from rnr_viz.navigation.parts import stop_prob_from_stopper
from rnr_viz.scene.types import Action
from rnr_viz.tasks.episodes import make_episode
from rnr_viz.tasks.measures import default_measures
from rnr_viz.tasks.runner import run_episode, step_episode


@pytest.fixture(scope="module")
def setup():
    from rnr_viz.scene.boxroom import make_box_room
    from rnr_viz.scene.simulator import SimConfig, Simulator

    torch.set_num_threads(1)
    sim = Simulator(make_box_room(), SimConfig())
    start, goal = Pose2D(3.0, 4.3, 0.0), Pose2D(2.0, 1.9, 0.0)  # goal 2.6 m ahead-left, visible from the start
    ep = make_episode("box_0", "box", start, goal, 0.0, sim.geodesic_distance(start.xz, goal.xz))
    torch.manual_seed(0)
    return sim, ep, RNRMap().eval()


def test_episode_reaches_goal(setup):
    """The whole loop (look-around, graph exploration, planning, F_stop, STOP) with a stub F_stop that fires within
    0.9 m of the goal (test-only, privileged); the real F_stop path and the last mile are tested separately."""
    sim, ep, model = setup

    def stub_stop(m, pose, q) -> float:
        return float(np.linalg.norm(sim.pose.xz - ep.goal.xz) < 0.9)

    agent = RNRNavAgent(model, NavAgentConfig(spin_steps=12, fstop_stop_prob=0.9, fstop_stop_steps=1,
                                              direct_align=False),  # else the spin finds the goal: no exploration
                        stop_prob_fn=stub_stop)
    res = run_episode(sim, agent, ep, max_steps=200)
    assert res.stopped and res.success_habitat == 1.0 and res.success_nrns == 1.0
    v = agent.view
    assert v.mode == "stop" and res.path_length > 1.0
    assert {"mapping", "occupancy", "stopper", "total"} <= set(v.timings_ms)
    assert len(v.nodes_xz) > 0 and len(v.scores["total"]) == len(v.nodes_xz)
    assert v.occupancy_cell == 0.05 and float(v.map_state.counts.sum()) > 0


def test_direct_alignment_finds_the_goal_from_the_look_around(setup):
    """No F_stop, no privileged stub: the last mile alone (keypoints, else direct alignment) finds the goal during
    the look-around, and the agent walks there and STOPs after a verifying match."""
    sim, ep, model = setup
    texts: list[str] = []
    # the random-init decoder renders nothing like the room (the render check, off by default, is tested below and
    # in test_render_check.py with the shipped weights)
    agent = RNRNavAgent(model, NavAgentConfig(spin_steps=12, render_check=False))
    for rec in step_episode(sim, agent, ep, default_measures(max_steps=200), max_steps=200):
        texts.append(agent.view.last_mile)
    m = rec.measures
    assert rec.action == Action.STOP and m["success_habitat"] == 1.0
    assert any("direct alignment" in t for t in texts), sorted(set(texts))[:10]


def test_weak_direct_alignment_does_not_verify_a_stop(setup):
    """``stop_min_ncc`` above 1: no direct-alignment match is strong enough to verify a STOP, so the agent, standing at
    the estimate, turns and looks (verify mode) instead of stopping on one. Keypoint estimates are off (no view has a
    million matches), else a keypoint match at the goal verifies the STOP and the case is not reached."""
    sim, ep, model = setup
    agent = RNRNavAgent(model, NavAgentConfig(spin_steps=12, render_check=False, stop_min_ncc=1.01,
                                              last_mile=LastMileConfig(min_matches=10**6)))
    modes, stop_texts = [], []
    for rec in step_episode(sim, agent, ep, default_measures(max_steps=120), max_steps=120):
        modes.append(agent.view.mode)
        if rec.action == Action.STOP:
            stop_texts.append(agent.view.last_mile)
    assert "verify" in modes
    assert not any("direct alignment" in t for t in stop_texts), stop_texts


def test_persistent_weak_alignments_verify_a_stop(setup):
    """``stop_persist_k``: with the NCC gate out of reach (above 1) the second weak verifying match on one estimate
    verifies the STOP (persistence), the first does not; with ``stop_persist_ncc`` out of reach too, none does."""
    sim, ep, model = setup
    cfg = NavAgentConfig(spin_steps=12, render_check=False, stop_min_ncc=1.01, stop_persist_k=2, stop_persist_ncc=0.0,
                         last_mile=LastMileConfig(min_matches=10**6))
    agent = RNRNavAgent(model, cfg)
    counts = []
    for rec in step_episode(sim, agent, ep, default_measures(max_steps=120), max_steps=120):
        counts.append(agent.weak_verifies)
    assert rec.action == Action.STOP and rec.measures["success_habitat"] == 1.0
    assert "verified by persistence: 2 matches" in agent.view.last_mile and "direct alignment" in agent.view.last_mile
    assert counts[-1] == 2 and 1 in counts[:-1]  # a first weak match was vetoed on an earlier step
    strict = RNRNavAgent(model, replace(cfg, stop_persist_ncc=1.01))
    recs = list(step_episode(sim, strict, ep, default_measures(max_steps=len(counts) + 10), max_steps=len(counts) + 10))
    assert all(r.action != Action.STOP for r in recs) and strict.weak_verifies == 0


def test_render_check_rejects_an_estimate_the_map_does_not_render(setup):
    """With the random-init decoder the map rendered at the (correct) goal estimate cannot match the goal view, so
    the check rejects it before the STOP: the agent explores on instead of stopping."""
    sim, ep, model = setup
    texts: list[str] = []
    agent = RNRNavAgent(model, NavAgentConfig(spin_steps=12, render_check=True))
    for rec in step_episode(sim, agent, ep, default_measures(max_steps=200), max_steps=200):
        texts.append(agent.view.last_mile)
        if rec.action == Action.STOP or texts[-1].startswith("rejected"):
            break
    assert rec.action != Action.STOP
    assert any(t.startswith("rejected: the map rendered at the estimate differs") for t in texts), sorted(set(texts))
    assert len(agent.rejected) >= 1


def test_fstop_gate_and_view(setup):
    sim, ep, model = setup
    closed = RNRNavAgent(model, NavAgentConfig(spin_steps=4, match_every=0), stop_prob_fn=lambda m, p, q: 0.0)
    recs = list(step_episode(sim, closed, ep, default_measures(max_steps=15), max_steps=15))
    assert closed.view.last_mile == "inactive" and closed.view.stop_prob == 0.0  # the gate never opened
    assert recs[-1].action != Action.STOP
    real = RNRNavAgent(model, NavAgentConfig(spin_steps=2), stop_prob_fn=stop_prob_from_stopper(Stopper().eval()))
    list(step_episode(sim, real, ep, default_measures(max_steps=6), max_steps=6))
    assert 0.0 <= real.view.stop_prob <= 1.0 and real.view.timings_ms["stopper"] > 0
    assert len(real.view.nodes_xz) >= 0 and real.view.pose.as_array().shape == (3,)


class _FixedProb:
    """A StopProbFn with a calibrated threshold, like parts.StopperProb."""

    def __init__(self, p: float, threshold: float) -> None:
        self.p, self.threshold = p, threshold

    def __call__(self, state, pose, query) -> float:
        return self.p


@pytest.mark.parametrize("threshold,opens", [(0.25, True), (0.5, False)])
def test_fstop_gate_uses_the_checkpoints_threshold(setup, threshold, opens):
    """NavAgentConfig.stop_threshold None: the gate opens at the stopper's own calibrated threshold."""
    sim, ep, model = setup
    agent = RNRNavAgent(model, NavAgentConfig(spin_steps=2, match_every=0), stop_prob_fn=_FixedProb(0.3, threshold))
    list(step_episode(sim, agent, ep, default_measures(max_steps=4), max_steps=4))
    assert (agent.view.last_mile != "inactive") == opens
    pinned = RNRNavAgent(model, NavAgentConfig(spin_steps=2, stop_threshold=0.9, match_every=0),
                         stop_prob_fn=_FixedProb(0.3, 0.25))
    list(step_episode(sim, pinned, ep, default_measures(max_steps=4), max_steps=4))
    assert pinned.view.last_mile == "inactive"  # an explicit config threshold wins


def test_fstop_alone_can_stop(setup):
    sim, ep, model = setup
    agent = RNRNavAgent(model, NavAgentConfig(spin_steps=2, fstop_stop_prob=0.9, fstop_stop_steps=2),
                        stop_prob_fn=lambda m, p, q: 0.95)
    recs = list(step_episode(sim, agent, ep, default_measures(max_steps=10), max_steps=10))
    assert recs[-1].action == Action.STOP and len(recs) == 2


def test_act_before_reset():
    with pytest.raises(RuntimeError):
        RNRNavAgent(RNRMap()).act(None)  # type: ignore[arg-type]


class _FakeMatcher:
    """Last-mile stand-in (test-only, privileged): claims the goal is at world point ``claim_xz`` while the agent is
    within ``radius`` of it (or always, ``radius=inf``) and its count of answers allows."""

    def __init__(self, sim, claim_xz, radius: float = float("inf"), answers: int = 10**9) -> None:
        self.sim, self.claim, self.radius, self.answers = sim, np.asarray(claim_xz, float), radius, answers

    def estimate(self, rgb, depth):
        from rnr_viz.navigation.last_mile import LastMileResult

        pose = self.sim.pose
        if self.answers <= 0 or np.linalg.norm(self.claim - pose.xz) > self.radius:
            return LastMileResult(False, 0, 0, "fake: no match")
        self.answers -= 1
        local = pose.inverse().apply(self.claim)  # agent frame (x, z)
        return LastMileResult(True, 50, 50, "ok", np.array([local[0], 0.0, -local[1]]), np.eye(3))


def _with_matcher(agent, matcher):
    reset = agent.reset

    def patched(*a, **k):
        reset(*a, **k)
        agent.matcher, agent.aligner = matcher, None  # the fake is the whole last mile

    agent.reset = patched
    return agent


def test_stop_needs_a_confirmed_and_verified_estimate(setup):
    """A true estimate that keeps matching ends in STOP at the goal; one estimate alone is only a candidate."""
    sim, ep, model = setup
    agent = _with_matcher(RNRNavAgent(model, NavAgentConfig(spin_steps=4)), _FakeMatcher(sim, ep.goal.xz))
    res = run_episode(sim, agent, ep, max_steps=120)
    assert res.stopped and res.success_habitat == 1.0 and agent.view.mode == "stop"
    single = _with_matcher(RNRNavAgent(model, NavAgentConfig(spin_steps=4)), _FakeMatcher(sim, ep.goal.xz, answers=1))
    recs = list(step_episode(sim, single, ep, default_measures(max_steps=8), max_steps=8))
    assert single.goal_est is None and single.view.last_mile == "fake: no match"
    assert all(r.action != Action.STOP for r in recs)


def test_unverified_estimate_is_rejected_not_stopped_at(setup):
    """Estimates that stop matching once the agent gets there (a wrong PnP solution): no STOP, the estimate is
    rejected and later estimates near it are ignored."""
    sim, ep, model = setup
    wrong = ep.start.xz + 1.2 * ep.start.forward_xz()  # 1.2 m ahead of the start, far from the goal
    agent = _with_matcher(RNRNavAgent(model, NavAgentConfig(spin_steps=2)), _FakeMatcher(sim, wrong, answers=2))
    recs = list(step_episode(sim, agent, ep, default_measures(max_steps=200), max_steps=200))
    assert all(r.action != Action.STOP for r in recs)
    assert len(agent.rejected) == 1 and agent.goal_est is None
    assert np.linalg.norm(ep.start.apply(agent.rejected[0]) - wrong) < 0.3
    agent.matcher, agent.aligner = _FakeMatcher(sim, wrong), None
    agent.act(recs[-1].obs)
    assert agent.goal_est is None and agent.view.last_mile.startswith("ignored")


class _OffHeadingMatcher(_FakeMatcher):
    """Answers anywhere farther than 0.5 m from the claim; nearer only when the agent looks one turn (10 deg) left
    of its estimated goal heading (a view along the goal heading itself that happens not to match)."""

    def __init__(self, sim, claim_xz) -> None:
        super().__init__(sim, claim_xz)
        self.agent = None

    def estimate(self, rgb, depth):
        from rnr_viz.geometry.transforms import wrap_angle
        from rnr_viz.navigation.last_mile import LastMileResult

        a = self.agent
        near = np.linalg.norm(self.claim - self.sim.pose.xz) <= 0.5
        if near and (a.goal_yaw is None or abs(wrap_angle(a.pose.yaw - a.goal_yaw - math.radians(10))) > math.radians(5)):
            return LastMileResult(False, 0, 0, "fake: no match along this heading")
        return super().estimate(rgb, depth)


def test_verification_scans_neighbouring_headings(setup):
    """At the goal, the view along the estimated goal heading does not match but the one a turn to its left does:
    the verification looks there and STOPs (it used to reject the true estimate)."""
    sim, ep, model = setup
    matcher = _OffHeadingMatcher(sim, ep.goal.xz)
    agent = _with_matcher(RNRNavAgent(model, NavAgentConfig(spin_steps=4)), matcher)
    matcher.agent = agent
    res = run_episode(sim, agent, ep, max_steps=150)
    assert res.stopped and res.success_habitat == 1.0 and agent.rejected == []
    strict = _with_matcher(RNRNavAgent(model, NavAgentConfig(spin_steps=4, verify_scan=(0,))), matcher)
    matcher.agent = strict
    recs = list(step_episode(sim, strict, ep, default_measures(max_steps=res.steps + 5), max_steps=res.steps + 5))
    assert all(r.action != Action.STOP for r in recs) and len(strict.rejected) >= 1


class _CountingMatcher:
    """Never matches; records the agent steps at which it was asked."""

    def __init__(self) -> None:
        self.calls = 0

    def estimate(self, rgb, depth, min_inliers=None):
        from rnr_viz.navigation.last_mile import LastMileResult

        self.calls += 1
        return LastMileResult(False, 0, 0, "fake: no match")


def test_closed_gate_still_matches_every_few_steps(setup):
    sim, ep, model = setup
    m = _CountingMatcher()
    agent = _with_matcher(RNRNavAgent(model, NavAgentConfig(spin_steps=2, match_every=4),
                                      stop_prob_fn=lambda m_, p, q: 0.0), m)
    list(step_episode(sim, agent, ep, default_measures(max_steps=12), max_steps=12))
    assert m.calls == 3  # steps 0, 4 and 8


def test_a_candidate_estimate_is_approached_then_dropped(setup):
    """One estimate (a vote candidate) at the goal: the agent walks there; unconfirmed, it is dropped, no STOP."""
    sim, ep, model = setup
    agent = _with_matcher(RNRNavAgent(model, NavAgentConfig(spin_steps=2, candidate_memory=400)),
                          _FakeMatcher(sim, ep.goal.xz, answers=1))
    modes, dist = [], []
    for r in step_episode(sim, agent, ep, default_measures(max_steps=120), max_steps=120):
        modes.append(agent.view.mode)
        dist.append(r.measures["distance_to_goal"])
        assert r.action != Action.STOP
    assert "candidate" in modes and agent.goal_est is None
    assert len(agent.checked) == 1 and np.linalg.norm(ep.start.apply(agent.checked[0]) - ep.goal.xz) < 0.3
    assert min(dist) < 0.6 and modes[-1] != "candidate"
    off = _with_matcher(RNRNavAgent(model, NavAgentConfig(spin_steps=2, approach_candidates=False)),
                        _FakeMatcher(sim, ep.goal.xz, answers=1))
    assert all(off.view.mode != "candidate" for _ in step_episode(sim, off, ep, default_measures(max_steps=30),
                                                                   max_steps=30))


class _PeakAtGoal:
    """A LatentScoreFn stand-in (test-only, privileged): a heatmap peaked at the goal's map cell, and the goal
    camera's map-frame yaw as ``last_yaw`` (like ``parts.LatentScorer``)."""

    def __init__(self, ep) -> None:
        from rnr_viz.geometry.grid import map_xz_to_cell

        self.goal_m = ep.goal.relative_to(ep.start)
        self.rc = map_xz_to_cell(self.goal_m.xz)
        self.last_yaw: float | None = None

    def __call__(self, state, query) -> np.ndarray:
        h = np.zeros(tuple(state.counts.shape))
        h[self.rc[0], self.rc[1]] = 1.0
        self.last_yaw = self.goal_m.yaw + math.radians(40.0)  # a heading the agent does not start with
        return h


def test_latent_look_walks_to_the_peak_and_looks_along_its_heading(setup):
    """The look: approach the heatmap's peak, turn to F_loc's heading (and the scan's offsets) with the matcher
    asked every step, then back to exploration; the same peak is not looked at twice."""
    sim, ep, model = setup
    lat = _PeakAtGoal(ep)
    m = _CountingMatcher()
    cfg = NavAgentConfig(spin_steps=2, match_every=0, look_scan=(0, 2), latent_look=True)
    agent = _with_matcher(RNRNavAgent(model, cfg, latent_score_fn=lat, stop_prob_fn=lambda m_, p, q: 0.0), m)
    modes, dist, yaws = [], [], []
    for r in step_episode(sim, agent, ep, default_measures(max_steps=150), max_steps=150):
        if modes and modes[-1] == "look":  # the pose each look step's decision was made at (the last one included)
            dist.append(r.measures["euclidean_distance_to_goal"])
            yaws.append(agent.pose.yaw)
        modes.append(agent.view.mode)
    assert "look" in modes and len(agent.looked) == 1
    assert np.linalg.norm(agent.looked[0] - lat.goal_m.xz) < 0.2
    assert dist and min(dist) < cfg.look_reach + 0.3  # the scan happened next to the peak
    turned = [abs(wrap(y - lat.last_yaw)) for y in yaws]
    assert min(turned) < math.radians(6.0)  # it faced F_loc's heading
    assert any(abs(wrap(y - lat.last_yaw - math.radians(20.0))) < math.radians(6.0) for y in yaws)  # + 2 turns
    assert modes[-1] != "look" and modes.count("look") >= 5
    assert m.calls >= modes.count("look") - 1  # the gate was open while looking (match_every=0, F_stop closed)
    off = RNRNavAgent(model, NavAgentConfig(spin_steps=2), latent_score_fn=_PeakAtGoal(ep))  # the default: off
    assert all(off.view.mode != "look" for _ in step_episode(sim, off, ep, default_measures(max_steps=60),
                                                              max_steps=60))


class _Flat:
    """A latent score with no peak (uniform over the map) and no heading."""

    last_yaw = None

    def __call__(self, state, query) -> np.ndarray:
        return np.full(tuple(state.counts.shape), 1.0 / state.counts.numel())


def test_latent_look_takes_its_peak_from_the_look_localizer(setup):
    """``look_score_fn`` (e.g. the loc F_loc) supplies the look's peak and heading; the latent score keeps scoring."""
    sim, ep, model = setup
    look = _PeakAtGoal(ep)
    cfg = NavAgentConfig(spin_steps=2, match_every=0, look_scan=(0,), latent_look=True)
    agent = _with_matcher(RNRNavAgent(model, cfg, latent_score_fn=_Flat(), stop_prob_fn=lambda m_, p, q: 0.0,
                                      look_score_fn=look), _CountingMatcher())
    for _ in step_episode(sim, agent, ep, default_measures(max_steps=40), max_steps=40):
        if agent.look is not None:
            break
    assert agent.look is not None and np.linalg.norm(agent.look.xz - look.goal_m.xz) < 0.2
    assert agent.look.yaw == pytest.approx(look.last_yaw)
    flat_only = RNRNavAgent(model, cfg, latent_score_fn=_Flat(), stop_prob_fn=lambda m_, p, q: 0.0)
    for _ in step_episode(sim, flat_only, ep, default_measures(max_steps=40), max_steps=40):
        assert flat_only.look is None  # a flat heatmap without a heading gives no look


def wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


class _FifteenInliers:
    """A matcher stand-in whose estimate (the goal 2 m ahead of the camera) has 15 inliers."""

    def __init__(self) -> None:
        self.asked: list[int | None] = []

    def estimate(self, rgb, depth, min_inliers=None):
        from rnr_viz.navigation.last_mile import LastMileResult

        self.asked.append(min_inliers)
        if (min_inliers or 20) > 15:
            return LastMileResult(False, 15, 15, f"15 inliers < {min_inliers or 20}")
        return LastMileResult(True, 15, 15, "ok", np.array([0.0, 0.0, 2.0]), np.eye(3))


@pytest.mark.parametrize("peak_xz,accepted", [((0.3, -2.0), True), ((3.0, 0.0), False), (None, False)])
def test_a_weak_estimate_counts_only_next_to_the_latent_peak(setup, peak_xz, accepted):
    sim, ep, model = setup
    agent = RNRNavAgent(model, NavAgentConfig(corroborated_inliers=12))
    obs = sim.reset(ep.start)
    agent.reset(ep, *sim.observe(ep.goal))
    agent.matcher, agent.aligner = _FifteenInliers(), None
    agent.latent_peak = None if peak_xz is None else (np.array(peak_xz), 0.0, 0.5, 0)
    res = agent._match(obs)  # the agent is at the map origin: the estimate puts the goal at (0, -2)
    assert res.ok == accepted
    assert agent.matcher.asked == ([None] if peak_xz is None else [12])
    if peak_xz is not None and not accepted:
        assert "from the F_loc peak" in res.reason


def test_latent_scorer_reports_the_heading():
    from rnr_viz.model.localizer import Localizer, LocalizerConfig
    from rnr_viz.navigation.parts import LatentScorer, QueryMap

    torch.manual_seed(0)
    fn = LatentScorer(Localizer(LocalizerConfig(widths=(8, 8, 8))).eval())
    state = RNRMap().new_map()
    q = QueryMap(torch.randn(32, 33, 33), torch.ones(33, 33))
    assert fn(state, q).sum() == 0.0 and fn.last_yaw is None  # nothing mapped yet
    state.latents[:, 60:70, 60:70] = torch.randn(32, 10, 10)
    state.counts[60:70, 60:70] = 1.0
    heat = fn(state, q)
    assert heat.shape == (128, 128) and abs(heat.sum() - 1.0) < 1e-4
    assert fn.last_yaw is not None and -math.pi <= fn.last_yaw <= math.pi


def test_weak_estimates_need_the_strict_threshold_by_default(setup):
    sim, ep, model = setup
    agent = RNRNavAgent(model, NavAgentConfig())
    obs = sim.reset(ep.start)
    agent.reset(ep, *sim.observe(ep.goal))
    agent.matcher, agent.aligner = _FifteenInliers(), None
    agent.latent_peak = (np.array([0.0, -2.0]), 0.0, 0.5, 0)
    assert not agent._match(obs).ok and agent.matcher.asked == [None]


class _TruthTracker:
    """A perfect F_track stand-in (test-only, privileged): the simulator's true pose in the map frame."""

    def __init__(self, sim, start: Pose2D) -> None:
        self.sim, self.start, self.last_skipped = sim, start, False

    def track(self, state, prior, rgb, depth) -> Pose2D:
        return self.sim.pose.relative_to(self.start)


@pytest.mark.parametrize("calibrate", [True, False])
def test_self_calibrating_agent_learns_the_odometry_bias(setup, calibrate):
    from rnr_viz.scene.boxroom import make_box_room
    from rnr_viz.scene.noise import odometry_bias
    from rnr_viz.scene.simulator import SimConfig, Simulator

    _, ep, model = setup
    sim = Simulator(make_box_room(), SimConfig(odometry_noise=True, seed=3))
    obs = sim.reset(ep.start)
    tracker = _TruthTracker(sim, sim.pose)
    from rnr_viz.navigation.last_mile import LastMileConfig

    cfg = NavAgentConfig(spin_steps=24, direct_align=False, self_calibrate_odometry=calibrate,
                         last_mile=LastMileConfig(min_matches=10**6))  # never stop: keep turning
    agent = RNRNavAgent(model, cfg, tracker=tracker)
    agent.reset(ep, obs.rgb, obs.depth)
    for _ in range(25):  # the look-around: left turns
        action = agent.act(obs)
        assert action == Action.TURN_LEFT or agent.t == 25
        obs = sim.step(action)
    agent.act(obs)
    if not calibrate:
        assert agent.calibrator is None
        return
    n = agent.calibrator.counts["left"]
    assert n >= 20
    # a perfect tracker's corrections undo the sensor model's mean error on left turns (~2 cm sideways, 0.2 deg)
    np.testing.assert_allclose(agent.calibrator.bias("left"), -odometry_bias()["left"] * n / (n + 5.0), atol=2e-3)


def test_endgame_walks_to_the_best_guess_and_stops_there(setup):
    """One estimate at the goal early on, an unconfirmed candidate that expires: the agent explores on; in its last
    ``endgame_steps`` it walks back to that estimate and STOPs there, within the step budget (both success rules).
    Without the end game the same episode runs out of steps."""
    sim, ep, model = setup
    cfg = NavAgentConfig(spin_steps=2, candidate_memory=1, episode_steps=80, endgame_steps=50)
    agent = _with_matcher(RNRNavAgent(model, cfg), _FakeMatcher(sim, ep.goal.xz, answers=1))
    modes: list[str] = []
    recs = []
    for r in step_episode(sim, agent, ep, default_measures(max_steps=80), max_steps=80):
        modes.append(agent.view.mode)
        recs.append(r)
    assert modes[-1] == "endgame" and recs[-1].action == Action.STOP
    assert recs[-1].step < 80 and recs[-1].measures["success_nrns"] == 1.0
    assert recs[-1].measures["success_habitat"] == 1.0
    assert "endgame" not in modes[:80 - 1 - 50]  # not before its last 50 countable actions
    off = _with_matcher(RNRNavAgent(model, replace(cfg, endgame_steps=0)), _FakeMatcher(sim, ep.goal.xz, answers=1))
    recs_off = list(step_episode(sim, off, ep, default_measures(max_steps=80), max_steps=80))
    assert all(r.action != Action.STOP for r in recs_off) and len(recs_off) == 80


def test_endgame_stops_at_the_last_counting_step(setup):
    """No estimate and no heatmap: the agent explores to the end and STOPs at action ``episode_steps - 1``."""
    sim, ep, model = setup
    agent = _with_matcher(RNRNavAgent(model, NavAgentConfig(spin_steps=2, episode_steps=30, endgame_steps=10)),
                          _CountingMatcher())
    recs = list(step_episode(sim, agent, ep, default_measures(max_steps=30), max_steps=30))
    assert [r.action == Action.STOP for r in recs].index(True) == 28 and len(recs) == 29  # action 29 of 30
    assert agent.view.mode == "endgame"


def test_endgame_target_is_the_best_supported_estimate(setup):
    sim, ep, model = setup
    agent = RNRNavAgent(model, NavAgentConfig())
    agent.reset(ep, *sim.observe(ep.goal))
    assert agent.endgame_target() is None  # no estimate, no heatmap
    a, b = np.array([1.0, 2.0]), np.array([-2.0, 0.5])
    agent.estimate_log = [b, a + 0.1, a - 0.1, a + [0.0, 0.3]]
    assert np.allclose(agent.endgame_target(), a + [0.0, 0.1])  # the mean of the three that agree
    agent.endgame_dropped = [a]
    assert np.allclose(agent.endgame_target(), b)  # the group around a was unreachable
    agent.estimate_log = []
    heat = np.zeros(tuple(agent.map_state.counts.shape))
    heat[40, 70] = 1.0
    agent.view.heatmap = heat
    assert np.allclose(agent.endgame_target(), cell_to_map_xz(np.array([40, 70]), heat.shape[0], 0.25))


def test_endgame_starts_when_the_actions_left_just_cover_the_travel(setup):
    """The cost trigger: a guess ~3 m away over unseen floor (unseen speed 0.6: ~5 m of travel) budgets
    10 x 5 + 20 = 70 actions; the end game starts with 65 left, not with 80 (nor beyond ``endgame_steps``)."""
    sim, ep, model = setup
    cfg = NavAgentConfig(episode_steps=500, endgame_steps=150)

    def started(left: int) -> bool:
        agent = RNRNavAgent(model, cfg)
        agent.reset(ep, *sim.observe(ep.goal))
        agent.estimate_log = [agent.pose.xz + 3.0 * agent.pose.forward_xz()]
        agent.t = cfg.episode_steps - 1 - left
        return agent._endgame()

    travel = None
    agent = RNRNavAgent(model, cfg)
    agent.reset(ep, *sim.observe(ep.goal))
    travel = agent._travel_to(agent.pose.xz + 3.0 * agent.pose.forward_xz())
    assert 4.5 < travel < 5.5
    assert started(65) and not started(80) and not started(200)


def test_blocked_steps_count_across_the_turns_between_them():
    """Aligned but blocked -> a turn towards the target side, which can take the heading out of the tolerance; the
    next turn brings it back. A count of consecutive blocked steps never reached the forward-anyway threshold (traced
    with noise on: 37 actions turning left and right at a narrow passage); counted since the last forward step it
    does, and a forward step resets it."""
    from rnr_viz.navigation.agent import blocked_count
    seq = [(True, False, Action.TURN_LEFT), (False, False, Action.TURN_RIGHT), (True, False, Action.TURN_LEFT),
           (False, False, Action.TURN_RIGHT), (True, False, Action.TURN_LEFT)]
    n = 0
    counts = []
    for aligned, free, last in seq:
        n = blocked_count(n, aligned, free, last)
        counts.append(n)
    assert counts == [1, 1, 2, 2, 3] and counts[-1] > NavAgentConfig().blocked_turns_forward
    assert blocked_count(2, False, True, Action.MOVE_FORWARD) == 0
    assert blocked_count(2, True, True, Action.MOVE_FORWARD) == 0
    assert blocked_count(2, False, False, Action.TURN_LEFT) == 2


def test_reset_reseeds_a_shared_tracker_per_episode(setup):
    """The factory shares one tracker across a worker's episodes: reset restarts its random stream from the episode
    (an episode's result under noise then does not depend on the episodes run before it in the same worker)."""
    sim, ep, model = setup

    class _Recorder(_TruthTracker):
        def __init__(self, sim, start):
            super().__init__(sim, start)
            self.seeds = []

        def reseed(self, seed):
            self.seeds.append(list(seed))

    tracker = _Recorder(sim, ep.start)
    agent = RNRNavAgent(model, NavAgentConfig(), tracker=tracker)
    other = make_episode("box_1", "box", ep.start, ep.goal, 0.0, ep.geodesic_distance)
    goal = sim.observe(ep.goal)
    for e in (ep, other, ep):
        agent.reset(e, *goal)
    assert tracker.seeds[0] == tracker.seeds[2] != tracker.seeds[1]


def test_nearest_reachable_cell_to_an_enclosed_goal():
    """A goal estimate inside a closed ring of walls (a noisy map can close a room in): the reachable cell nearest
    it lies just outside the ring's inflation, on the agent's side; none when it would bring the agent no nearer."""
    from rnr_viz.navigation.agent import nearest_reachable
    from rnr_viz.navigation.occupancy import FREE, OCCUPIED
    from rnr_viz.navigation.planner import PlannerConfig, speed_map

    st = np.full((60, 60), FREE, np.uint8)
    st[20, 20:41] = st[40, 20:41] = OCCUPIED
    st[20:41, 20] = st[20:41, 40] = OCCUPIED  # a closed square ring around (30, 30)
    speed = speed_map(st, 0.05, PlannerConfig(wall_margin=0.0))
    sub = nearest_reachable(speed, np.array([30, 5]), np.array([30, 30]), escape_cells=5, cell_size=0.05)
    assert sub is not None and speed[sub[0], sub[1]] > 0
    assert tuple(sub) == (30, 17)  # the first column outside the 0.15 m (3-cell) inflation of the wall at 20
    assert nearest_reachable(speed, np.array([30, 17]), np.array([30, 30]), 5, 0.05) is None  # already there


@pytest.mark.parametrize("frontier_nodes", [False, True])
def test_frontier_nodes_join_the_graphs_candidates(setup, frontier_nodes):
    """With ``exploration.frontier_nodes`` each reachable frontier cluster's nearest cell is scored beside the
    graph's junctions and endpoints (appended after them); off, only the graph's nodes are."""
    from rnr_viz.navigation.frontier import frontier_targets
    from rnr_viz.navigation.occupancy import FREE, OCCUPIED, UNSEEN
    from rnr_viz.navigation.planner import arrival_field, speed_map
    from rnr_viz.navigation.voronoi import build_graph

    sim, ep, model = setup
    cfg = NavAgentConfig()
    cfg = replace(cfg, exploration=replace(cfg.exploration, frontier_nodes=frontier_nodes))
    agent = RNRNavAgent(model, cfg)
    agent.reset(ep, *sim.observe(ep.goal))
    st = np.full((60, 60), OCCUPIED, np.uint8)
    st[10:50, 10:50] = FREE
    st[25:35, 50:60] = UNSEEN  # an opening to the east
    blocked = np.zeros(st.shape, bool)
    dist = arrival_field(speed_map(st, 0.05, cfg.planner, blocked), (30, 20), 0.05)
    n_graph = len(build_graph(st == FREE, st == OCCUPIED, 0.05, cfg.graph).nodes)
    fr = frontier_targets(st, dist, cfg.frontier)
    assert n_graph > 0 and len(fr) == 1
    chosen = agent._graph_target(st, blocked, dist, (0, 0), {})
    scores = agent.view.scores["total"]
    assert len(scores) == len(agent.view.nodes_xz) == n_graph + (len(fr) if frontier_nodes else 0)
    assert chosen is not None
    if frontier_nodes:
        np.testing.assert_allclose(agent.view.nodes_xz[-1], agent.occ.cell_to_xz(fr[0]))
        assert agent.view.scores["exploration"][-1] == agent.view.scores["exploration"].max()  # at the unseen


class _PeakAt:
    """A LatentScoreFn stand-in: a heatmap peaked at one map-frame position, no heading."""

    last_yaw = None

    def __init__(self, xz) -> None:
        from rnr_viz.geometry.grid import map_xz_to_cell

        self.rc = map_xz_to_cell(np.asarray(xz, np.float64))

    def __call__(self, state, query) -> np.ndarray:
        h = np.zeros(tuple(state.counts.shape))
        h[self.rc[0], self.rc[1]] = 1.0
        return h


@pytest.mark.parametrize("radius", [0.0, 1.0])
def test_latent_inhibition_of_return_in_the_agent(setup, radius):
    """With ``exploration.latent_inhibit_radius`` the nodes near a visited exploration target score no latent score
    in the agent's node scoring (the heatmap peaks there); off, they keep it."""
    from rnr_viz.navigation.occupancy import FREE, OCCUPIED
    from rnr_viz.navigation.planner import arrival_field, speed_map

    sim, ep, model = setup
    cfg = NavAgentConfig()
    cfg = replace(cfg, exploration=replace(cfg.exploration, latent_inhibit_radius=radius))
    st = np.full((80, 80), OCCUPIED, np.uint8)  # a cross of corridors: 5 nodes (the junction, 4 ends)
    st[35:45, 5:75] = FREE
    st[5:75, 35:45] = FREE
    half = cfg.occupancy.cells // 2
    offset = (half - 40, half - 40)  # the window's centre at the map origin
    from rnr_viz.geometry.grid import cell_to_map_xz

    east_end = cell_to_map_xz(np.array([39.5, 70.0]) + offset, cfg.occupancy.cells, cfg.occupancy.cell_size)
    agent = RNRNavAgent(model, cfg, latent_score_fn=_PeakAt(east_end))
    agent.reset(ep, *sim.observe(ep.goal))
    blocked = np.zeros(st.shape, bool)
    dist = arrival_field(speed_map(st, 0.05, cfg.planner, blocked), (40, 40), 0.05)
    agent._graph_target(st, blocked, dist, offset, {})
    lat0 = agent.view.scores["latent"].copy()
    nodes = agent.view.nodes_xz
    peak = nodes[int(np.argmax(lat0))]
    near = np.linalg.norm(nodes - peak[None], axis=1) < 1.0
    assert len(nodes) == 5 and lat0.max() == pytest.approx(1.0) and np.linalg.norm(peak - east_end) < 0.3
    assert 0 < near.sum() < len(nodes) and lat0[~near].max() > 0
    agent.visited = [peak.copy()]
    agent._graph_target(st, blocked, dist, offset, {})
    lat1 = agent.view.scores["latent"]
    if radius > 0:
        assert np.all(lat1[near] == 0.0) and np.array_equal(lat1[~near], lat0[~near])
    else:
        np.testing.assert_array_equal(lat1, lat0)


def test_a_pose_estimate_off_the_occupancy_grid_still_plans(setup):
    """A drifting pose estimate can leave the occupancy grid (test200 apt_3002_28 under noise: ValueError from the
    fast marching at step 393, the agent's column -1). The agent plans from the grid's edge instead: choosing a
    target, following it and costing a trip all work, and the agent's cell is the clamped one (a -1 index would
    have read the window's far side)."""
    from rnr_viz.navigation.occupancy import OccupancyConfig

    sim, ep, model = setup
    cfg = NavAgentConfig(spin_steps=2, occupancy=replace(OccupancyConfig(), cells=64))  # 3.2 m grid around the start
    agent = RNRNavAgent(model, cfg)
    for _ in step_episode(sim, agent, ep, default_measures(max_steps=6), max_steps=6):
        pass
    for off_xz in ((0.0, -2.5), (2.2, 0.4), (-1.7, 1.9)):  # 0.9, 0.6, 0.1-0.3 m beyond the grid's edges
        agent.pose = Pose2D(off_xz[0], off_xz[1], 0.3)
        rc = agent.occ.xz_to_cell(agent.pose.xz)
        assert ((rc < 0) | (rc >= 64)).any()
        r0, r1, c0, c1 = agent._window([agent.pose.xz])
        a_rc = agent._agent_cell(np.array([r0, c0]), (r1 - r0, c1 - c0))
        assert np.array_equal(a_rc + (r0, c0), np.clip(rc, 0, 63))
        agent.target, agent.plan_cache = None, None
        tm: dict = {}
        agent._choose_target(tm)
        assert agent.target is not None and "explore" in tm
        assert isinstance(agent._follow(tm), Action)
        assert agent._travel_to(np.zeros(2)) >= 0.0


@pytest.mark.parametrize("hold", [0.0, 0.8])
def test_verification_holds_while_the_estimate_stays_near(setup, hold):
    """``verify_hold_radius``: an estimate 0.32 m away (just beyond ``stop_radius``) counts as reached only once its
    verification has begun and only with the hold on (traced under noise: verify and follow alternated as the
    estimated distance crossed 0.3 m at every turn); 0.9 m away it never does."""
    sim, ep, model = setup
    agent = RNRNavAgent(model, NavAgentConfig(spin_steps=2, verify_hold_radius=hold))
    for _ in step_episode(sim, agent, ep, default_measures(max_steps=3), max_steps=3):
        pass
    agent.pose = Pose2D(1.0, 2.0, 0.4)
    agent.goal_est = agent.pose.xz + np.array([0.32, 0.0])
    assert agent.cfg.stop_radius < 0.32 and not agent._at_goal_estimate()  # not verifying yet
    agent.verify_steps = 1
    assert agent._at_goal_estimate() == (hold > 0.32)
    agent.goal_est = agent.pose.xz + np.array([0.0, 0.9])
    assert not agent._at_goal_estimate()
    agent.goal_est = agent.pose.xz + np.array([0.1, 0.1])
    agent.verify_steps = 0
    assert agent._at_goal_estimate()
    agent.goal_est = None
    assert not agent._at_goal_estimate()
