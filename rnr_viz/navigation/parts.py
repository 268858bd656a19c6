"""Injectable pieces of the navigation agent: the target map m_trg, the callables that wrap F_loc / F_stop / F_track,
their loaders (latent score off, with a log line, when weights are missing), and the UI view :class:`AgentView`.
"""

import logging
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol

import numpy as np
import torch
from jaxtyping import Float, UInt8

from rnr_viz.geometry.camera import Intrinsics
from rnr_viz.geometry.transforms import Pose2D
from rnr_viz.model.rnr_map import MapState, RNRMap

log = logging.getLogger("rnr_viz.navigation")


@dataclass
class QueryMap:
    """m_trg: the goal RGB-D registered alone at the origin, an odd ``n x n`` window with the camera at its centre."""

    latents: Float[torch.Tensor, "D n n"]
    counts: Float[torch.Tensor, "n n"]


LatentScoreFn = Callable[[MapState, QueryMap], Float[np.ndarray, "Hm Wm"]]
"""``(map, m_trg) -> heatmap``: probabilities over the RNR-Map cells (the nav F_loc)."""
StopProbFn = Callable[[MapState, Pose2D, QueryMap], float]
"""``(map, agent pose in the map frame, m_trg) -> P(near the target)`` (F_stop)."""


class PoseTracker(Protocol):
    """F_track: refine the odometry-composed pose (map frame) of a view against the map built so far."""

    def track(self, state: MapState, prior: Pose2D, rgb: UInt8[np.ndarray, "H W 3"],
              depth: Float[np.ndarray, "H W"]) -> Pose2D: ...


class TrackerAdapter:
    """:class:`PoseTracker` over ``rnr_viz.model.tracker.Tracker`` (``track(state, rgb, depth, pose_init) ->
    (pose (3,), loss, info)``)."""

    def __init__(self, tracker) -> None:
        self.tracker = tracker
        self.last_skipped = True
        """Whether the last call kept the prior without tracking (empty map or too little coverage)."""

    @property
    def cfg(self):
        """The wrapped tracker's ``TrackerConfig`` (the agent's odometry calibrator takes its settings)."""
        return self.tracker.cfg

    def reseed(self, seed: int | list[int]) -> None:
        """Restart the wrapped tracker's random pixel sampling (per episode)."""
        self.tracker.reseed(seed)

    def track(self, state: MapState, prior: Pose2D, rgb: np.ndarray, depth: np.ndarray) -> Pose2D:
        self.last_skipped = True
        if not bool((state.counts > 0).any()):
            return prior
        pose, _loss, info = self.tracker.track(state, rgb, depth, prior.as_array())
        self.last_skipped = bool(info.skipped)
        return Pose2D(float(pose[0]), float(pose[1]), float(pose[2]))


def build_query(model: RNRMap, goal_rgb: UInt8[np.ndarray, "H W 3"], goal_depth: Float[np.ndarray, "H W"],
                K: Intrinsics, cells: int = 33) -> QueryMap:
    """m_trg of a goal view (``rnr_viz.model.query.embed_query``)."""
    from rnr_viz.model.query import embed_query

    rgb, depth = to_tensors(goal_rgb, goal_depth)
    m = model.cfg.map
    with torch.no_grad():
        feat = model.encode(rgb[None], depth[None])
        lat, cnt = embed_query(feat, depth[None], K, cells, m.cell_size, m.max_depth)
    return QueryMap(lat[0], cnt[0])


def to_tensors(rgb: UInt8[np.ndarray, "H W 3"], depth: Float[np.ndarray, "H W"]
               ) -> tuple[Float[torch.Tensor, "3 H W"], Float[torch.Tensor, "H W"]]:
    """uint8 RGB and float depth to the model's float tensors (RGB in [0, 1])."""
    if rgb.ndim != 3 or rgb.shape[2] != 3 or depth.shape != rgb.shape[:2]:
        raise ValueError(f"expected rgb (H,W,3) and depth (H,W), got {rgb.shape}, {depth.shape}")
    r = torch.from_numpy(np.ascontiguousarray(rgb)).permute(2, 0, 1).float() / 255.0
    return r, torch.from_numpy(np.asarray(depth, np.float32).copy())


class LatentScorer:
    """The nav F_loc as a :data:`LatentScoreFn`; after each call ``last_yaw`` holds the goal camera's yaw (map frame,
    radians) read from the best query rotation at the heatmap's argmax cell (``decode``'s ``yaw_corr``), or None."""

    def __init__(self, localizer: torch.nn.Module) -> None:
        self.localizer = localizer
        self.last_yaw: float | None = None

    def __call__(self, state: MapState, query: QueryMap) -> np.ndarray:
        from rnr_viz.model.localizer import decode

        self.last_yaw = None
        if not bool((state.counts > 0).any()):
            return np.zeros(tuple(state.counts.shape))
        with torch.no_grad():
            out = self.localizer(state.latents[None], state.counts[None], query.latents[None], query.counts[None])
        if hasattr(out, "corr"):
            self.last_yaw = float(decode(out)["yaw_corr"][0])
        return out.log_heatmap[0].exp().nan_to_num(0.0).numpy()


def latent_score_from_localizer(localizer: torch.nn.Module) -> LatentScorer:
    """Wrap an F_loc module ``forward(latents, counts, q_lat, q_cnt) -> out.log_heatmap`` as a :data:`LatentScoreFn`
    (a :class:`LatentScorer`, which also reports the heading)."""
    return LatentScorer(localizer)


class StopperProb:
    """:class:`rnr_viz.model.stopper.Stopper` as a :data:`StopProbFn`; ``threshold`` is the checkpoint's
    calibrated gate (``Stopper.gate_threshold``, 0.5 when absent)."""

    def __init__(self, stopper: torch.nn.Module) -> None:
        self.stopper = stopper
        self.threshold = float(getattr(stopper, "gate_threshold", 0.5))
        self._query: QueryMap | None = None
        """The target whose :meth:`Stopper.target_features` are cached (``_target``), and its tensors' versions."""
        self._key: tuple[int, int] = (-1, -1)
        self._target = None

    def __call__(self, state: MapState, pose: Pose2D, query: QueryMap) -> float:
        p = torch.tensor(pose.as_array(), dtype=state.latents.dtype)
        key = (query.latents._version, query.counts._version)  # in-place changes of the target count as new
        if self._query is not query or self._key != key:  # a new target: its part of F_stop once
            with torch.no_grad():
                self._target = self.stopper.target_features(query.latents[None], query.counts[None])
            self._query, self._key = query, key
        return self.stopper.probability(state.latents, state.counts, p, None, None, target=self._target)


def stop_prob_from_stopper(stopper: torch.nn.Module) -> StopperProb:
    """Wrap :class:`rnr_viz.model.stopper.Stopper` as a :data:`StopProbFn` (with its gate threshold)."""
    return StopperProb(stopper)


def load_localizer_or_none(path: Path | None, encoder_fingerprint: str | None = None) -> LatentScoreFn | None:
    """The nav F_loc as a latent-score callable, or None (logged: latent score off) when ``path`` is missing.
    ValueError when it was trained on another encoder than ``encoder_fingerprint``'s (``RNRMap.encoder_fingerprint``)."""
    if path is None or not Path(path).is_file():
        log.warning("nav F_loc weights not found at %s: latent score OFF (exploration score only)", path)
        return None
    import rnr_viz.model.localizer as loc_mod

    model = loc_mod.load_localizer(path, encoder_fingerprint)
    log.info("nav F_loc loaded from %s", path)
    return latent_score_from_localizer(model.eval())


def load_stopper_or_none(path: Path | None, encoder_fingerprint: str | None = None) -> StopProbFn | None:
    """F_stop as a callable, or None (logged: last mile gated by keypoint matching alone) when ``path`` is missing.
    ValueError when it was trained on another encoder than ``encoder_fingerprint``'s."""
    if path is None or not Path(path).is_file():
        log.warning("F_stop weights not found at %s: F_stop OFF (keypoint matching tried every step)", path)
        return None
    from rnr_viz.model.stopper import load_stopper

    log.info("F_stop loaded from %s", path)
    return stop_prob_from_stopper(load_stopper(path, encoder_fingerprint))


@dataclass
class AgentView:
    """The agent's internal state after its latest ``act`` (for the UI and for tests). Map-frame coordinates."""

    step: int = 0
    mode: str = "idle"
    """"spin", "explore", "candidate" (walking to an unconfirmed goal estimate), "last_mile", "verify" (checking a
    goal estimate before STOP), "recover", "endgame" (walking to the best guess of the goal in the last
    steps: ``NavAgentConfig.endgame_steps``) or "stop"."""
    action: int = -1
    pose: Pose2D = field(default_factory=Pose2D.identity)
    """Estimated agent pose in the map frame."""
    map_state: MapState | None = None
    """The RNR-Map being built (latents, counts)."""
    heatmap: np.ndarray | None = None
    """Latest latent-score heatmap (Hm, Wm), None when the latent score is off."""
    occupancy: np.ndarray | None = None
    """UNSEEN / FREE / OCCUPIED grid (occupancy map cells)."""
    occupancy_cell: float = 0.05
    """Occupancy cell size, metres."""
    nodes_xz: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    """Graph nodes (K, 2)."""
    edges: list[tuple[int, int]] = field(default_factory=list)
    scores: dict[str, np.ndarray] = field(default_factory=dict)
    """Per-node arrays: exploration, inv_distance, latent, total."""
    target_xz: np.ndarray | None = None
    """Current navigation target (chosen node, frontier or last-mile goal)."""
    path_xz: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    stop_prob: float | None = None
    last_mile: str = "inactive"
    """"inactive" (the F_stop gate is closed this step), or this step's matcher outcome ("ok ..." / failure reason)."""
    goal_estimate_xz: np.ndarray | None = None
    timings_ms: dict[str, float] = field(default_factory=dict)
