"""Per-step recordings of a viewer episode (what the timeline shows) and their one-file export (``.npz``).

Every tick of the shared loop becomes a :class:`StepRecord`: the three poses (ground truth, dead-reckoned odometry,
estimated by the agent's tracker when it has one), the observation, the measures, the map's PCA image and the
localization heatmap, the agent's plan (graph, path) and the module timings. The full latent map (2 MB) is kept only
every ``snapshot_every`` steps and on the last step; the PCA and heatmap images are kept every step.

File layout (``np.savez_compressed``, no pickles): ``meta`` (a JSON string: format, config, episode, per-step
scalars, plan), stacked arrays ``rgb (N,H,W,3) uint8``, ``depth (N,H,W) float16``, ``pca (N,Hm,Wm,3) uint8``,
``heatmap (N,Hm,Wm) float16`` (NaN where a step had none), ``goal_rgb``, ``goal_depth``, the snapshots
``snap_<k>_latents (D,Hm,Wm) float16`` / ``snap_<k>_counts (Hm,Wm) float32`` and the agent's occupancy maps
``occ_<k> (R,C) uint8`` (resampled on the simulator's navigability grid; each distinct map once, records name theirs
by index in ``meta``).
"""

import io
import json
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from jaxtyping import Float, UInt8

from rnr_viz.geometry.transforms import Pose2D
from rnr_viz.tasks.episodes import Episode, episode_from_dict, episode_to_dict

RECORDING_FORMAT = 1
"""Version of the export layout."""


class RecordingFormatError(ValueError):
    """A file is not an rnr-viz episode recording."""


@dataclass(frozen=True)
class PlanView:
    """The agent's plan at one step, in the world frame (x, z metres); any part may be missing."""

    nodes_xz: Float[np.ndarray, "N 2"] | None = None
    """Graph node positions."""
    edges: np.ndarray | None = None
    """(E, 2) int node index pairs."""
    scores: Float[np.ndarray, "N"] | None = None
    """Per-node score (higher = more likely towards the goal)."""
    chosen: int | None = None
    """Index of the chosen node."""
    path_xz: Float[np.ndarray, "P 2"] | None = None
    """Planned path to the chosen node."""

    def to_json(self) -> dict[str, Any]:
        conv = lambda a: None if a is None else np.asarray(a).tolist()  # noqa: E731
        return {"nodes_xz": conv(self.nodes_xz), "edges": conv(self.edges), "scores": conv(self.scores),
                "chosen": self.chosen, "path_xz": conv(self.path_xz)}

    @staticmethod
    def from_json(d: dict[str, Any] | None) -> "PlanView | None":
        if d is None:
            return None
        arr = lambda k, dt: None if d.get(k) is None else np.asarray(d[k], dtype=dt)  # noqa: E731
        return PlanView(arr("nodes_xz", np.float64), arr("edges", np.int64), arr("scores", np.float64),
                        d.get("chosen"), arr("path_xz", np.float64))


@dataclass(frozen=True)
class StepRecord:
    """Everything the viewer shows about one step (poses in the world frame)."""

    step: int
    """Actions taken so far (0 = the reset observation)."""
    action: int
    """The action of this step (``Action`` value; -1 for the reset record)."""
    gt_pose: Pose2D
    odom_pose: Pose2D
    """Dead-reckoned from the reported odometry, starting at the episode's start pose."""
    est_pose: Pose2D | None
    """The agent's tracked pose (None when the agent does not track)."""
    rgb: UInt8[np.ndarray, "H W 3"]
    depth: Float[np.ndarray, "H W"]
    collided: bool
    measures: dict[str, float]
    pca: UInt8[np.ndarray, "Hm Wm 3"]
    heatmap: Float[np.ndarray, "Hm Wm"] | None
    """Localization probabilities over map cells (None when nothing was localized)."""
    plan: PlanView | None = None
    snapshot: int | None = None
    """Index of the full-map snapshot taken at this step, if any."""
    timings_ms: dict[str, float] = field(default_factory=dict)
    """Milliseconds per module this step (sim, agent, map, pca, ...)."""
    stop_prob: float | None = None
    """The agent's stopper probability, when it has one."""
    occupancy: UInt8[np.ndarray, "R C"] | None = None
    """The agent's occupancy map (UNSEEN 0 / FREE 1 / OCCUPIED 2) on the simulator's navigability grid (world frame);
    records share one array while the agent's map is unchanged."""
    agent_status: str | None = None
    """The agent's mode and last-mile state ("explore", "last_mile · last mile: ok ...")."""

    def scalars(self) -> dict[str, Any]:
        """The JSON-able part of the record."""
        pose = lambda p: None if p is None else [p.x, p.z, p.yaw]  # noqa: E731
        return {"step": self.step, "action": self.action, "gt_pose": pose(self.gt_pose),
                "odom_pose": pose(self.odom_pose), "est_pose": pose(self.est_pose), "collided": self.collided,
                "measures": self.measures, "plan": None if self.plan is None else self.plan.to_json(),
                "snapshot": self.snapshot, "timings_ms": self.timings_ms, "stop_prob": self.stop_prob,
                "agent_status": self.agent_status}


@dataclass
class Recording:
    """A whole recorded episode: config, episode, goal view, step records and map snapshots."""

    config: dict[str, Any]
    episode: Episode | None
    goal_rgb: UInt8[np.ndarray, "H W 3"] | None
    goal_depth: Float[np.ndarray, "H W"] | None
    T_world_map: Pose2D
    records: list[StepRecord] = field(default_factory=list)
    snapshots: list[tuple[np.ndarray, np.ndarray]] = field(default_factory=list)
    """(latents (D, Hm, Wm) float16, counts (Hm, Wm) float32) per snapshot."""

    def to_bytes(self) -> bytes:
        """The recording as one compressed ``.npz`` (layout in the module docstring)."""
        if not self.records:
            raise ValueError("nothing to export: the recording has no steps")
        occ_index: dict[int, int] = {}
        occ_arrays: list[np.ndarray] = []
        scalars = []
        for r in self.records:
            s = r.scalars()
            if r.occupancy is not None:
                if id(r.occupancy) not in occ_index:
                    occ_index[id(r.occupancy)] = len(occ_arrays)
                    occ_arrays.append(r.occupancy)
                s["occupancy"] = occ_index[id(r.occupancy)]
            scalars.append(s)
        meta = {"format": RECORDING_FORMAT, "config": self.config,
                "episode": None if self.episode is None else episode_to_dict(self.episode),
                "T_world_map": self.T_world_map.as_array().tolist(), "records": scalars}
        arrays: dict[str, np.ndarray] = {
            "meta": np.array(json.dumps(meta)),
            "rgb": np.stack([r.rgb for r in self.records]),
            "depth": np.stack([r.depth for r in self.records]).astype(np.float16),
            "pca": np.stack([r.pca for r in self.records]),
            "heatmap": np.stack([np.full(r.pca.shape[:2], np.nan, np.float16) if r.heatmap is None
                                 else r.heatmap.astype(np.float16) for r in self.records]),
        }
        if self.goal_rgb is not None and self.goal_depth is not None:
            arrays["goal_rgb"], arrays["goal_depth"] = self.goal_rgb, self.goal_depth.astype(np.float32)
        for k, (lat, cnt) in enumerate(self.snapshots):
            arrays[f"snap_{k}_latents"], arrays[f"snap_{k}_counts"] = lat.astype(np.float16), cnt
        for k, occ in enumerate(occ_arrays):
            arrays[f"occ_{k}"] = np.asarray(occ, np.uint8)
        buf = io.BytesIO()
        np.savez_compressed(buf, **arrays)
        return buf.getvalue()

    def save(self, path: str | Path) -> Path:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(self.to_bytes())
        return path

    @staticmethod
    def from_bytes(data: bytes, where: str = "recording") -> "Recording":
        """Inverse of :meth:`to_bytes`; raises :class:`RecordingFormatError` naming ``where``."""
        try:
            with np.load(io.BytesIO(data), allow_pickle=False) as z:
                arrays = {k: z[k] for k in z.files}
            meta = json.loads(str(arrays["meta"]))
        except Exception as e:  # noqa: BLE001 - numpy / zipfile / json raise many types on foreign files
            raise RecordingFormatError(f"{where} is not an rnr-viz episode recording (.npz): {e}") from e
        if not isinstance(meta, dict) or meta.get("format") != RECORDING_FORMAT:
            raise RecordingFormatError(f"{where}: unsupported recording format {meta.get('format')!r}")
        return _recording_from(meta, arrays)

    @staticmethod
    def load(path: str | Path) -> "Recording":
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"episode recording not found: {path}")
        return Recording.from_bytes(path.read_bytes(), str(path))


def _pose(v: list[float] | None) -> Pose2D | None:
    return None if v is None else Pose2D(float(v[0]), float(v[1]), float(v[2]))


def _recording_from(meta: dict[str, Any], arrays: dict[str, np.ndarray]) -> Recording:
    records = []
    for i, s in enumerate(meta["records"]):
        hm = arrays["heatmap"][i].astype(np.float32)
        occ = s.get("occupancy")
        records.append(StepRecord(
            step=int(s["step"]), action=int(s["action"]), gt_pose=_pose(s["gt_pose"]), odom_pose=_pose(s["odom_pose"]),
            est_pose=_pose(s["est_pose"]), rgb=arrays["rgb"][i], depth=arrays["depth"][i].astype(np.float32),
            collided=bool(s["collided"]), measures=dict(s["measures"]), pca=arrays["pca"][i],
            heatmap=None if np.isnan(hm).all() else hm, plan=PlanView.from_json(s.get("plan")),
            snapshot=s.get("snapshot"), timings_ms=dict(s.get("timings_ms") or {}), stop_prob=s.get("stop_prob"),
            occupancy=None if occ is None else arrays[f"occ_{int(occ)}"], agent_status=s.get("agent_status")))
    n_snap = sum(1 for k in arrays if k.endswith("_latents"))
    snaps = [(arrays[f"snap_{k}_latents"], arrays[f"snap_{k}_counts"]) for k in range(n_snap)]
    ep = meta.get("episode")
    return Recording(config=meta.get("config", {}), episode=None if ep is None else episode_from_dict(ep),
                     goal_rgb=arrays.get("goal_rgb"), goal_depth=arrays.get("goal_depth"),
                     T_world_map=_pose(meta["T_world_map"]), records=records, snapshots=snaps)


def config_dict(obj: Any) -> dict[str, Any]:
    """A JSON-able dict of a dataclass config (paths as strings)."""
    return json.loads(json.dumps(asdict(obj), default=str))
