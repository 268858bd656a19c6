"""Shared pieces of the localization benchmarks (paper supp. D): models, query selection, maps, drawing, ATE."""

import math
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import torch

from rnr_viz.geometry.camera import Intrinsics
from rnr_viz.geometry.transforms import Pose2D
from rnr_viz.model.localizer import Localizer, LocalizerConfig, default_localizer_path, load_localizer
from rnr_viz.model.rnr_map import RNRMap, default_weights_path, load_checkpoint

FIG_DIR = Path(__file__).resolve().parents[2] / "benchmarks" / "figures"


def load_models(autoencoder: str, localizer: str, variant: str, seed: int = 0) -> tuple[RNRMap, Localizer, dict]:
    """The autoencoder (shipped unless given) and F_loc (shipped ``variant`` unless given).

    Without F_loc weights a seeded UNTRAINED F_loc (the raw latent correlation) is used, with a printed warning and
    ``"untrained (no weights at PATH)"`` recorded as the localizer in the returned provenance (saved in the JSON)."""
    ae = Path(autoencoder) if autoencoder else default_weights_path()
    model = load_checkpoint(ae)
    lp = Path(localizer) if localizer else default_localizer_path(variant)
    if lp.is_file():
        return model, load_localizer(lp, model.encoder_fingerprint()), {"autoencoder": str(ae), "localizer": str(lp)}
    print(f"warning: no localizer weights at {lp}: using the UNTRAINED F_loc (raw correlation)")
    torch.manual_seed(seed)
    loc = Localizer(LocalizerConfig()).eval()
    return model, loc, {"autoencoder": str(ae), "localizer": f"untrained (no weights at {lp})"}


@dataclass
class TrajectoryCase:
    """One test trajectory: its map (built from the non-query frames) and its held-out queries (map frame)."""

    scene: int
    traj: int
    latents: torch.Tensor
    counts: torch.Tensor
    db_idx: np.ndarray
    """Frames embedded in the map (the recorded poses the baselines may use)."""
    q_idx: np.ndarray
    poses: np.ndarray
    """(L, 3) map-frame poses of every frame (origin = frame 0)."""
    rgb: np.ndarray
    depth: np.ndarray
    world_poses: np.ndarray
    """(L, 3) world-frame poses (x, z, yaw)."""


def relative_poses(world: np.ndarray) -> np.ndarray:
    """(L, 3) world poses -> poses relative to the first (the map frame)."""
    w = [Pose2D(*map(float, p)) for p in world]
    return np.stack([p.relative_to(w[0]).as_array() for p in w])


@torch.no_grad()
def build_case(model: RNRMap, traj, scene: int, t: int, n_queries: int, rng: np.random.Generator) -> TrajectoryCase:
    """Pick ``n_queries`` held-out frames (never frame 0) and embed all other frames into one map."""
    L = traj.pose.shape[1]
    q = np.sort(rng.choice(np.arange(1, L), n_queries, replace=False))
    db = np.setdiff1d(np.arange(L), q)
    poses = relative_poses(np.asarray(traj.pose[t]))
    rgb, depth = np.array(traj.rgb[t]), np.array(traj.depth[t], dtype=np.float32)
    K = Intrinsics.from_hfov(*depth.shape[1:])
    r = torch.from_numpy(rgb[db]).permute(0, 3, 1, 2).float() / 255.0
    lat, cnt = model.build_maps(r[None], torch.from_numpy(depth[db])[None],
                                torch.tensor(poses[db], dtype=torch.float32)[None], K)
    return TrajectoryCase(scene, t, lat[0], cnt[0], db, q, poses, rgb, depth, np.asarray(traj.pose[t]))


def recall_rows(name: str, pos_err: np.ndarray, yaw_err: np.ndarray | None, ms: float) -> dict:
    """One table row: recall at 0.25 / 0.5 / 1 m, heading < 20 deg, ms per query."""
    row = {"method": name, "queries": int(len(pos_err)), "r@0.25m": float((pos_err < 0.25).mean()),
           "r@0.5m": float((pos_err < 0.5).mean()), "r@1m": float((pos_err < 1.0).mean()),
           "median_err_m": float(np.median(pos_err)) if len(pos_err) else float("nan")}
    row["heading<20deg"] = float((yaw_err < math.radians(20)).mean()) if yaw_err is not None else float("nan")
    row["ms_per_query"] = ms
    return row


def heatmap_panel(heat: np.ndarray, counts: np.ndarray, true_rc: np.ndarray, pred_rc: tuple[int, int],
                  size: int = 192) -> np.ndarray:
    """Observed cells grey (the rest of the heatmap's support, around them, dark grey), heatmap in red-yellow, truth red
    dot, prediction blue ring; (size, size, 3) uint8 BGR."""
    img = np.zeros((*heat.shape, 3), np.float32)
    img[(heat > 0) & (counts <= 0)] = 0.15
    img[counts > 0] = 0.35
    h = heat / max(float(heat.max()), 1e-12)
    img[..., 2] = np.maximum(img[..., 2], h)
    img[..., 1] = np.maximum(img[..., 1], h * 0.8)
    img = cv2.resize((img * 255).astype(np.uint8), (size, size), interpolation=cv2.INTER_NEAREST)
    s = size / heat.shape[0]
    cv2.circle(img, (int((true_rc[1] + 0.5) * s), int((true_rc[0] + 0.5) * s)), 4, (0, 0, 255), -1)
    cv2.circle(img, (int((pred_rc[1] + 0.5) * s), int((pred_rc[0] + 0.5) * s)), 4, (255, 128, 0), 2)
    return img


def example_figure(examples: list[dict], path: Path, title: str) -> Path:
    """Rows of (query RGB, heatmap panel with truth/prediction), successes then failures."""
    tiles = []
    for ex in examples:
        q = cv2.resize(cv2.cvtColor(ex["rgb"], cv2.COLOR_RGB2BGR), (192, 192))
        panel = heatmap_panel(ex["heat"], ex["counts"], ex["true_rc"], ex["pred_rc"])
        tile = np.concatenate([q, panel], 1)
        cv2.putText(tile, f"{ex['label']} err {ex['err']:.2f} m", (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.45,
                    (255, 255, 255), 1)
        tiles.append(tile)
    if not tiles:
        tiles = [np.zeros((192, 384, 3), np.uint8)]
    cols = 2
    while len(tiles) % cols:
        tiles.append(np.zeros_like(tiles[0]))
    rows = [np.concatenate(tiles[i : i + cols], 1) for i in range(0, len(tiles), cols)]
    fig = np.concatenate(rows, 0)
    head = np.full((24, fig.shape[1], 3), 255, np.uint8)
    cv2.putText(head, title, (6, 17), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1)
    path.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(path), np.concatenate([head, fig], 0))
    return path


def umeyama_2d(src: np.ndarray, dst: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rigid (R, t) minimising sum ||R src + t - dst||^2 over 2-D points (Horn / Umeyama, no scale)."""
    mu_s, mu_d = src.mean(0), dst.mean(0)
    H = (src - mu_s).T @ (dst - mu_d)
    U, _, Vt = np.linalg.svd(H)
    D = np.diag([1.0, np.sign(np.linalg.det(Vt.T @ U.T))])
    R = Vt.T @ D @ U.T
    return R, mu_d - R @ mu_s


def ate(est: np.ndarray, gt: np.ndarray) -> dict[str, float]:
    """ATE RMSE unaligned and rigidly aligned (m), heading RMSE (deg) of (L, 3) pose arrays in one frame."""
    un = float(np.sqrt(np.mean(np.sum((est[:, :2] - gt[:, :2]) ** 2, 1))))
    R, t = umeyama_2d(est[:, :2], gt[:, :2])
    al = float(np.sqrt(np.mean(np.sum((est[:, :2] @ R.T + t - gt[:, :2]) ** 2, 1))))
    d = (est[:, 2] - gt[:, 2] + math.pi) % (2 * math.pi) - math.pi
    return {"ate_m": un, "ate_aligned_m": al, "heading_rmse_deg": float(np.degrees(np.sqrt(np.mean(d**2))))}
