"""The RNR-Map image-goal navigation agent (paper Sec. 5, supp. G): mapping (RNR-Map F_map + a 5 cm occupancy map),
localization (odometry, or F_track when a tracker is given; the nav F_loc heatmap as the latent score), and
navigation (graph exploration with exploration + latent scores, fast-marching point navigation, F_stop + last mile).

Per ``act``: estimate the pose -> integrate the view into both maps -> F_stop (every step) and, when it fires (or
when there is no F_stop), the keypoint last mile -> a target (the last-mile goal estimate if any, else an exploration
node re-chosen every ``explore_every`` steps or on arrival) -> a path by fast marching (re-planned every
``replan_every`` steps, after a collision or a blocked step) -> one discrete action. STOP within ``stop_radius`` of
the last-mile goal estimate. The first ``spin_steps`` actions turn in place (a look-around: turns add no path length).
Everything is in the episode's map frame (anchored at the start pose); the agent never reads privileged fields.
"""

import math
import time
from dataclasses import dataclass, field, replace
from typing import Literal

import numpy as np
import torch
from scipy import ndimage

from rnr_viz.conventions import FORWARD_STEP, TURN_ANGLE
from rnr_viz.geometry.camera import Intrinsics
from rnr_viz.geometry.grid import cell_to_map_xz
from rnr_viz.geometry.transforms import Pose2D, wrap_angle
from rnr_viz.model.rnr_map import RNRMap
from rnr_viz.navigation.direct_align import DirectAlignConfig, DirectAligner, gray_image
from rnr_viz.navigation.exploration import (ExplorationConfig, exploration_scores, inhibit_visited, keeps_target,
                                           latent_scores, select_node)
from rnr_viz.model.tracker import TrackerConfig, calibrated_track, new_calibrator
from rnr_viz.navigation.frontier import FrontierConfig, frontier_targets, select_frontier
from rnr_viz.navigation.last_mile import (GoalMatcher, GoalVoter, LastMileConfig, LastMileResult, VoteConfig,
                                         goal_in_map, goal_yaw_in_map)
from rnr_viz.navigation.occupancy import FREE, OCCUPIED, OccupancyConfig, OccupancyMap
from rnr_viz.navigation.parts import (AgentView, LatentScoreFn, PoseTracker, QueryMap, StopProbFn, build_query,
                                      to_tensors)
from rnr_viz.navigation.render_check import GoalRenderCheck, RenderCheckConfig
from rnr_viz.navigation.planner import (PlannerConfig, arrival_field, carrot, descend, heading_to, nearest_cell,
                                        speed_map, steer, string_pull, turn_towards)
from rnr_viz.navigation.voronoi import GraphConfig, build_graph
from rnr_viz.scene.types import Action, Observation


@dataclass(frozen=True)
class NavAgentConfig:
    """Every threshold of the agent (sub-configs per module)."""

    occupancy: OccupancyConfig = field(default_factory=OccupancyConfig)
    graph: GraphConfig = field(default_factory=GraphConfig)
    exploration: ExplorationConfig = field(default_factory=ExplorationConfig)
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    last_mile: LastMileConfig = field(default_factory=LastMileConfig)
    direct: DirectAlignConfig = field(default_factory=DirectAlignConfig)
    vote: VoteConfig = field(default_factory=VoteConfig)
    render: RenderCheckConfig = field(default_factory=RenderCheckConfig)
    frontier: FrontierConfig = field(default_factory=FrontierConfig)
    explorer: Literal["graph", "frontier"] = "graph"
    """Exploration target: RNR-Map's graph nodes, or the frontier baseline."""
    spin_steps: int = 36
    """TURN_LEFT actions at the start (36 x 10 deg = a full look-around)."""
    explore_every: int = 10
    """Re-build the graph and re-score nodes every this many steps (also on arrival / unreachable)."""
    replan_every: int = 3
    """Re-run fast marching to the target every this many steps (the path is re-extracted every step)."""
    target_timeout: int = 80
    """Give up an exploration target after this many steps."""
    retarget_margin: float = 0.0
    """Our addition (hysteresis): when the graph is re-scored before the current exploration target is reached, the
    target is kept while a candidate node within ``exploration.reach_radius`` of it scores at least the best
    node's total minus this (0 = always take the best). Re-scoring every ``explore_every`` steps otherwise swaps
    between nodes whose scores cross as the agent sees their surroundings (traced: 16-18-turn reversals)."""
    stop_threshold: float | None = None
    """F_stop probability that opens the last mile; None = the checkpoint's calibrated gate
    (``StopperProb.threshold``: the probability that keeps 95 % of the validation positives; 0.5 without one)."""
    direct_align: bool = True
    """Our addition: when the keypoint match fails, align the goal RGB-D view to the current one directly over
    planar poses (``direct_align``); on the last-mile benchmark's pairs it found goals SIFT + PnP missed
    (NAVIGATION.md)."""
    direct_every: int = 2
    """Direct alignment at most every this many steps while no goal estimate or candidate is pending (every step
    while one is: confirming and verifying it need a match at that step); it costs ~40-70 ms a call."""
    match_every: int = 4
    """Our addition: while F_stop's gate is closed the last mile is still tried every this many steps (0 = never):
    F_stop misses goals the agent passes (a traced test episode went within 0.1 m of its goal with p <= 0.36)."""
    approach_candidates: bool = True
    """Our addition: with no committed goal, walk to the latest unconfirmed estimate (a vote candidate) from the
    last ``candidate_memory`` steps, where closer views confirm it (or not: then it is dropped, exploration resumes);
    exploring on instead often took the agent out of sight of the goal before a second estimate came."""
    candidate_memory: int = 30
    """Steps a candidate estimate stays worth approaching."""
    fstop_stop_prob: float = 1.01
    """Our optional addition (off by default: > 1): STOP on F_stop alone when its probability stays >= this for
    ``fstop_stop_steps`` steps (the SIFT last mile often fails on 128 px views)."""
    fstop_stop_steps: int = 3
    """Consecutive steps for ``fstop_stop_prob``."""
    stop_radius: float = 0.3
    """STOP when the estimated distance to the last-mile goal is below this, metres."""
    stop_radius_blocked: float = 0.8
    """... or below this when the goal cannot be approached further (unreachable / repeated collisions), metres."""
    approach_unreachable_goal: bool = False
    """When the goal estimate has no path from the agent (the noisy map closes it in), plan to the reachable cell
    nearest it instead (if that is >= 0.1 m nearer than the agent), and verify a STOP there when it is within
    ``stop_radius_blocked``; off: turn on the spot until the estimate is dropped. Traced with noise on (apt_3002_9,
    reseeded tracker): 11 turns on the spot 1.2 m from an accurate estimate, then "candidate lost". Measured with noise
    on, the 80 curved test200 episodes of ``curved_test200_noise80_ids.txt``: it acts in 2 of them, the traced
    episode (a failure turned into a success: in-sample) and one success 1 step shorter; 78 runs identical; SR 77.5
    against 76.2 % (1 / 0). No held-out evidence either way: off by default (nav_comparison.md)."""
    verify_stop: bool = True
    """Our addition: STOP only on a match made at this very step that puts the goal within ``verify_distance``; when
    there is none, turn to the estimated goal heading and look; still none: the estimate is rejected (a wrong PnP
    solution on repeated textures, the cause of most false STOPs), exploration resumes and estimates within
    ``reject_radius`` of it are ignored from then on."""
    verify_distance: float = 1.0
    """Largest estimated goal distance of the verifying match, metres."""
    stop_min_ncc: float = 0.8
    """Our addition: a direct-alignment match verifies a STOP only when its grey-level NCC is at least this (the
    agent then stands within ``stop_radius`` of the estimate, so a true one aligns near-identical views: on the val
    split's STOPs, correct ones 0.82-0.98, ones 1.9-6.6 m from the goal 0.53-0.81; NAVIGATION.md). A weaker match
    counts as a failed look (the verification scan moves on)."""
    stop_persist_k: int = 0
    """Our optional addition (0 = off): a persistence rule for ``stop_min_ncc``: the ``stop_persist_k``-th verifying
    match on one goal estimate whose NCC is below ``stop_min_ncc`` but at least ``stop_persist_ncc`` verifies the STOP
    (the idea: a true goal seen from 0.2-0.3 m off under actuation noise aligns at NCC 0.6-0.8 again and again;
    measured below, look-alike places do so too). The count restarts when an estimate is confirmed or rejected.
    Traced with noise on (apt_3007_4): 11 such matches 0.21-0.28 m from the goal, NCC 0.60-0.795, all vetoed, the
    estimate rejected.
    Measured with noise on (nav_comparison.md, 2026-12-25, exact replays): no (K, T) in 2-5 x 0.5-0.75 gained an
    episode on 60 val or 120 curved test episodes, each lost 0-3 (look-alike places 4.2 m off matched 7 times at NCC
    0.77-0.79), so it stays off."""
    stop_persist_ncc: float = 0.7
    """Least NCC of a match that counts towards ``stop_persist_k``."""
    render_check: bool = False
    """Our optional addition (off: measured no better): before STOPping, render the RNR-Map at the estimated goal
    camera pose and compare its depth with the goal's (``render_check.GoalRenderCheck``, ``render``); a mismatch
    rejects the estimate. On 79 paired test episodes (with ``stop_min_ncc``) it removed 3 of 10 false STOPs but
    rejected 3 true goals (depth error 0.55-0.68 m, traced): SR 50.6 % against 51.9 % without both checks
    (NAVIGATION.md)."""
    verify_budget: int = 20
    """Steps allowed for turning and looking before the estimate is rejected."""
    verify_scan: tuple[int, ...] = (0, 1, -1, 2, -2)
    """Headings looked along while verifying, in turns (10 deg) from the estimated goal heading, in this order; a
    failed match along each one moves to the next (a view one turn off often matches when the first does not)."""
    verify_hold_radius: float = 0.0
    """Our optional addition (0 = off, the default): once the verification of a goal estimate has begun, it goes on
    while the estimate stays within this radius, metres, instead of handing back to the path follower whenever the
    estimated distance crosses ``stop_radius``. Traced with noise on (apt_3002_29, 2026-12-25): each turn in place
    moves the pose estimate 1-2 cm, the distance to an estimate 0.28-0.33 m away crossed 0.3 m at every step, and the
    agent turned right (verify) and left (follow) alternately for 33 steps, never reaching the goal heading it was
    to look along, before the budget rejected the estimate. Measured with 0.8 m on the 80 curved noise-on episodes
    (nav_comparison.md, 2026-12-25): 72.5 % against 76.2 % off (0 gained, 3 lost, 10 of 80 episodes changed), so it
    stays off."""
    reject_radius: float = 1.0
    """Estimates this close to a rejected one are ignored, metres."""
    lastmile_patience: int = 5
    """Consecutive matcher failures that end the last mile (when farther than ``lastmile_keep_radius``)."""
    lastmile_keep_radius: float = 1.5
    """Within this of the goal estimate the last mile continues despite failures, metres."""
    latent_look: bool = False
    """Our optional addition (off: measured worse): walk to the nav F_loc heatmap's peak (smoothed by
    ``exploration.latent_sigma``) and look along the heading F_loc reads for the goal camera there, matching every
    step (``look_scan``). Traced failures passed within 0.4 m of their goal facing elsewhere while the heatmap
    peaked there (``benchmarks/diagnostics/latent_peak.py``), but in 4 of 5 traced failures the peak never came
    within 1 m of the goal. With ``corroborated_inliers`` 12, on the first 10 test episodes per split: SR 40.0 % vs
    46.7 % without (2 gained, 6 lost; 6 false STOPs vs 2; NAVIGATION.md). Never active without a latent score."""
    look_min_mass: float = 0.3
    """Least heatmap probability within 1 m of the peak for a look."""
    look_max: int = 6
    """Looks per episode."""
    look_dedupe: float = 1.0
    """A peak this close to an earlier look (or a rejected / checked estimate) is not looked at again, metres."""
    look_reach: float = 0.75
    """The look's scan starts this close to the peak, metres (or where the approach ends: timeout, unreachable)."""
    look_scan: tuple[int, ...] = (0, 2, -2, 4, -4)
    """Headings looked along, in turns (10 deg) from F_loc's goal heading."""
    corroborated_inliers: int = 20
    """Our optional addition (off at 20 = ``last_mile.min_inliers``): a keypoint estimate with fewer than
    ``last_mile.min_inliers`` but at least this many matches and inliers counts when it puts the goal within
    ``corroborate_radius`` of the nav F_loc heatmap's peak. On the last-mile benchmark's 160 pairs 12 accepted 75
    (73 within 0.5 m, 2 false) against 66 (65, 1 false) at 20, but with the latent look it let in false STOPs
    (see ``latent_look``); in a traced failure the 13-18-inlier estimates 0.6 m from the goal were tilted, wrong
    PnP poses."""
    corroborate_radius: float = 1.0
    """Largest distance between such an estimate and the heatmap's peak, metres."""
    stuck_collisions: int = 3
    """Collisions in a row that trigger a recovery manoeuvre."""
    stuck_window: int = 40
    """Progress check: when the agent moved less than ``stuck_distance`` over this many steps (after the spin) ..."""
    stuck_distance: float = 0.3
    """... metres, its target is dropped (marked visited) and a recovery manoeuvre runs."""
    blocked_turns_forward: int = 2
    """Aligned with the path but the forward step looks blocked this many times since the last forward step (the
    turns in between, which can leave and regain the alignment, do not reset the count): step forward anyway."""
    window_margin: float = 1.5
    """Planning window margin around the touched cells, metres."""
    self_calibrate_odometry: bool = False
    """With a tracker: learn the odometry's per-motion bias online from F_track's corrections and add it to each
    reported step before tracking (``rnr_viz.model.tracker.OdometryCalibrator``; tracking benchmark
    ``--self-calibrate``: worse there than without, 0.420 against 0.342 m ATE; not yet run in navigation)."""
    episode_steps: int = 500
    """The episode's step budget (the protocol's ``MAX_EPISODE_STEPS``; the agent knows it, as habitat-lab agents
    know ``max_episode_steps``). Only the end game (``endgame_steps``) reads it."""
    endgame_steps: int = 150
    """Our addition, the **end game** (0 = off; measured, NAVIGATION.md: +4.0 points of curved SR on 150 test
    episodes, 7 gained / 1 lost): at most this many countable actions before the episode's end the
    agent may stop exploring and walk to its best guess of the goal (``endgame_target``: the place most of the
    episode's accepted last-mile estimates agree on, rejected ones included), matching every step on the way (a
    verified STOP still ends it as usual); it STOPs on arriving there (``endgame_radius``) or, in any mode, at the
    last action that still counts (action ``episode_steps - 1``: NRNS success needs fewer than ``episode_steps``
    actions). It starts when the actions left no longer exceed ``endgame_steps_per_m`` x the planned travel to the
    guess + ``endgame_buffer`` (checked every ``explore_every`` steps), and within the last ``endgame_floor``
    actions whenever there is a guess (then also the nav F_loc heatmap's smoothed peak when there is no estimate;
    with no guess at all the agent explores on). Once started it stays on. An episode that runs out of steps fails
    under both success rules, so the end game can only turn such episodes into successes; it can lose one only by
    replacing exploration in the last steps. Traced: a timed-out test episode (``apt_3000_5``) held 7 estimates
    within 0.02 m of its goal, rejected by the STOP checks, 4.3 m away when 60 actions were left."""
    endgame_floor: int = 30
    """Within this many last countable actions the end game is on whenever there is a guess."""
    endgame_steps_per_m: float = 10.0
    """Actions budgeted per metre of planned travel to the guess (forward steps are 0.25 m, plus turns)."""
    endgame_buffer: int = 20
    """Actions added to that budget."""
    endgame_radius: float = 0.3
    """The end game STOPs within this of its target, metres."""
    seed: int = 0
    """Seed of the recovery turns' direction choices."""


@dataclass
class LatentLook:
    """A look at the nav F_loc heatmap's peak (``NavAgentConfig.latent_look``)."""

    xz: np.ndarray
    """Peak, map frame, metres."""
    yaw: float
    """F_loc's goal-camera heading there, map frame, radians."""
    since: int
    """Agent step the look began."""
    scanning: bool = False
    scan: int = 0
    """Index into ``look_scan``."""


class RNRNavAgent:
    """RNR-Map navigation agent (``Agent`` protocol: ``reset(episode, goal_rgb, goal_depth)``, ``act(obs)``).

    Args:
        model: the RNR-Map autoencoder (encoder + F_reg used; eval mode).
        cfg: thresholds.
        latent_score_fn: the nav F_loc heatmap callable; None = latent score off.
        tracker: F_track; None = odometry only.
        stop_prob_fn: F_stop callable; None = the last mile is tried every step (matching alone gates it).
        look_score_fn: the F_loc whose heatmap peak and heading the latent look uses (``latent_look``), e.g. the
            ``loc`` variant (trained on queries inside the map); None = ``latent_score_fn``.
    """

    def __init__(self, model: RNRMap, cfg: NavAgentConfig = NavAgentConfig(), latent_score_fn: LatentScoreFn | None = None,
                 tracker: PoseTracker | None = None, stop_prob_fn: StopProbFn | None = None,
                 look_score_fn: LatentScoreFn | None = None) -> None:
        self.model = model.eval()
        self.cfg = cfg
        self.latent_score_fn = latent_score_fn
        self.look_score_fn = look_score_fn
        self.tracker = tracker
        self.stop_prob_fn = stop_prob_fn
        self.view = AgentView()
        self._ready = False

    # ------------------------------------------------------------------------------------------------ episode
    def reset(self, episode, goal_rgb: np.ndarray, goal_depth: np.ndarray) -> None:
        """Start an episode: m_trg and the goal's keypoints from the goal view; empty maps anchored at the start."""
        self.K = Intrinsics.from_hfov(*goal_rgb.shape[:2])
        self.query: QueryMap = build_query(self.model, goal_rgb, goal_depth, self.K)
        self.matcher = GoalMatcher(goal_rgb, self.K, self.cfg.last_mile, goal_depth)
        self.aligner = (DirectAligner(gray_image(goal_rgb), goal_depth, self.K, self.cfg.direct)
                        if self.cfg.direct_align else None)
        self.voter = GoalVoter(self.cfg.vote)
        self.render_checker = (GoalRenderCheck(goal_rgb, goal_depth, cfg=self.cfg.render) if self.cfg.render_check
                               else None)
        self.match_ncc: float | None = None  # NCC of this step's accepted direct alignment (None: keypoints / none)
        self.goal_yaw: float | None = None
        self.last_ok_step, self.last_ok_distance = -1, float("inf")
        self.verify_steps, self.verify_scan = 0, 0
        self.weak_verifies, self.weak_step = 0, -1  # weak verifying matches on this estimate, last one's step
        self.rejected: list[np.ndarray] = []
        self.estimate_log: list[np.ndarray] = []  # every accepted last-mile estimate of the episode (end game)
        self.endgame_dropped: list[np.ndarray] = []  # end-game targets found unreachable
        self.endgame_on, self.endgame_checked = False, -10**9
        self.map_state = self.model.new_map()
        self.occ = OccupancyMap(self.cfg.occupancy)
        key = episode.episode_id.encode() if episode is not None else b""
        self.rng = np.random.default_rng([self.cfg.seed, *key])
        reseed = getattr(self.tracker, "reseed", None)  # a tracker is shared across episodes (nav_factory caches it)
        if reseed is not None:
            reseed([self.cfg.seed, *key])
        self.pose = Pose2D.identity()
        self.calibrator = (new_calibrator(getattr(self.tracker, "cfg", TrackerConfig()), enabled=True)
                           if self.cfg.self_calibrate_odometry and self.tracker is not None else None)
        self.t = 0
        self.last_action: Action | None = None
        self.queue: list[Action] = [Action.TURN_LEFT] * self.cfg.spin_steps
        self.target: np.ndarray | None = None
        self.target_since = 0
        self.visited: list[np.ndarray] = []
        self.checked: list[np.ndarray] = []  # candidates approached without confirmation
        self.look: LatentLook | None = None
        self.looked: list[np.ndarray] = []
        self.latent_peak: tuple[np.ndarray, float, float, int] | None = None  # (xz, yaw, mass within 1 m, step)
        self.goal_est: np.ndarray | None = None
        self.lm_failures = 0
        self.fstop_run = 0
        self.collisions = 0
        self.blocked_turns = 0
        self.trail: list[np.ndarray] = []
        self.plan_cache: dict | None = None
        self.last_explore = -10**9
        self.view = AgentView(map_state=self.map_state, occupancy_cell=self.cfg.occupancy.cell_size)
        self._ready = True

    def act(self, obs: Observation) -> Action:
        """One step: pose, mapping, stopper / last mile, target, plan, action (timings in ``self.view``)."""
        if not self._ready:
            raise RuntimeError("RNRNavAgent.act called before reset")
        tm: dict[str, float] = {}
        t_all = time.perf_counter()
        self._update_pose(obs, tm)
        self._map(obs, tm)
        action = self._decide(obs, tm)
        self.last_action = action
        self.t += 1
        tm["total"] = (time.perf_counter() - t_all) * 1e3
        v = self.view
        v.step, v.action, v.pose, v.map_state, v.timings_ms = self.t, int(action), self.pose, self.map_state, tm
        v.target_xz, v.goal_estimate_xz = self.target, self.goal_est
        return action

    # ------------------------------------------------------------------------------------------------ stages
    def _update_pose(self, obs: Observation, tm: dict) -> None:
        t0 = time.perf_counter()
        if self.t > 0:
            tracker = self.tracker

            def track(guess: Pose2D) -> tuple[Pose2D, bool]:
                assert tracker is not None
                pose = tracker.track(self.map_state, guess, obs.rgb, obs.depth)
                return pose, bool(getattr(tracker, "last_skipped", False))

            self.pose = calibrated_track(self.pose, obs.odometry, self.calibrator,
                                         track if tracker is not None else None)
        if self.last_action == Action.MOVE_FORWARD and obs.collided:
            self.collisions += 1
            ahead = self.pose.xz + self.pose.forward_xz() * (self.cfg.planner.body_radius + 0.1)
            self.occ.mark_blocked(ahead, radius=0.05)
            self.plan_cache = None
        elif self.last_action == Action.MOVE_FORWARD:
            self.collisions = 0
        tm["pose"] = (time.perf_counter() - t0) * 1e3

    def _map(self, obs: Observation, tm: dict) -> None:
        t0 = time.perf_counter()
        rgb, depth = to_tensors(obs.rgb, obs.depth)
        pose = torch.tensor(self.pose.as_array(), dtype=torch.float32)
        with torch.no_grad():
            self.map_state = self.model.integrate(self.map_state, rgb, depth, pose, self.K)
        tm["mapping"] = (time.perf_counter() - t0) * 1e3
        t0 = time.perf_counter()
        self.occ.update(obs.depth, self.K, self.pose)
        tm["occupancy"] = (time.perf_counter() - t0) * 1e3

    def _decide(self, obs: Observation, tm: dict) -> Action:
        stop_now = self._stopper_and_last_mile(obs, tm)
        if self._endgame() and self.t >= self.cfg.episode_steps - 2:  # the last action that still counts
            self.view.mode = "endgame"
            self.view.last_mile = "end game: STOP at the last counting step"
            return Action.STOP
        if stop_now:
            if self.fstop_run >= self.cfg.fstop_stop_steps:  # F_stop alone decided (our optional rule)
                self.view.mode = "stop"
                return Action.STOP
            return self._stop_or_verify(tm)
        if self.goal_est is not None and self.view.mode == "spin":
            self.queue = []  # the goal was recognised during the look-around
        if self.queue:
            self.view.mode = "spin" if self.t < self.cfg.spin_steps else "recover"
            return self.queue.pop(0)
        if self._no_progress():
            self.collisions = self.cfg.stuck_collisions  # same manoeuvre as repeated collisions
            if self.target is not None and self.goal_est is None:
                self.visited.append(self.target)
                self.target = None
            self.trail = []
        if self.collisions >= self.cfg.stuck_collisions:
            self.collisions = 0
            turn = Action.TURN_LEFT if self.rng.random() < 0.5 else Action.TURN_RIGHT
            self.queue = [turn] * int(self.rng.integers(3, 10)) + [Action.MOVE_FORWARD]
            self.plan_cache = None
            self.view.mode = "recover"
            return self.queue.pop(0)
        cand = None if self.goal_est is not None else self._candidate()
        if self.goal_est is not None:
            self.view.mode = "last_mile"
            self.target = self.goal_est
        elif cand is not None and self._approach(cand):
            self.view.mode = "candidate"
            self._end_look()
        elif self._endgame() and (guess := self.endgame_target()) is not None:
            return self._endgame_step(guess, tm)
        else:
            action = self._look(tm)
            if action is not None:
                return action
            self.view.mode = "explore"
            self._choose_target(tm)
        return self._follow(tm)

    # ------------------------------------------------------------------------------------------------ end game
    def _endgame(self) -> bool:
        """Whether the end game is on (``endgame_steps``); latches once it starts."""
        c = self.cfg
        if c.endgame_steps <= 0:
            return False
        if self.endgame_on:
            return True
        left = c.episode_steps - 1 - self.t  # countable actions left, this one included
        if left > c.endgame_steps:
            return False
        if left <= c.endgame_floor:
            self.endgame_on = self.endgame_target() is not None or left <= 1
            return self.endgame_on
        if self.t - self.endgame_checked < c.explore_every:
            return False
        self.endgame_checked = self.t
        guess = self.endgame_target(estimates_only=True)
        if guess is not None and left <= c.endgame_steps_per_m * self._travel_to(guess) + c.endgame_buffer:
            self.endgame_on = True
        return self.endgame_on

    def _travel_to(self, xz: np.ndarray) -> float:
        """Planned travel from the agent to ``xz`` (metres at unit speed: unseen cells count 1 / unseen_speed);
        inf when unreachable."""
        field_, _, offset = self._field_to(xz)
        a_rc = self._agent_cell(offset, field_.shape)
        return float(field_[a_rc[0], a_rc[1]])

    def endgame_target(self, estimates_only: bool = False) -> np.ndarray | None:
        """The best guess of the goal's position (map x-z): the mean of the largest group of the episode's accepted
        estimates within ``vote.radius`` of one of them (latest first on ties); without estimates (and unless
        ``estimates_only``) the latent heatmap's smoothed peak; None without either. Targets found unreachable are
        skipped."""
        r = self.cfg.vote.radius
        reach = self.cfg.exploration.reach_radius

        def usable(xz: np.ndarray) -> bool:
            return all(np.linalg.norm(xz - q) >= reach for q in self.endgame_dropped)

        if self.estimate_log:
            pts = np.asarray(self.estimate_log)  # (N, 2)
            near = np.linalg.norm(pts[:, None] - pts[None], axis=-1) <= r  # (N, N)
            support = near.sum(1)
            for i in sorted(range(len(pts)), key=lambda i: (-support[i], -i)):
                guess = pts[near[i]].mean(0)
                if usable(guess):
                    return guess
        if self.view.heatmap is not None and not estimates_only:
            peak = self._heat_peak(self.view.heatmap)[0]
            if usable(peak):
                return peak
        return None

    def _endgame_step(self, guess: np.ndarray, tm: dict) -> Action:
        """Walk to ``guess`` (``endgame_target``); STOP within ``endgame_radius`` of it."""
        self.view.mode = "endgame"
        if np.linalg.norm(guess - self.pose.xz) < self.cfg.endgame_radius:
            self.view.last_mile = "end game: STOP at the best guess"
            return Action.STOP
        if self.target is None or not np.array_equal(self.target, guess):
            self.target, self.target_since, self.plan_cache = guess, self.t, None
        action = self._follow(tm)
        if self.target is None:  # unreachable (``_follow`` dropped it): the next best guess from the next step
            self.endgame_dropped.append(guess)
        return action

    # ------------------------------------------------------------------------------------------------ latent look
    def _look(self, tm: dict) -> Action | None:
        """The look's next action (approach the peak, then turn along the scan headings), or None (no look)."""
        c = self.cfg
        if self.look is None:
            self.look = self._new_look()
            if self.look is None:
                return None
            self.target, self.target_since, self.plan_cache = self.look.xz.copy(), self.t, None
        lk = self.look
        self.view.mode = "look"
        if not lk.scanning:
            near = np.linalg.norm(lk.xz - self.pose.xz) < c.look_reach
            gone = self.target is None or not np.array_equal(self.target, lk.xz)  # unreachable / dropped
            if near or gone or self.t - lk.since > c.target_timeout:
                lk.scanning = True
            else:
                return self._follow(tm)
        while lk.scan < len(c.look_scan):
            err = wrap_angle(lk.yaw + c.look_scan[lk.scan] * TURN_ANGLE - self.pose.yaw)
            turn = turn_towards(err, self.last_action, c.planner)
            if turn is not None:
                return turn
            lk.scan += 1  # this heading's view was matched at this step (the gate is open while looking)
        self._end_look()
        return None

    def _new_look(self) -> LatentLook | None:
        c = self.cfg
        if not c.latent_look or self.t < c.spin_steps or self.latent_peak is None or len(self.looked) >= c.look_max:
            return None
        xz, yaw, mass, t_peak = self.latent_peak
        if self.t - t_peak > c.explore_every or mass < c.look_min_mass:
            return None
        if any(np.linalg.norm(xz - q) < c.look_dedupe for q in self.looked + self.rejected + self.checked):
            return None
        return LatentLook(xz.copy(), yaw, self.t)

    def _end_look(self) -> None:
        if self.look is not None:
            self.looked.append(self.look.xz)
            if self.target is not None and np.array_equal(self.target, self.look.xz):
                self.target = None
            self.look = None

    def _candidate(self) -> np.ndarray | None:
        """The latest vote candidate worth approaching (``approach_candidates``), else None."""
        c = self.cfg
        if not c.approach_candidates or not self.voter.estimates:
            return None
        t, xz = self.voter.estimates[-1]
        if self.t - t > c.candidate_memory:
            return None
        if any(np.linalg.norm(xz - q) < c.exploration.reach_radius for q in self.checked):
            return None
        return xz

    def _approach(self, cand: np.ndarray) -> bool:
        """Target the candidate; False (and the candidate is dropped) once reached or after ``target_timeout``."""
        c = self.cfg
        if self.target is None or not np.array_equal(self.target, cand):
            self.target, self.target_since, self.plan_cache = cand.copy(), self.t, None
        reached = np.linalg.norm(cand - self.pose.xz) < c.exploration.reach_radius
        if reached or self.t - self.target_since > c.target_timeout:
            self.checked.append(cand.copy())
            self.target = None
            return False
        return True

    def _no_progress(self) -> bool:
        """True when, after the look-around, the last ``stuck_window`` positions stay within ``stuck_distance``."""
        c = self.cfg
        self.trail.append(self.pose.xz.copy())
        if self.t < c.spin_steps or len(self.trail) < c.stuck_window:
            return False
        self.trail = self.trail[-c.stuck_window:]
        return float(np.linalg.norm(np.asarray(self.trail) - self.trail[-1], axis=1).max()) < c.stuck_distance

    def _stopper_and_last_mile(self, obs: Observation, tm: dict) -> bool:
        """Run F_stop / the matcher; update the goal estimate; True when the agent should STOP now."""
        c = self.cfg
        t0 = time.perf_counter()
        p = None if self.stop_prob_fn is None else float(self.stop_prob_fn(self.map_state, self.pose, self.query))
        self.view.stop_prob = p
        tm["stopper"] = (time.perf_counter() - t0) * 1e3
        self.fstop_run = self.fstop_run + 1 if p is not None and p >= c.fstop_stop_prob else 0
        if self.fstop_run >= c.fstop_stop_steps:
            return True
        thr = c.stop_threshold if c.stop_threshold is not None else float(getattr(self.stop_prob_fn, "threshold", 0.5))
        periodic = c.match_every > 0 and self.t % c.match_every == 0
        gate = (self.goal_est is not None or p is None or p >= thr or periodic or self._candidate() is not None
                or self.look is not None or self._endgame())
        if not gate:
            self.view.last_mile = "inactive"  # not the stale outcome of a match made steps ago
            return False
        t0 = time.perf_counter()
        res = self._match(obs)
        tm["last_mile"] = (time.perf_counter() - t0) * 1e3
        if res.ok:
            est = goal_in_map(res, self.pose)
            self.estimate_log.append(est)
            self._take_estimate(est, goal_yaw_in_map(res, self.pose), res)
        else:
            self.view.last_mile = res.reason
            if self.goal_est is not None:
                self.lm_failures += 1
                far = np.linalg.norm(self.goal_est - self.pose.xz) > c.lastmile_keep_radius
                if far and self.lm_failures >= c.lastmile_patience:
                    self.goal_est, self.lm_failures, self.target = None, 0, None
                    self.view.last_mile = "lost: back to exploration"
        return self._at_goal_estimate()

    def _at_goal_estimate(self) -> bool:
        """Whether the agent stands at its goal estimate: within ``stop_radius``, or within ``verify_hold_radius``
        while verifying it."""
        if self.goal_est is None:
            return False
        d = float(np.linalg.norm(self.goal_est - self.pose.xz))
        return d < self.cfg.stop_radius or (self.verify_steps > 0 and d < self.cfg.verify_hold_radius)

    def _match(self, obs: Observation) -> LastMileResult:
        """The keypoint estimate, else (``direct_align``) the direct alignment's."""
        self.match_ncc = None
        res = self._keypoint_match(obs)
        pending = self.goal_est is not None or self._candidate() is not None or self._endgame()
        if res.ok or self.aligner is None or not (pending or self.t % max(1, self.cfg.direct_every) == 0):
            return res
        a = self.aligner.estimate(gray_image(obs.rgb), obs.depth)
        if a.ok:
            self.match_ncc = a.ncc
            return LastMileResult(True, res.matches, 0, f"direct: {a.reason}", a.goal_cam, a.R_goal_cur)
        return replace(res, reason=f"{res.reason}; direct: {a.reason}")

    def _keypoint_match(self, obs: Observation) -> LastMileResult:
        """The matcher's estimate; one with ``corroborated_inliers`` .. ``min_inliers`` inliers only when it agrees
        with the nav F_loc heatmap's peak (``corroborate_radius``)."""
        c = self.cfg
        strict = c.last_mile.min_inliers
        if self.latent_peak is None or c.corroborated_inliers >= strict:
            return self.matcher.estimate(obs.rgb, obs.depth)
        res = self.matcher.estimate(obs.rgb, obs.depth, min_inliers=c.corroborated_inliers)
        if res.ok and res.inliers < strict:
            gap = float(np.linalg.norm(goal_in_map(res, self.pose) - self.latent_peak[0]))
            if gap > c.corroborate_radius:
                return replace(res, ok=False, reason=f"{res.inliers} inliers < {strict} "
                                                     f"({gap:.1f} m from the F_loc peak)")
            res = replace(res, reason=f"{res.inliers} inliers, F_loc-corroborated")
        return res

    def _take_estimate(self, est: np.ndarray, yaw: float, res) -> None:
        """A successful match: refine the committed goal, or vote (and commit once enough estimates agree)."""
        c = self.cfg.vote
        if any(np.linalg.norm(est - r) < self.cfg.reject_radius for r in self.rejected):
            self.view.last_mile = f"ignored: {res.distance:.2f} m, near a rejected estimate"
            return
        if self.goal_est is not None and np.linalg.norm(est - self.goal_est) <= c.refine_radius:
            self.goal_est, self.goal_yaw, self.lm_failures, self.plan_cache = est, yaw, 0, None
            self.voter.add(est, self.t)
            self.last_ok_step, self.last_ok_distance = self.t, res.distance
            self.view.last_mile = f"ok: {_how(res)}, {res.distance:.2f} m"
            return
        voted = self.voter.add(est, self.t)
        if voted is None:
            self.view.last_mile = (f"candidate {self.voter.support(est)}/{c.needed}: {_how(res)}, "
                                   f"{res.distance:.2f} m")
            return
        self.goal_est, self.goal_yaw, self.lm_failures, self.plan_cache = voted, yaw, 0, None
        self.last_ok_step, self.last_ok_distance, self.verify_steps, self.verify_scan = self.t, res.distance, 0, 0
        self.weak_verifies = 0
        self.view.last_mile = f"ok (confirmed): {_how(res)}, {res.distance:.2f} m"

    def _stop_or_verify(self, tm: dict) -> Action:
        """STOP when a match made at this step confirms the goal is near; otherwise turn to the goal heading and look,
        and reject the estimate when that finds nothing (``verify_stop``)."""
        c = self.cfg
        verifying = self.last_ok_step == self.t and self.last_ok_distance < c.verify_distance
        if not c.verify_stop or (verifying and self._strong_enough()):
            if not self._render_check_passes(tm):
                return Action.TURN_LEFT
            self.view.mode = "stop"
            return Action.STOP
        self.view.mode = "verify"
        self.verify_steps += 1
        while self.verify_steps <= c.verify_budget and self.goal_yaw is not None \
                and self.verify_scan < len(c.verify_scan):
            err = wrap_angle(self.goal_yaw + c.verify_scan[self.verify_scan] * TURN_ANGLE - self.pose.yaw)
            turn = turn_towards(err, self.last_action, c.planner)
            if turn is not None:
                return turn
            self.verify_scan += 1  # looked along this heading (this step's match failed): the next one
        self._reject_goal()
        return Action.TURN_LEFT

    def _strong_enough(self) -> bool:
        """Whether this step's verifying match may verify a STOP: keypoints, or direct alignment at ``stop_min_ncc``,
        or the ``stop_persist_k``-th one at ``stop_persist_ncc`` on this estimate (a weak one is counted here)."""
        c = self.cfg
        if self.match_ncc is None or self.match_ncc >= c.stop_min_ncc:
            return True
        if c.stop_persist_k < 1 or self.match_ncc < c.stop_persist_ncc:
            return False
        if self.weak_step != self.t:  # one count per step, however often this step asks
            self.weak_verifies, self.weak_step = self.weak_verifies + 1, self.t
        if self.weak_verifies < c.stop_persist_k:
            return False
        self.view.last_mile += f" (verified by persistence: {self.weak_verifies} matches >= {c.stop_persist_ncc})"
        return True

    def _render_check_passes(self, tm: dict) -> bool:
        """``render_check``: the map rendered at the estimated goal camera agrees with the goal view (else the
        estimate is rejected); True when the check is off or has no goal heading."""
        if self.render_checker is None or self.goal_est is None or self.goal_yaw is None:
            return True
        t0 = time.perf_counter()
        pose = Pose2D(float(self.goal_est[0]), float(self.goal_est[1]), float(self.goal_yaw))
        res = self.render_checker.check(self.model, self.map_state, pose)
        tm["render_check"] = (time.perf_counter() - t0) * 1e3
        if res.ok:
            return True
        self._reject_goal(f"rejected: the map rendered at the estimate differs from the goal ({res.reason})")
        return False

    def _reject_goal(self, why: str = "rejected: no match at the estimated goal") -> None:
        """The goal estimate did not survive verification: forget it and the votes for it, explore again."""
        bad = self.goal_est
        self.rejected.append(bad)
        self.voter.forget(bad, self.cfg.reject_radius)
        self.goal_est, self.goal_yaw, self.target, self.plan_cache = None, None, None, None
        self.verify_steps, self.verify_scan, self.lm_failures, self.weak_verifies = 0, 0, 0, 0
        self.view.mode = "explore"
        self.view.last_mile = why

    # ------------------------------------------------------------------------------------------------ exploration
    def _window(self, extra_xz: list[np.ndarray]) -> tuple[int, int, int, int]:
        r0, r1, c0, c1 = self.occ.window(self.cfg.window_margin)
        n = self.cfg.occupancy.cells
        m = int(round(self.cfg.window_margin / self.cfg.occupancy.cell_size))
        for p in extra_xz:
            rc = self.occ.xz_to_cell(p)
            r0, r1 = max(0, min(r0, rc[0] - m)), min(n, max(r1, rc[0] + m + 1))
            c0, c1 = max(0, min(c0, rc[1] - m)), min(n, max(c1, rc[1] + m + 1))
        return r0, r1, c0, c1

    def _choose_target(self, tm: dict) -> None:
        c = self.cfg
        reached = self.target is not None and np.linalg.norm(self.target - self.pose.xz) < c.exploration.reach_radius
        timed_out = self.t - self.target_since > c.target_timeout
        if self.target is not None and (reached or timed_out):
            self.visited.append(self.target)
            self.target = None
        if self.target is not None and self.t - self.last_explore < c.explore_every:
            return
        keep = self.target if (self.target is not None and c.retarget_margin > 0 and self.look is None) else None
        t0 = time.perf_counter()
        r0, r1, c0, c1 = self._window([self.pose.xz])
        self.view.occupancy = self.occ.state()
        state = self.view.occupancy[r0:r1, c0:c1]
        blocked = self.occ.blocked[r0:r1, c0:c1]
        s = c.occupancy.cell_size
        a_rc = self._agent_cell(np.array([r0, c0]), state.shape)
        dist = arrival_field(speed_map(state, s, c.planner, blocked), tuple(a_rc), s)
        tm["graph_fmm"] = (time.perf_counter() - t0) * 1e3
        if c.explorer == "frontier":
            target_rc = select_frontier(state, dist, c.frontier, s)
        else:
            target_rc = self._graph_target(state, blocked, dist, (r0, c0), tm, keep)
            if keep is not None and target_rc is keep:
                self.last_explore = self.t  # the current target stays: no new plan, its timeout keeps running
                tm["explore"] = (time.perf_counter() - t0) * 1e3
                return
        if target_rc is None:
            target_rc = select_frontier(state, dist, c.frontier, s)  # graph has no candidate: nearest frontier
        self.target = None if target_rc is None else self.occ.cell_to_xz(np.asarray(target_rc) + (r0, c0))
        self.target_since, self.last_explore = self.t, self.t
        self.plan_cache = None
        tm["explore"] = (time.perf_counter() - t0) * 1e3

    def _graph_target(self, state: np.ndarray, blocked: np.ndarray, dist: np.ndarray, offset: tuple[int, int],
                      tm: dict, keep: np.ndarray | None = None) -> np.ndarray | None:
        """The chosen node's cell in the planning window (None: no candidate), or ``keep`` itself (the current
        target, map x-z) when a candidate near it scores within ``retarget_margin`` of the best."""
        c = self.cfg
        s = c.occupancy.cell_size
        t0 = time.perf_counter()
        occupied = (state == OCCUPIED) | blocked
        g = build_graph(state == FREE, occupied, s, c.graph)
        tm["graph"] = (time.perf_counter() - t0) * 1e3
        nodes = g.nodes  # (K, 2) grid (row, col); frontier nodes appended after the graph's (edges index the graph's)
        if c.exploration.frontier_nodes:
            nodes = np.concatenate([nodes.reshape(-1, 2), frontier_targets(state, dist, c.frontier)])
        nodes_xz = self.occ.cell_to_xz(nodes + offset)
        rc = np.rint(nodes).astype(np.int64)
        d = dist[rc[:, 0], rc[:, 1]] if len(rc) else np.zeros(0)
        expl = exploration_scores(state, nodes, s, c.exploration.n_rays, c.exploration.ray_length)
        lat = np.zeros(len(rc))
        heat = None
        if self.latent_score_fn is not None and c.exploration.mode != "exploration" and len(rc):
            t1 = time.perf_counter()
            heat = self.latent_score_fn(self.map_state, self.query)
            lat = latent_scores(heat, nodes_xz, c.exploration.latent_sigma, self.model.cfg.map.cell_size)
            lat = inhibit_visited(lat, nodes_xz, np.asarray(self.visited), c.exploration.latent_inhibit_radius)
            tm["localization"] = (time.perf_counter() - t1) * 1e3
        if c.latent_look or c.corroborated_inliers < c.last_mile.min_inliers:  # the peak's only users (off by default)
            if self.look_score_fn is not None:
                t1 = time.perf_counter()
                self._record_peak(self.look_score_fn(self.map_state, self.query), self.look_score_fn)
                tm["look_localization"] = (time.perf_counter() - t1) * 1e3
            elif heat is not None:
                self._record_peak(heat, self.latent_score_fn)
        cand = d >= c.exploration.reach_radius
        for v in self.visited:
            cand &= np.linalg.norm(nodes_xz - v[None], axis=1) >= c.exploration.reach_radius
        sc = select_node(expl, d, lat, cand, c.exploration)
        self.view.nodes_xz, self.view.edges, self.view.heatmap = nodes_xz, g.edges(), heat
        self.view.scores = {"exploration": sc.exploration, "inv_distance": sc.inv_distance, "latent": sc.latent,
                            "total": sc.total}
        if sc.chosen < 0:
            return None
        if keep is not None and keeps_target(sc, nodes_xz, keep, c.exploration.reach_radius, c.retarget_margin):
            return keep
        return nodes[sc.chosen]

    def _record_peak(self, heat: np.ndarray, score_fn: LatentScoreFn | None) -> None:
        """Store the heatmap's smoothed peak, its mass within 1 m and F_loc's heading (for ``latent_look``)."""
        yaw = getattr(score_fn, "last_yaw", None)
        if yaw is None:
            self.latent_peak = None
            return
        xz, h = self._heat_peak(heat)
        cs = self.model.cfg.map.cell_size
        near = np.linalg.norm(cell_to_map_xz(np.indices(h.shape).transpose(1, 2, 0), h.shape[0], cs) - xz, axis=-1) <= 1.0
        self.latent_peak = (xz, float(yaw), float(h[near].sum()), self.t)

    def _heat_peak(self, heat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The heatmap's peak after smoothing by ``exploration.latent_sigma`` (map x-z), and the heatmap with
        non-finite cells zeroed (Hm, Wm)."""
        cs = self.model.cfg.map.cell_size
        h = np.nan_to_num(np.asarray(heat, np.float64), nan=0.0, neginf=0.0, posinf=0.0)
        hs = ndimage.gaussian_filter(h, self.cfg.exploration.latent_sigma / cs, mode="constant")
        rc = np.array(np.unravel_index(int(hs.argmax()), hs.shape))
        return cell_to_map_xz(rc, hs.shape[0], cs), h

    # ------------------------------------------------------------------------------------------------ following
    def _follow(self, tm: dict) -> Action:
        c = self.cfg
        t0 = time.perf_counter()
        if self.target is None:
            tm["planning"] = (time.perf_counter() - t0) * 1e3
            return Action.TURN_LEFT
        s = c.occupancy.cell_size
        pc = self.plan_cache
        stale = pc is None or self.t - pc["t"] >= c.replan_every or not np.array_equal(pc["target"], self.target)
        if stale:
            pc = self._replan()
        a_rc = self._agent_cell(pc["offset"], pc["field"].shape)
        raw = descend(pc["field"], tuple(a_rc), escape_cells=int(round(c.planner.escape_radius / s)))
        if len(raw) == 0:
            if self.goal_est is not None and np.linalg.norm(self.goal_est - self.pose.xz) < c.stop_radius_blocked:
                tm["planning"] = (time.perf_counter() - t0) * 1e3
                return self._stop_or_verify(tm)
            if self.goal_est is None:
                if self.view.mode == "candidate":  # an unreachable candidate is not approached again
                    self.checked.append(self.target.copy())
                self.visited.append(self.target)
                self.target = None
            tm["planning"] = (time.perf_counter() - t0) * 1e3
            return Action.TURN_LEFT
        trav = pc["trav"]
        if not np.isfinite(pc["field"][a_rc[0], a_rc[1]]):
            # the path escapes from inside an inflated obstacle: the line of sight starts at the escape radius
            # (else the carrot is the escape cell next to the agent, whose bearing flips with every small move)
            trav = _with_disc(trav, a_rc, int(round(c.planner.escape_radius / s)))
        if pc.get("substitute") is not None and len(raw) <= 2 and self.goal_est is not None \
                and np.linalg.norm(self.goal_est - self.pose.xz) < c.stop_radius_blocked:
            tm["planning"] = (time.perf_counter() - t0) * 1e3
            return self._stop_or_verify(tm)  # as near the unreachable estimate as the map allows
        path = string_pull(raw, trav) if stale else raw
        self.view.path_xz = self.occ.cell_to_xz(path + pc["offset"])
        goal_pt = carrot(raw, a_rc.astype(np.float64), trav, c.planner.lookahead / s)
        goal_xz = self.occ.cell_to_xz(goal_pt + pc["offset"]) if goal_pt is not None else self.target
        if len(raw) <= 1:
            goal_xz = self.target
        free = self._forward_free()
        action = steer(self.pose.xz, self.pose.yaw, goal_xz, free, c.planner, self.last_action)
        aligned = turn_towards(heading_to(self.pose.xz, self.pose.yaw, goal_xz), self.last_action, c.planner) is None
        self.blocked_turns = blocked_count(self.blocked_turns, aligned, free, self.last_action)
        if self.blocked_turns > c.blocked_turns_forward:
            # the plan goes ahead but the map says the step is blocked (an inflated or stale cell): try the step;
            # a real obstacle then shows as a collision, is marked and re-planned around (else turn-back-and-forth
            # deadlock, measured in 2 of 12 test episodes)
            self.blocked_turns = 0
            action = Action.MOVE_FORWARD
        near_goal = self.goal_est is not None and np.linalg.norm(self.goal_est - self.pose.xz) < c.stop_radius_blocked
        if near_goal and self.collisions >= 2:
            action = self._stop_or_verify(tm)
        tm["planning"] = (time.perf_counter() - t0) * 1e3
        return action

    def _field_to(self, target_xz: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Fast-marching arrival field from ``target_xz`` (snapped to the nearest traversable cell within 0.5 m) on
        the planning window around the agent and the target, that window's speed map, and its (row, col) offset."""
        c = self.cfg
        s = c.occupancy.cell_size
        r0, r1, c0, c1 = self._window([self.pose.xz, target_xz])
        self.view.occupancy = self.occ.state()
        state = self.view.occupancy[r0:r1, c0:c1]
        blocked = self.occ.blocked[r0:r1, c0:c1]
        speed = speed_map(state, s, c.planner, blocked)
        g_rc = self.occ.xz_to_cell(target_xz) - (r0, c0)
        g_rc = _nearest_traversable(speed > 0, g_rc, int(round(0.5 / s)))
        return arrival_field(speed, tuple(g_rc), s), speed, np.array([r0, c0])

    def _replan(self) -> dict:
        c = self.cfg
        field_, speed, offset = self._field_to(self.target)
        trav = speed > 0
        a_rc = self._agent_cell(offset, speed.shape)
        substitute = None
        escape = int(round(c.planner.escape_radius / c.occupancy.cell_size))
        if (c.approach_unreachable_goal and self.goal_est is not None and np.array_equal(self.target, self.goal_est)
                and len(descend(field_, tuple(a_rc), max_steps=1, escape_cells=escape)) == 0):
            substitute = nearest_reachable(speed, a_rc, self.occ.xz_to_cell(self.target) - offset, escape,
                                           c.occupancy.cell_size)
            if substitute is not None:
                field_ = arrival_field(speed, tuple(substitute), c.occupancy.cell_size)
        trav[a_rc[0], a_rc[1]] = True
        self.plan_cache = {"t": self.t, "target": self.target.copy(), "field": field_, "trav": trav,
                           "offset": offset, "substitute": substitute}
        return self.plan_cache

    def _agent_cell(self, offset: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
        """The agent's (row, col) in a planning window of ``shape`` at ``offset``, clamped to the window. Only an
        estimated pose off the occupancy grid (``OccupancyConfig.cells`` x ``cell_size``, centred on the start) is
        ever clamped (the window covers the agent's cell otherwise): the agent then plans from the grid's edge. Before,
        the fast marching raised, or a -1 index read the window's far side: test200 apt_3002_28 under noise, step
        393, column -1 (the start 15.9 m from the apartment's far wall, the grid reaching 16 m; the estimate drifted
        past the edge)."""
        rc = self.occ.xz_to_cell(self.pose.xz) - np.asarray(offset)
        return np.clip(rc, 0, np.asarray(shape) - 1)

    def _forward_free(self) -> bool:
        """Whether the forward step's swept disc (body radius) avoids occupied cells."""
        c = self.cfg
        s = c.occupancy.cell_size
        occ = self.occ.occupied()
        f = self.pose.forward_xz()
        n = int(math.ceil((FORWARD_STEP + c.planner.body_radius) / s))
        pts = self.pose.xz[None] + f[None] * (np.arange(1, n + 1) * s)[:, None]
        r = int(math.ceil(c.planner.body_radius / s))
        dy, dx = np.mgrid[-r: r + 1, -r: r + 1]
        disc = np.stack([dy[dy ** 2 + dx ** 2 <= r * r], dx[dy ** 2 + dx ** 2 <= r * r]], 1)
        rc = self.occ.xz_to_cell(pts)[:, None] + disc[None]
        rc = rc.reshape(-1, 2)
        N = occ.shape[0]
        ok = (rc >= 0).all(1) & (rc < N).all(1)
        return not bool(occ[rc[ok, 0], rc[ok, 1]].any())


def nearest_reachable(speed: np.ndarray, agent_rc: np.ndarray, goal_rc: np.ndarray, escape_cells: int,
                      cell_size: float, min_gain: float = 0.1) -> np.ndarray | None:
    """The cell reachable from the agent (``speed`` (R, C) > 0 cells, fast marching from the agent's cell or the
    nearest traversable one within ``escape_cells``) nearest ``goal_rc`` (ties: the nearer to the agent), if it is at
    least ``min_gain`` metres nearer the goal than the agent is; else None. (row, col) cells."""
    start = _nearest_traversable(speed > 0, np.asarray(agent_rc), escape_cells)
    if not speed[start[0], start[1]] > 0:
        return None
    from_agent = arrival_field(speed, (int(start[0]), int(start[1])), cell_size)
    cand = np.argwhere(np.isfinite(from_agent))
    d_goal = np.linalg.norm(cand - np.asarray(goal_rc)[None], axis=1)
    best = np.lexsort((from_agent[cand[:, 0], cand[:, 1]], d_goal))[0]
    if (np.linalg.norm(np.asarray(agent_rc) - goal_rc) - d_goal[best]) * cell_size < min_gain:
        return None
    return cand[best]


def _with_disc(mask: np.ndarray, rc: np.ndarray, radius: int) -> np.ndarray:
    """A copy of ``mask`` (R, C) bool with the disc of ``radius`` cells around ``rc`` (row, col) set."""
    R, C = mask.shape
    rr, cc = np.ogrid[:R, :C]
    return mask | ((rr - int(rc[0])) ** 2 + (cc - int(rc[1])) ** 2 <= radius * radius)


def blocked_count(count: int, aligned: bool, free: bool, last_action: Action | None) -> int:
    """The number of times the agent was aligned with its path while the forward step looked blocked, since its
    last forward step. Turns in between do not reset it: the blocked-step turn (:func:`planner.steer`) can take the
    heading out of the tolerance and the next turn back into it, and a count of consecutive blocked steps then never
    grows (measured: 37 actions turning left and right at the mouth of a 0.4 m passage with noise on)."""
    if aligned and not free:
        return count + 1
    if last_action == Action.MOVE_FORWARD:
        return 0
    return count


def _nearest_traversable(trav: np.ndarray, rc: np.ndarray, radius: int) -> np.ndarray:
    """``rc`` if traversable, else the nearest traversable cell within ``radius`` cells (else ``rc``)."""
    R, C = trav.shape
    r, c = int(np.clip(rc[0], 0, R - 1)), int(np.clip(rc[1], 0, C - 1))
    if trav[r, c]:
        return np.array([r, c])
    cell = nearest_cell(trav, (r, c), radius)
    return np.array([r, c]) if cell is None else cell


def _how(res: LastMileResult) -> str:
    """How an accepted estimate was made, for the UI's last-mile text."""
    return "direct alignment" if res.reason.startswith("direct") else f"{res.inliers} inliers"
