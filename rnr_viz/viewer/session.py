"""The viewer's episode controller: simulator + agent + the shared ``step_episode`` loop + the RNR-Map pipeline.

A :class:`Session` advances :func:`rnr_viz.tasks.runner.step_episode` one tick at a time (the loop is never
re-implemented here, style anchor A7). Around each tick it dead-reckons the odometry pose, integrates the observation
into the viewer's RNR-Map (:class:`~rnr_viz.viewer.mapping.MapPipeline`; skipped when the agent maps itself), reads
the agent's view (graph, heatmap, tracked pose, occupancy) and appends a :class:`~rnr_viz.viewer.records.StepRecord`
to the :class:`~rnr_viz.viewer.records.Recording`. Not thread-safe: the app calls it under ``AppState.lock``.

Pairing the agent's state with the records: at tick k the agent acts on observation k-1 and the simulator then yields
observation k. The agent's estimated pose therefore belongs to record k-1 (which is updated with it); record k gets
that estimate moved by observation k's odometry (the agent's own prior for its next step; F_track refines it one
tick later, and the record is updated then). The map, heatmap and plan of record k are the agent's state after it
chose action k.
"""

import math
import time
from collections.abc import Iterator
from dataclasses import asdict, dataclass, field, replace

import numpy as np

from rnr_viz.geometry.transforms import Pose2D
from rnr_viz.model.latent_map import LatentMap
from rnr_viz.scene.types import Action, Observation
from rnr_viz.tasks.agents import Agent
from rnr_viz.tasks.episodes import Episode, make_episode
from rnr_viz.tasks.measures import default_measures
from rnr_viz.tasks.runner import StepRecord as LoopRecord
from rnr_viz.tasks.runner import step_episode
from rnr_viz.viewer.agents import MANUAL, ManualAgent, build_agent, read_agent_view
from rnr_viz.viewer.mapping import MapPipeline
from rnr_viz.viewer.records import Recording, StepRecord


@dataclass(frozen=True)
class SessionConfig:
    """Episode-loop settings of the viewer."""

    max_steps: int = 500
    """Step limit per episode."""
    snapshot_every: int = 10
    """Keep the full latent map every this many steps (and at the last step)."""
    seed: int = 0
    """Seed of stochastic agents and of random episodes."""
    agent_weights: str | None = None
    """RNR-Map autoencoder checkpoint for agents that map themselves (None: their default, rnr_viz/weights)."""


LOOP_TIMINGS: tuple[str, ...] = ("agent_ms", "sim_ms", "map_ms", "pca_ms")
"""The parts of one viewer tick that add up to it (the agent's own per-module timings are inside ``agent_ms``)."""


class _TimedAgent:
    """Wraps an agent to time ``act`` (the rest of a tick is the simulator and the measures)."""

    def __init__(self, agent: Agent) -> None:
        self.agent = agent
        self.seconds = 0.0

    def reset(self, episode: Episode, goal_rgb: np.ndarray, goal_depth: np.ndarray) -> None:
        self.agent.reset(episode, goal_rgb, goal_depth)

    def act(self, obs: Observation) -> Action:
        t0 = time.perf_counter()
        try:
            return self.agent.act(obs)
        finally:
            self.seconds = time.perf_counter() - t0


@dataclass
class EpisodeSummary:
    """Final measures of the episodes finished in this session (for the running SR / SPL)."""

    rows: list[dict[str, float]] = field(default_factory=list)

    def add(self, measures: dict[str, float]) -> None:
        self.rows.append(dict(measures))

    def mean(self, key: str) -> float:
        vals = [r[key] for r in self.rows if key in r]
        return float(np.mean(vals)) if vals else math.nan


def random_episode(sim, rng: np.random.Generator, episode_id: str = "random", tries: int = 200) -> Episode:
    """A random image-goal episode in ``sim``'s scene: navigable start and goal with a finite geodesic distance,
    NRNS labels when the distance is in [1.5, 10] m (else labelled by the nearest band)."""
    best: tuple[Pose2D, Pose2D, float] | None = None
    for _ in range(tries):
        start, goal = sim.sample_navigable_pose(rng), sim.sample_navigable_pose(rng)
        geo = sim.geodesic_distance(start.xz, goal.xz)
        if not math.isfinite(geo):
            continue
        ep = make_episode(episode_id, sim.mesh.name, start, goal, sim.mesh.floor_y, geo)
        if ep is not None:
            return ep
        if best is None or geo > best[2]:
            best = (start, goal, geo)
    if best is None:
        raise ValueError(f"scene {sim.mesh.name!r}: no two connected navigable points found in {tries} tries")
    start, goal, geo = best  # a small scene: keep the longest pair, labelled easy
    euclid = float(np.linalg.norm(goal.xz - start.xz))
    return Episode(episode_id, sim.mesh.name, start, goal, sim.mesh.floor_y, geo, euclid, "curved", "easy")


class Session:
    """Runs one episode at a time in ``sim`` with a named agent and records every step (see module docstring)."""

    def __init__(self, sim, mapper: MapPipeline, cfg: SessionConfig | None = None) -> None:
        self.sim = sim
        self.mapper = mapper
        self.cfg = cfg or SessionConfig()
        self.summary = EpisodeSummary()
        self.agent_name = MANUAL
        self.agent: Agent = ManualAgent()
        self.episode: Episode | None = None
        self.recording: Recording | None = None
        self.done = True
        self._timed: _TimedAgent | None = None
        self._loop: Iterator[LoopRecord] | None = None
        self._odom = Pose2D.identity()
        self._occ_src: tuple[np.ndarray, np.ndarray] | None = None
        """(the agent's last occupancy array, its resampling on the navigability grid)."""
        self.hz: dict[str, float] = {}
        self.scene_ref = ""
        """The scene file (stored in recordings so ``app.py --episode FILE`` reopens the same scene)."""

    # ------------------------------------------------------------------------------------------------ episode

    def start(self, episode: Episode, agent_name: str | None = None, start_pose: Pose2D | None = None) -> StepRecord:
        """Begin ``episode`` (optionally from ``start_pose``) with a fresh agent; returns the step-0 record.

        Raises:
            ValueError: for an agent that cannot be built, or a start pose that is not navigable.
        """
        name = agent_name or self.agent_name
        agent = build_agent(name, self.sim, self.cfg.seed, self.cfg.agent_weights)
        if start_pose is not None:
            episode = replace(episode, start=start_pose)
        obs = self.sim.reset(episode.start)  # step_episode resets again at its first tick: same pose, same view
        goal_rgb, goal_depth = self.sim.observe(episode.goal)
        self.agent_name, self.agent, self.episode = name, agent, episode
        self._timed = _TimedAgent(agent)
        self._loop = step_episode(self.sim, self._timed, episode, default_measures(self.cfg.max_steps),
                                  self.cfg.max_steps)
        self.mapper.reset(episode.start, episode.floor_y)
        self._odom = episode.start
        self._occ_src = None
        self.recording = Recording(config={"agent": name, "session": asdict(self.cfg), "noise": list(self.sim.noise),
                                           "scene": self.sim.mesh.name, "scene_path": self.scene_ref},
                                   episode=episode, goal_rgb=goal_rgb, goal_depth=goal_depth, T_world_map=episode.start)
        self.done = False
        init = {"distance_to_goal": self.sim.geodesic_distance(episode.start.xz, episode.goal.xz)}
        rec = self._record(obs, -1, 0, init, {"sim_ms": 0.0})
        self.hz = {}  # rates of this agent's ticks only (the reset record maps in the viewer, not in the agent)
        return rec

    @property
    def step(self) -> int:
        return 0 if self.recording is None else self.recording.records[-1].step

    @property
    def last(self) -> StepRecord | None:
        return None if self.recording is None or not self.recording.records else self.recording.records[-1]

    @property
    def is_manual(self) -> bool:
        return isinstance(self.agent, ManualAgent)

    def tick(self, action: Action | None = None) -> StepRecord | None:
        """Advance the loop by one action (``action`` is required for the manual agent, ignored otherwise).

        Returns the new record, or None when the episode is over.
        """
        if self.done or self._loop is None or self._timed is None:
            return None
        if self.is_manual:
            if action is None:
                raise ValueError("the manual agent needs an action for each step")
            self.agent.pending = Action(action)  # type: ignore[attr-defined]
        t0 = time.perf_counter()
        try:
            rec = next(self._loop)
        except StopIteration:
            self.done = True
            return None
        loop_s = time.perf_counter() - t0
        timings = {"agent_ms": 1e3 * self._timed.seconds, "sim_ms": 1e3 * (loop_s - self._timed.seconds)}
        if rec.action != Action.STOP:
            self._odom = self._odom.compose(Pose2D.from_odometry(*rec.obs.odometry))
        out = self._record(rec.obs, int(rec.action), rec.step, rec.measures, timings, moved=rec.action != Action.STOP)
        if rec.done:
            self.done = True
            self.summary.add(rec.measures)
        return out

    # ------------------------------------------------------------------------------------------------ recording

    def _record(self, obs: Observation, action: int, step: int, measures: dict[str, float],
                timings: dict[str, float], moved: bool = True) -> StepRecord:
        """Append the record of observation ``obs`` (``moved``: the action was not STOP, ``obs`` is new)."""
        assert self.recording is not None
        view = read_agent_view(self.agent, self.mapper.T_world_map)
        own_map = view is not None and view.latent_state is not None
        est = None if view is None else self._pair_estimate(view.est_pose, obs, moved)
        t0 = time.perf_counter()
        if own_map:
            self._adopt_agent_map(view.latent_state)  # its mapping time is the agent's "mapping"
        elif moved:
            pose_src = self._odom if self.mapper.cfg.pose_source == "odometry" else obs.gt_pose
            self.mapper.integrate(obs.rgb, obs.depth, self.mapper.world_to_map(pose_src))
            timings["map_ms"] = 1e3 * (time.perf_counter() - t0)
        t0 = time.perf_counter()
        pca = self.mapper.pca_image()
        timings["pca_ms"] = 1e3 * (time.perf_counter() - t0)
        if view is not None and view.timings_ms:
            timings |= {f"{k}_ms": v for k, v in view.timings_ms.items() if k != "total"}  # total = agent_ms
        snapshot = None
        if step % self.cfg.snapshot_every == 0 or self.done:
            snapshot = self._snapshot()
        rec = StepRecord(step=step, action=action, gt_pose=obs.gt_pose, odom_pose=self._odom,
                         est_pose=est, rgb=obs.rgb, depth=obs.depth.astype(np.float16),
                         collided=bool(obs.collided), measures=dict(measures), pca=pca,
                         heatmap=None if view is None else view.heatmap, plan=None if view is None else view.plan,
                         snapshot=snapshot, timings_ms=timings, stop_prob=None if view is None else view.stop_prob,
                         occupancy=self._occupancy(view), agent_status=None if view is None else view.status)
        self.recording.records.append(rec)
        self._update_hz(timings)
        return rec

    def _pair_estimate(self, est: Pose2D | None, obs: Observation, moved: bool) -> Pose2D | None:
        """The estimated pose for the new record; ``est`` (the agent's, for the previous observation) goes to the
        previous record (see the module docstring)."""
        assert self.recording is not None
        recs = self.recording.records
        if est is None or not recs:
            return est
        recs[-1] = replace(recs[-1], est_pose=est)
        return est.compose(Pose2D.from_odometry(*obs.odometry)) if moved else est

    def _occupancy(self, view) -> np.ndarray | None:
        """The agent's occupancy on the simulator's navigability grid (resampled only when the agent's map changed)."""
        if view is None or view.occupancy is None or view.occupancy_cell is None:
            return None
        if self._occ_src is not None and self._occ_src[0] is view.occupancy:
            return self._occ_src[1]
        from rnr_viz.viewer.panel_images import occupancy_on_grid

        g = self.sim.nav_grid
        grid = occupancy_on_grid(view.occupancy, view.occupancy_cell, self.mapper.T_world_map, g.navigable.shape,
                                 g.origin_xz, g.res)
        self._occ_src = (view.occupancy, grid)
        return grid

    def finalize_snapshot(self) -> None:
        """Make sure the last record has a full-map snapshot (called before export)."""
        last = self.last
        if last is not None and last.snapshot is None and self.recording is not None:
            self.recording.records[-1] = replace(last, snapshot=self._snapshot())

    def _snapshot(self) -> int:
        assert self.recording is not None
        s = self.mapper.state
        self.recording.snapshots.append((s.latents.numpy().astype(np.float16), s.counts.numpy().copy()))
        return len(self.recording.snapshots) - 1

    def _adopt_agent_map(self, latent_state) -> None:
        """Show the agent's own RNR-Map instead of the viewer's (LatentMap or MapState)."""
        import torch

        from rnr_viz.model.rnr_map import MapState

        if isinstance(latent_state, LatentMap):
            latent_state = MapState(torch.from_numpy(latent_state.latents), torch.from_numpy(latent_state.counts))
        self.mapper.state = latent_state
        self.mapper.frames += 1

    def _update_hz(self, timings: dict[str, float]) -> None:
        """Exponential moving average of each module's rate, Hz (``step_ms``: the whole tick, :data:`LOOP_TIMINGS`)."""
        step = sum(timings.get(k, 0.0) for k in LOOP_TIMINGS)
        for k, ms in [*timings.items(), ("step_ms", step)]:
            if ms < 0.05:  # a module that did not run this step (STOP, agent-built map)
                continue
            old = self.hz.get(k)
            self.hz[k] = 1e3 / ms if old is None else 0.8 * old + 0.2 * 1e3 / ms

    def snapshot_state(self, index: int):
        """The ``MapState`` of recording snapshot ``index`` (float32 tensors)."""
        import torch

        from rnr_viz.model.rnr_map import MapState

        assert self.recording is not None
        lat, cnt = self.recording.snapshots[index]
        return MapState(torch.from_numpy(lat.astype(np.float32)), torch.from_numpy(cnt.astype(np.float32)))
