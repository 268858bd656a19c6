"""Query localization in the viewer (paper Sec. 4.1, F_loc): heatmap over the current map and the predicted pose.

:class:`QueryLocalizer` composes the encoder (theta_enc), the query embedding m_trg (``rnr_viz.model.query``) and
F_loc (``rnr_viz.model.localizer.Localizer``). :func:`load_query_localizer` finds the trained F_loc weights; when
the module or its weights are missing it returns None and a message the app shows as a notification, and the app
keeps working without localization.
"""

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from jaxtyping import Float

from rnr_viz.geometry.camera import Intrinsics
from rnr_viz.geometry.transforms import Pose2D
from rnr_viz.model.rnr_map import MapState, RNRMap
from rnr_viz.model.verify import VerifyConfig, verify_peaks


def default_localizer_path() -> Path:
    """Where trained F_loc weights are expected: the ``loc`` variant (queries seen in the map) shipped with the package."""
    from rnr_viz.model.localizer import default_localizer_path as lib_path

    return lib_path("loc")


VIEWER_VERIFY = VerifyConfig(refine_all=False)
"""The viewer's render verification: the library's defaults, but the pose search runs on the chosen peak only, for an
interactive answer (1,056 val queries, LOCALIZER_CARD.md: 86.8 / 95.5 / 96.8 % at 0.25 / 0.5 / 1 m with 117 renders
per query, against 87.9 / 96.7 / 97.6 % with the 225 of the defaults' 2 stages on every peak; 0.7 s on one core)."""


@dataclass(frozen=True)
class LocalizationResult:
    """Where the query was seen from, on the map it was localized in."""

    heatmap: Float[np.ndarray, "Hm Wm"]
    """Probability per map cell (sums to 1 over observed cells; 0 elsewhere)."""
    cell: tuple[int, int]
    """(row, col) of the heatmap's argmax."""
    pose_map: Pose2D
    """Predicted camera pose in the map frame: with render verification the chosen peak's position and heading
    (:func:`rnr_viz.model.verify.verify_peaks`), else the argmax's sub-cell position and the heading head's bin."""
    seconds: float
    peak: int = 0
    """Rank of the heatmap peak the render verification chose (0 = F_loc's own argmax)."""
    unrefined: Pose2D | None = None
    """The chosen peak's pose before the render pose search (None: no search ran)."""


class QueryLocalizer:
    """F_loc on the viewer's map for one RGB-D query: a thin wrapper of :func:`rnr_viz.model.localizer.localize`."""

    def __init__(self, model: RNRMap, localizer: torch.nn.Module, verify: bool = True,
                 verify_cfg: VerifyConfig = VIEWER_VERIFY) -> None:
        self.model = model.eval()
        self.localizer = localizer.eval()
        self.verify = verify
        """Render-verify the heatmap's 3 highest peaks and search the chosen pose by rendering (``verify_cfg``,
        :data:`VIEWER_VERIFY`; measured in LOCALIZER_CARD.md)."""
        self.verify_cfg = verify_cfg

    def localize(self, state: MapState, rgb: np.ndarray, depth: np.ndarray, K: Intrinsics) -> LocalizationResult:
        """Localize an RGB (uint8 H W 3) + z-depth (metres) query on ``state`` (``K`` must be the query's camera).

        Raises:
            ValueError: when the map has no observed cell.
        """
        from rnr_viz.model.localizer import localize

        if not bool((state.counts > 0).any()):
            raise ValueError("the map is empty: take a few steps before localizing")
        t0 = time.perf_counter()
        rgb_t = torch.from_numpy(np.array(rgb, dtype=np.uint8)).permute(2, 0, 1).float().div(255.0)
        depth_t = torch.from_numpy(np.array(depth, dtype=np.float32))
        res = localize(self.localizer, self.model, state.latents, state.counts, rgb_t, depth_t)
        heat = np.nan_to_num(res.heatmap, nan=0.0).astype(np.float32)
        pose, peak, unrefined = Pose2D(res.xz[0], res.xz[1], res.yaw), 0, None
        if self.verify:
            v = verify_peaks(self.model, state, res, rgb_t, depth_t, self.verify_cfg)
            pose, peak = Pose2D(v.xz[0], v.xz[1], v.yaw), v.peak
            unrefined = Pose2D(*v.unrefined) if v.unrefined is not None else None
        return LocalizationResult(heat, res.cell, pose, time.perf_counter() - t0, peak, unrefined)


def load_query_localizer(model: RNRMap, path: Path | None = None) -> tuple[QueryLocalizer | None, str]:
    """The localizer with trained weights, or (None, why not) for a clear notification."""
    from rnr_viz.model.localizer import load_localizer

    path = Path(path) if path is not None else default_localizer_path()
    if not path.is_file():
        return None, f"localizer weights not found at {path}"
    try:
        return (QueryLocalizer(model, load_localizer(path, model.encoder_fingerprint())),
                f"localizer loaded from {path}")
    except (OSError, ValueError, RuntimeError, KeyError) as e:
        return None, f"localizer weights at {path} could not be loaded: {e}"


def random_query_localizer(model: RNRMap, seed: int = 0) -> QueryLocalizer | None:
    """An untrained F_loc (raw latent correlation), for tests and demos without weights; None without the module."""
    try:
        from rnr_viz.model.localizer import Localizer, LocalizerConfig
    except ImportError:
        return None
    with torch.random.fork_rng():  # seeded init without touching the caller's global generator
        torch.manual_seed(seed)
        loc = Localizer(LocalizerConfig(latent_dim=model.cfg.encoder.out_channels))
    return QueryLocalizer(model, loc)
